"""Streamed records: chunked Parquet written while the run goes, read back bit for bit; metrics from the
chunks; the size estimate and the disk refusal."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pyarrow.parquet as pq
import pytest

from aeromanip.config import load_config
from aeromanip.experiment import Record, RecordFile, load_record, run
from aeromanip.experiment.stream import COMPRESSION, META_FILE, RECORD_FILE, ParquetSink, encode_record
from aeromanip.metrics import compute_metrics
from aeromanip.params import ConfigError
from aeromanip.validation import check_record_fits, estimate_record, validate_run


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


@pytest.fixture(scope="module")
def in_memory(cfg):
    return run("hover", "geometric", cfg, duration=0.5, seed=3)


def _write(record: Record, folder, chunk: int) -> RecordFile:
    """``record`` streamed to ``folder`` in chunks of ``chunk`` samples, as the runner does."""
    folder.mkdir()
    sink = ParquetSink(folder / RECORD_FILE, record.signals)
    for start in range(0, record.t.size, chunk):
        rows = min(chunk, record.t.size - start)
        sink.write({k: v[start : start + chunk] for k, v in record.signals.items()}, rows)
    sink.close()
    (folder / META_FILE).write_text(json.dumps(record.meta.to_json()))
    return RecordFile.open(folder)


def test_a_streamed_run_records_what_an_in_memory_run_does(cfg, in_memory, tmp_path):
    """Same seed, same plant: every signal but the wall times is bit-identical (NaN where NaN), dtypes
    included; one row group per chunk; the folder holds the record and its metadata only."""
    out = tmp_path / "run"
    f = run("hover", "geometric", cfg, duration=0.5, seed=3, out=out, chunk=6)
    assert isinstance(f, RecordFile) and f.path == out and f.status.value == "COMPLETE"
    assert sorted(os.listdir(out)) == [META_FILE, RECORD_FILE]
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
    assert pq.ParquetFile(out / RECORD_FILE).num_row_groups == math.ceil(21 / 6)  # 21 samples
    back = load_record(out)
    assert back.equal_signals(in_memory)
    assert all(back[k].dtype == in_memory[k].dtype for k in in_memory.signals)
    assert back.meta.steps == f.samples == 21 and back.meta.seed == 3
    np.testing.assert_array_equal(f.column("state.pos"), in_memory["state.pos"])
    assert sum(c.t.size for c in f.chunks(["t"])) == 21
    with pytest.raises(KeyError, match="no signal"):
        f.column("state.banana")


def test_values_round_trip_bit_for_bit(in_memory, tmp_path):
    """Extreme floats, NaN, signed zero, every status string and flag survive the file unchanged."""
    signals = {k: np.array(v) for k, v in in_memory.signals.items()}
    signals["state.pos"][:4] = [[np.nan, -0.0, 5e-324], [np.inf, -np.inf, 1.7976931348623157e308]] * 2
    signals["status.arm"][:3] = ["tube_clamped", "", "ok"]
    signals["fallback.arm"][:3] = [True, False, True]
    rec = Record(signals=signals, meta=in_memory.meta)
    back = _write(rec, tmp_path / "r", chunk=5).load()
    for k, v in rec.signals.items():
        if v.dtype.kind == "f":
            assert np.array_equal(v.view(np.uint64), back[k].view(np.uint64)), k  # bits, NaN and -0.0 too
        else:
            assert np.array_equal(v, back[k]), k


def test_an_encoded_record_reads_back_bit_for_bit(in_memory, tmp_path):
    """:func:`encode_record`'s bytes as ``record.parquet`` next to ``meta.json``: :func:`load_record` gives
    every signal (wall times included) with its dtype and shape and, for floats, its bits (NaN, -0.0,
    subnormals); one row group, the signal columns compressed with :data:`COMPRESSION`."""
    signals = {k: np.array(v) for k, v in in_memory.signals.items()}
    signals["state.pos"][:2] = [[np.nan, -0.0, 5e-324], [np.inf, -np.inf, 1.7976931348623157e308]]
    signals["status.attitude"][:2] = ["no_terminal", ""]
    folder = tmp_path / "r"
    folder.mkdir()
    (folder / RECORD_FILE).write_bytes(encode_record(signals))
    (folder / META_FILE).write_text(json.dumps(in_memory.meta.to_json()))
    back = load_record(folder)
    assert sorted(back.signals) == sorted(signals)
    for k, v in signals.items():
        assert back[k].dtype == v.dtype and back[k].shape == v.shape, k
        bits = (lambda a: a.view(np.uint64)) if v.dtype.kind == "f" else (lambda a: a)
        assert np.array_equal(bits(v), bits(back[k])), k
    meta = pq.ParquetFile(folder / RECORD_FILE).metadata
    assert meta.num_row_groups == 1 and meta.num_rows == in_memory.t.size
    codecs = {meta.row_group(0).column(i).compression for i in range(meta.num_columns)}
    assert codecs == {COMPRESSION.upper()}


def test_encode_record_refuses_ragged_signals(in_memory):
    signals = dict(in_memory.signals)
    signals["t"] = signals["t"][:-1]
    with pytest.raises(ValueError, match="same number of samples"):
        encode_record(signals)


def _scrambled(record: Record, seed: int) -> Record:
    """``record`` with random loop statuses, tube containment flags (0, 1, NaN) and monitor values: the
    chunk-boundary cases of the counting metrics (a loop step's prediction checked in the next chunk)."""
    rng = np.random.default_rng(seed)
    s = {k: np.array(v) for k, v in record.signals.items()}
    K = s["t"].size
    for lp in ("attitude", "arm"):
        statuses = ["ok", "no_terminal", "tube_clamped", "", "fallback"]
        s[f"status.{lp}"] = rng.choice(statuses, K).astype("<U32")
        s[f"tube.{lp}.inside"] = rng.choice([0.0, 1.0, np.nan], K)
        s[f"rate.{lp}.exceeded"] = rng.choice([0.0, 1.0, np.nan], K)
        s[f"offset.{lp}.exceeded"] = rng.choice([0.0, 1.0, np.nan], K)
        s[f"fallback.{lp}"] = rng.random(K) < 0.2
    s["target.euler"][rng.random(K) < 0.3] = np.nan  # a diagnostic undefined at some samples
    s["cmd.u_star"] = rng.normal(0, 30, (K, 3))
    return Record(signals=s, meta=record.meta)


def _assert_same_metrics(a, b, rtol: float) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b)
        for k in a:
            _assert_same_metrics(a[k], b[k], rtol)
    elif isinstance(a, float) and isinstance(b, float):
        assert b == pytest.approx(a, rel=rtol, abs=rtol), (a, b)
    else:
        assert a == b


