"""Records: named signals, .npz + meta.json round trip, atomic writes."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from aeromanip.experiment import SIGNALS, load_record, run, save_record, write_atomic


@pytest.fixture(scope="module")
def record():
    return run("hover", "geometric", duration=0.5, seed=3)


def test_every_catalogued_signal_is_recorded_with_its_shape(record):
    K = record.t.size
    assert K == 21  # 0.5 s at 0.025 s, both ends
    n_rotors = 6  # the paper config's hexarotor
    for name, (shape, _, _) in SIGNALS.items():
        dims = tuple(
            int(s) if s.isdigit() else n_rotors if s == "r" else record.n_joints * int(s[:-1] or 1)
            for s in shape
        )
        assert record[name].shape == (K, *dims), name
    np.testing.assert_allclose(record.t, np.arange(K) * 0.025, atol=1e-12)
    with pytest.raises(KeyError, match="no signal"):
        record["state.banana"]


def test_round_trip_and_metadata(record, tmp_path):
    npz, meta = save_record(record, tmp_path / "run")
    back = load_record(tmp_path / "run")
    assert back.equal_signals(record, ignore=())
    m = json.loads(meta.read_text())
    assert m["seed"] == 3 and m["scenario"] == "hover" and m["controller"] == "geometric"
    assert m["status"] == "COMPLETE"
    assert m["config"]["uam"]["uav"]["mass"] == 5.0
    assert {"numpy", "mujoco", "daqp", "python"} <= set(m["packages"])
    assert m["commit"]
    assert m["rates"] == {"outer": 0.05, "attitude": 0.025, "arm": 0.025, "physics": 0.001}
    assert sorted(os.listdir(tmp_path / "run")) == ["meta.json", "record.npz"]  # no temporaries left


def test_a_failed_write_keeps_the_previous_file(tmp_path, monkeypatch):
    p = tmp_path / "f.json"
    write_atomic(p, b"old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_atomic(p, b"new")
    assert p.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["f.json"]


@pytest.mark.parametrize("streamed", [False, True])
def test_recorded_reaction_is_the_models_estimate_at_each_sample(tmp_path, streamed):
    """``reaction.*`` is filled a block at a time after the run's rows are written (across streamed
    chunks of 8 samples too); each sample must equal the model's own single evaluation at that sample's
    measured state (noisy: not the true state), signals and thrust, exactly (the same compiled function,
    the same inputs), and stay NaN on the last sample, where no command was computed."""
    from aeromanip.config import load_config
    from aeromanip.controllers.registry import make_controller
    from aeromanip.types import State

    cfg = load_config("paper", overrides={"sim": {"noise_omega": 0.01, "noise_q": 0.002}})
    cascade = make_controller("geometric", cfg)
    out = tmp_path / "run" if streamed else None
    rec = run("hover", cascade, cfg, duration=0.5, seed=4, out=out, chunk=8)
    rec = load_record(out) if streamed else rec
    assert not np.array_equal(rec["meas.q"], rec["state.q"])
    assert np.isnan(rec["reaction.force"][-1]).all() and np.isnan(rec["reaction.torque"][-1]).all()
    z3 = np.zeros(3)
    for k in range(rec.t.size - 1):
        s = State(
            pos=z3, vel=z3, euler=z3, omega=rec["meas.omega"][k], q=rec["meas.q"][k], dq=rec["meas.dq"][k]
        )
        f, tau = cascade.model.reaction_wrench(
            s, rec["signals.ddq"][k], rec["signals.domega"][k], rec["cmd.f_z"][k]
        )
        np.testing.assert_array_equal(rec["reaction.force"][k], f)
        np.testing.assert_array_equal(rec["reaction.torque"][k], tau)


def test_reaction_rows_of_a_single_sample_model_equal_the_block_evaluation():
    """A cascade whose model offers only the single-sample ``reaction_wrench`` records the same estimate,
    exactly, as the block evaluation of ``reaction_wrench_rows`` (the same generated function)."""
    from types import SimpleNamespace

    from aeromanip.config import load_config
    from aeromanip.controllers.registry import make_controller

    cfg = load_config("paper")
    cascade = make_controller("geometric", cfg)
    rec = run("hover", cascade, cfg, duration=0.5, seed=2)
    ran = slice(0, rec.t.size - 1)
    names = ("meas.q", "meas.dq", "signals.ddq", "meas.omega", "signals.domega", "cmd.f_z")
    args = [rec[name][ran] for name in names]
    block = cascade.reaction_rows(*args)
    cascade.model = SimpleNamespace(reaction_wrench=cascade.model.reaction_wrench)
    single = cascade.reaction_rows(*args)
    for a, b in zip(block, single, strict=True):
        assert a.shape == (rec.t.size - 1, 3)
        np.testing.assert_array_equal(a, b)


def test_a_model_that_fails_the_reaction_estimate_keeps_the_record():
    """The recorded estimate is a diagnostic: a model that raises on it leaves ``reaction.*`` NaN, warns
    once naming the error, and the run completes with the rest of its record."""
    from types import SimpleNamespace

    from aeromanip.config import load_config
    from aeromanip.controllers.registry import make_controller

    def broken(s, ddq, domega, f_z):
        raise ValueError("no reaction here")

    cfg = load_config("paper")
    cascade = make_controller("geometric", cfg)
    cascade.model = SimpleNamespace(reaction_wrench=broken, load=lambda: None)
    with pytest.warns(RuntimeWarning, match="reaction.force.*ValueError: no reaction here") as seen:
        rec = run("hover", cascade, cfg, duration=0.5, seed=2)
    assert len([w for w in seen if "reaction.force" in str(w.message)]) == 1
    assert rec.meta.status == "COMPLETE"
    assert np.isnan(rec["reaction.force"]).all() and np.isnan(rec["reaction.torque"]).all()
    assert np.isfinite(rec["state.pos"]).all()
