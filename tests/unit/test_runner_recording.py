"""How the runner records: raw plant rows decoded a chunk at a time, the measurement copied from the true
state without sensor noise, and what a run cut short keeps (expected values: the plant's own read-outs
on the same run, and closed-form properties of the noise)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from aeromanip import Inputs, State, load_config
from aeromanip.experiment import ExitStatus, run
from aeromanip.experiment.records import RecordBuilder
from aeromanip.plant import Plant

CFG = load_config("paper")
STATE_KEYS = ("pos", "vel", "euler", "omega", "q", "dq")


class _ListSink:
    """Keeps a copy of every chunk handed on."""

    def __init__(self):
        self.chunks: list[dict[str, np.ndarray]] = []

    def write(self, buffers, rows):
        self.chunks.append({k: v[:rows].copy() for k, v in buffers.items()})

    def close(self):
        pass


@pytest.mark.parametrize("streamed", [False, True])
def test_raw_rows_decode_into_the_signals_chunk_by_chunk(streamed):
    """Seven samples in chunks of three (or all at once): every state.* and applied.* row equals what the
    plant read out at that sample, bit for bit; meas.* are copies of state.*; rows of a chunk are NaN
    again after it was handed on (a sample cut short reads NaN, not the previous chunk's values)."""
    plant = Plant(CFG)
    plant.reset(State.hover(3, pos=np.array([0.0, 0.0, 1.0])), seed=0)
    sink = _ListSink() if streamed else None
    rec = RecordBuilder(
        3 if streamed else 7, 3, 6, sink=sink, samples=plant.sample_layout, meas_from_state=True
    )
    u = Inputs(55.0, np.array([0.01, -0.02, 0.003]), np.array([0.4, -0.3, 0.2]))
    seen = []
    for k in range(7):
        j = rec.slot(k)
        if streamed and k == 3:
            assert np.isnan(rec.raw).all() and np.isnan(rec.buf["state.pos"]).all()
        assert plant.write_sample(rec.raw[j])
        s, w = plant.state(), plant.applied_wrench()
        rec.buf["state.euler"][j] = s.euler
        seen.append((s, w, plant.rotor_thrusts().copy()))
        plant.step(u, 0.025)
    if streamed:
        rec.finish_stream(7)
        sig = {k: np.concatenate([c[k] for c in sink.chunks]) for k in sink.chunks[0]}
        assert [len(c["t"]) for c in sink.chunks] == [3, 3, 1]
    else:
        sig = rec.finish(7, meta=None).signals
    for k, (s, w, thrusts) in enumerate(seen):
        for key in STATE_KEYS:
            assert np.array_equal(sig[f"state.{key}"][k], getattr(s, key)), (k, key)
            assert np.array_equal(sig[f"meas.{key}"][k], getattr(s, key)), (k, key)
        assert sig["applied.f_z"][k] == w.f_z and np.array_equal(sig["applied.tau"][k], w.tau)
        assert np.array_equal(sig["applied.tau_arm"][k], w.tau_arm)
        assert np.array_equal(sig["applied.thrusts"][k], thrusts)


def test_meas_from_state_needs_the_raw_samples():
    with pytest.raises(ValueError, match="raw plant samples"):
        RecordBuilder(2, 3, 6, meas_from_state=True)


def test_measurement_is_the_true_state_without_noise_and_noisy_with_it():
    """Without noise meas.* equal state.* exactly; with noise_pos = 0.05 m only meas.pos differs: its
    error has zero-std siblings exactly equal, and |mean| < 4 std/sqrt(K) with a sample std within 35 % of
    0.05 m over K = 3 x 81 entries (closed form: the noise is N(0, 0.05^2) per entry)."""
    clean = run("hover", "geometric", CFG, duration=2.0)
    for key in STATE_KEYS:
        assert np.array_equal(clean[f"meas.{key}"], clean[f"state.{key}"]), key
    noisy_cfg = load_config("paper", overrides={"sim": {"noise_pos": 0.05}})
    noisy = run("hover", "geometric", noisy_cfg, duration=2.0)
    for key in ("vel", "euler", "omega", "q", "dq"):
        assert np.array_equal(noisy[f"meas.{key}"], noisy[f"state.{key}"]), key
    err = (noisy["meas.pos"] - noisy["state.pos"]).ravel()
    assert abs(err.mean()) < 4 * 0.05 / np.sqrt(err.size)
    assert 0.65 * 0.05 < err.std() < 1.35 * 0.05


@dataclass(frozen=True)
class _Info:
    step_time_s: float = 0.0


class _Interrupting:
    """Hover command until sample ``stop``, where it raises KeyboardInterrupt (as Ctrl-C would)."""

    name = "interrupting"

    def __init__(self, stop: int):
        self.dt, self.stop, self.k = 0.025, stop, 0
        self.u = Inputs(CFG.uam.m_total * CFG.uam.gravity, np.zeros(3), np.zeros(3))

    def reset(self):
        self.k = 0

    def __call__(self, t, meas, ref, preview=None):
        if self.k == self.stop:
            raise KeyboardInterrupt("SIGTERM")
        self.k += 1
        return self.u, _Info()


@pytest.mark.parametrize("out", [False, True])
def test_an_interrupted_run_keeps_the_sample_it_stopped_at(out, tmp_path):
    """Interrupted in the controller call of sample 5: 6 samples, the last with its true state and
    acting wrench recorded (finite) and no command (NaN), in memory and streamed in chunks of 4."""
    from aeromanip.experiment.records import load_record

    kw = {"out": tmp_path / "run", "chunk": 4} if out else {}
    res = run("hover", _Interrupting(5), CFG, duration=1.0, **kw)
    rec = load_record(tmp_path / "run") if out else res
    assert res.status is ExitStatus.INTERRUPTED and rec["t"].shape == (6,)
    assert np.isfinite(rec["state.pos"]).all() and np.isfinite(rec["applied.f_z"]).all()
    assert np.isnan(rec["cmd.f_z"][5]) and np.isfinite(rec["cmd.f_z"][:5]).all()
    assert np.array_equal(rec["meas.q"], rec["state.q"])


@pytest.mark.parametrize("streamed", [False, True])
def test_packed_signals_decode_into_their_buffers_chunk_by_chunk(streamed):
    """Seven samples written as packed rows (t, ref.pos, status.outer as a code, fallback.arm as 0/1), in
    chunks of three or all at once: every decoded signal equals what was written, bit for bit; a row
    left unwritten decodes as the buffers' defaults (NaN, '' and False); a chunk's rows are NaN again
    after it is handed on."""
    sink = _ListSink() if streamed else None
    names = ("t", "ref.pos", "status.outer", "fallback.arm")
    rec = RecordBuilder(3 if streamed else 7, 3, 6, sink=sink, packs={"p": names})
    cols = rec.columns("p")
    assert list(cols) == list(names) and cols["ref.pos"] == slice(1, 4) and rec.packs["p"].shape[1] == 6
    statuses = ["solved", "", "max_iter", "solved", None, "a" * 40, "solved"]
    for k in range(7):
        j = rec.slot(k)
        if streamed and k == 3:
            assert np.isnan(rec.packs["p"]).all()
        if k == 4:
            continue  # an unwritten row
        row = rec.packs["p"][j]
        row[cols["t"]] = 0.025 * k
        row[cols["ref.pos"]] = [k, -0.0, 1e-300 * k]
        row[cols["status.outer"]] = rec.status_code(statuses[k])
        row[cols["fallback.arm"]] = k % 2
    if streamed:
        rec.finish_stream(7)
        sig = {k: np.concatenate([c[k] for c in sink.chunks]) for k in sink.chunks[0]}
    else:
        sig = rec.finish(7, meta=None).signals
    assert rec.status_code("solved") == 0 and rec.status_code("max_iter") == 2
    for k in range(7):
        if k == 4:
            assert np.isnan(sig["t"][k]) and np.isnan(sig["ref.pos"][k]).all()
            assert sig["status.outer"][k] == "" and not sig["fallback.arm"][k]
            continue
        assert sig["t"][k] == 0.025 * k
        assert np.array_equal(sig["ref.pos"][k], [k, -0.0, 1e-300 * k])
        assert np.signbit(sig["ref.pos"][k, 1])
        assert sig["status.outer"][k] == np.array(statuses[k], dtype="<U32")  # as a direct write truncates
        assert sig["fallback.arm"][k] == bool(k % 2)
    assert sig["status.outer"].dtype == np.dtype("<U32") and sig["fallback.arm"].dtype == bool
    with pytest.raises(ValueError, match="two packs"):
        RecordBuilder(3, 3, 6, packs={"a": ("t",), "b": ("t",)})
    with pytest.raises(ValueError, match="not a signal"):
        RecordBuilder(3, 3, 6, packs={"a": ("ref.banana",)})


@pytest.mark.parametrize("chunk", [5, 64, 4096])
def test_a_run_stopping_early_keeps_the_reference_up_to_its_last_sample(tmp_path, chunk):
    """The reference is evaluated ahead in batches (cut at chunk ends): a run that diverges keeps t and
    ref.* up to the sample that stopped it and no further, equal to the scenario's reference at those
    times bit for bit; streamed in chunks of 5, 64 or 4096 samples it records what the in-memory run
    does."""
    from aeromanip.experiment import DivergenceLimits, load_record
    from aeromanip.scenarios import ScenarioReference, get_scenario

    limits = DivergenceLimits(position_error=0.02)  # starts at rest on a moving reference: falls behind
    rec = run("paper-s1", "geometric", CFG, duration=5.0, limits=limits)
    assert rec.status is ExitStatus.DIVERGED and 1 <= rec.meta.steps < 200
    ref = ScenarioReference(get_scenario("paper-s1"), 3)
    assert np.array_equal(rec.t, np.arange(rec.meta.steps) * 0.025)
    for k, t in enumerate(rec.t.tolist()):
        r = ref(t)
        for key in ("pos", "vel", "acc", "q", "dq"):
            assert np.array_equal(rec[f"ref.{key}"][k], getattr(r, key)), (k, key)
        assert rec["ref.yaw"][k] == r.yaw
    streamed = run("paper-s1", "geometric", CFG, duration=5.0, limits=limits, out=tmp_path / "r", chunk=chunk)
    assert load_record(streamed.path).equal_signals(rec)


def _signal_self(name: str) -> None:
    """Send this process ``name`` and give Python the bytecodes at which its handler runs."""
    import os
    import signal
    import time

    os.kill(os.getpid(), getattr(signal, name))
    for _ in range(100):
        time.sleep(0.001)


@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_a_stop_signal_during_a_chunk_hand_over_waits_for_it(monkeypatch, tmp_path, name):
    """A stop that arrives while the second chunk (of 8 samples) is written lands after the chunk is
    written and counted: the record holds 16 samples, as many as its metadata says, each once (the
    sample times are 0, dt, ..., 15 dt); before the hand-over was held, the chunk was written again."""
    import json

    from aeromanip.experiment import stream
    from aeromanip.experiment.records import load_record

    write = stream.ParquetSink.write
    calls = []

    def write_then_stop(self, buffers, rows):
        write(self, buffers, rows)
        calls.append(rows)
        if len(calls) == 2:
            _signal_self(name)

    monkeypatch.setattr(stream.ParquetSink, "write", write_then_stop)
    res = run("hover", "geometric", CFG, duration=1.0, out=tmp_path / "run", chunk=8)
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    rec = load_record(tmp_path / "run")
    assert res.status is ExitStatus.INTERRUPTED and meta["steps"] == 16
    assert (f" by {name}" in meta["message"]) is (name != "SIGINT")
    np.testing.assert_allclose(rec["t"], np.arange(16) * CFG.controller.attitude.dt, rtol=0, atol=1e-12)


def test_a_stop_signal_while_the_record_is_finished_comes_after_it(monkeypatch, tmp_path):
    """SIGTERM while the last chunk and the metadata are written: run() raises KeyboardInterrupt once the
    folder is in place, with the whole 1 s run in it (41 samples, COMPLETE)."""
    import json

    from aeromanip.experiment.records import load_record

    finish = RecordBuilder.finish_stream

    def stop_then_finish(self, steps):
        _signal_self("SIGTERM")
        finish(self, steps)

    monkeypatch.setattr(RecordBuilder, "finish_stream", stop_then_finish)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        run("hover", "geometric", CFG, duration=1.0, out=tmp_path / "run", chunk=8)
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["status"] == "COMPLETE" and meta["steps"] == 41 == load_record(tmp_path / "run")["t"].size


def test_a_held_stop_surfaces_over_an_error_and_is_not_kept():
    """A stop held while the block fails surfaces as the KeyboardInterrupt (the error its context), and
    the next held block ends without one."""
    from aeromanip.experiment.runner import catch_stop_signals, stop_signals_held

    restore = catch_stop_signals()
    try:
        with pytest.raises(KeyboardInterrupt, match="SIGTERM") as caught:
            with stop_signals_held():
                _signal_self("SIGTERM")
                raise OSError("disk full")
        assert isinstance(caught.value.__context__, OSError)
        with stop_signals_held():
            pass
    finally:
        restore()