@pytest.mark.parametrize("chunk", [1, 2, 7, 21])
@pytest.mark.parametrize("seed", [0, 1])
def test_metrics_from_the_chunks_equal_those_in_memory(cfg, in_memory, tmp_path, chunk, seed):
    """Reference: :func:`compute_metrics` of the whole record in memory (one chunk). Counts, statuses and
    containment shares are equal exactly; integrals to 1e-12 relative (they sum per chunk)."""
    rec = _scrambled(in_memory, seed)
    f = _write(rec, tmp_path / "r", chunk)
    whole = compute_metrics(rec, cfg).to_json()
    chunked = compute_metrics(f, cfg).to_json()
    _assert_same_metrics(whole, chunked, 1e-12)
    assert whole["tube"] is not None and whole["statuses"]["arm"]  # the cases were exercised
    if chunk == 21:  # one chunk: the very same arithmetic
        assert whole == chunked


def test_a_run_that_raises_leaves_no_folder(cfg, tmp_path):
    """An error escaping the run (here the progress callback) removes the temporary folder: the target
    does not appear half written."""

    def boom(t, duration):
        raise RuntimeError("observer failed")

    with pytest.raises(RuntimeError, match="observer failed"):
        run("hover", "geometric", cfg, duration=1.0, out=tmp_path / "run", chunk=4, progress=boom)
    assert list(tmp_path.iterdir()) == []


def test_bad_chunk_is_refused_naming_the_field(cfg, tmp_path):
    with pytest.raises(ConfigError, match="^chunk: "):
        run("hover", "geometric", cfg, duration=0.5, out=tmp_path / "run", chunk=0)


def test_streamed_estimate_bounds_the_file_and_memory_does_not_grow(cfg, in_memory, tmp_path):
    """The Parquet file of a run is within the estimate's upper bound; the streamed memory estimate is one
    chunk, the same for 10 min and 3 h; the in-memory one grows with the samples."""
    f = run("hover", "geometric", cfg, duration=2.0, seed=1, out=tmp_path / "run", chunk=16)
    est = estimate_record(80, cfg.uam.n_joints, streamed=True, chunk=16)
    size = (tmp_path / "run" / RECORD_FILE).stat().st_size
    assert f.samples == est.samples == 81
    assert size <= est.disk_bytes
    minutes = estimate_record(24_000, 3, streamed=True)
    hours = estimate_record(432_000, 3, streamed=True)
    assert minutes.memory_bytes == hours.memory_bytes and hours.streamed
    assert hours.disk_bytes < estimate_record(432_000, 3).disk_bytes  # smaller than the .npz bound
    in_memory_ratio = estimate_record(432_000, 3).memory_bytes / estimate_record(2400, 3).memory_bytes
    assert in_memory_ratio == pytest.approx(432_001 / 2401, rel=1e-12)  # proportional to the samples


def test_a_run_larger_than_the_free_disk_is_refused_with_the_estimate(cfg, tmp_path):
    """One line naming the field, the samples, the estimate and the free space."""
    from aeromanip.scenarios import get_scenario

    plan = validate_run(cfg, get_scenario("paper-s1"), duration=1e6, out=tmp_path, streamed=True)
    assert plan.record.streamed and plan.record.samples == 40_000_001
    with pytest.raises(ConfigError) as e:
        check_record_fits(plan.record, tmp_path, field_path="--duration", free_disk=10**9)
    msg = str(e.value)
    assert msg.startswith("--duration: ") and "\n" not in msg
    assert "40000001 samples need up to" in msg and f"{plan.record.disk_bytes / 1e9:.3g} GB" in msg
    assert "1 GB free" in msg
