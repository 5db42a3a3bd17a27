"""Peak memory of a streamed run against its length: a short and a long run of the same cheap controller.

Each run is a fresh subprocess (``run(..., out=DIR)`` then the metrics from the chunks, as ``aeromanip run
--out`` does) that reports its peak resident set (``VmHWM`` of ``/proc/self/status``, or
``ru_maxrss``), the record file's size and its wall time. Prints one JSON document.

    PYTHONPATH=src python benchmarks/bench_record.py                       # 60 s against 3 h
    PYTHONPATH=src python benchmarks/bench_record.py --durations 60 600    # quicker
    PYTHONPATH=src python benchmarks/bench_record.py --in-memory           # the in-memory record too
    PYTHONPATH=src python benchmarks/bench_record.py --codecs 20           # size, write time per codec

``--codecs D``: one D-second run's record written with each Parquet codec and level (zstd 1 / 3 / 6 / 9,
lz4, snappy, none; zstd 1 with column statistics too), whole (one row group, as a campaign worker ships
it) and in the runner's chunks, and as ``record.npz`` (deflate and stored): bytes and median write time.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

_CHILD = r"""
import json, resource, sys, time
from pathlib import Path
from aeromanip.config import load_config
from aeromanip.experiment import run
from aeromanip.metrics import compute_metrics

scenario, controller, out = sys.argv[1], sys.argv[2], sys.argv[4]
duration, streamed = float(sys.argv[3]), sys.argv[5] == "1"
cfg = load_config("paper")

def hwm():
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024

from aeromanip.controllers.registry import make_controller
cascade = make_controller(controller, cfg)
before = hwm()
t0 = time.perf_counter()
rec = run(scenario, cascade, cfg, duration=duration, seed=0, out=out if streamed else None)
wall = time.perf_counter() - t0
metrics = compute_metrics(rec, cfg).to_json()
size = (Path(out) / "record.parquet").stat().st_size if streamed else None
print(json.dumps({"status": rec.meta.status, "samples": rec.meta.steps, "wall_s": wall,
                  "real_time_factor": rec.meta.real_time_factor, "peak_rss_bytes": hwm(),
                  "rss_after_setup_bytes": before, "record_file_bytes": size,
                  "iae_x": metrics["iae"]["x"]}))
"""


def measure(scenario: str, controller: str, duration: float, streamed: bool) -> dict:
    """One run in a fresh interpreter; its peak RSS, wall time and record size."""
    with tempfile.TemporaryDirectory(prefix="bench-record-") as tmp:
        out = Path(tmp) / "run"
        res = subprocess.run(
            [
                sys.executable,
                "-c",
                _CHILD,
                scenario,
                controller,
                repr(duration),
                str(out),
                "1" if streamed else "0",
            ],
            capture_output=True,
            text=True,
            env=os.environ.copy(),
            check=False,
        )
    if res.returncode != 0:
        raise RuntimeError(f"run of {duration} s failed: {res.stderr.strip()[-2000:]}")
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    return {"duration_s": duration, "streamed": streamed, **doc}


#: (label, Parquet codec, level, column statistics) compared by ``--codecs``; the first is the one
#: :mod:`aeromanip.experiment.stream` writes.
CODECS = (
    ("zstd-1", "zstd", 1, False),
    ("zstd-1+stats", "zstd", 1, True),
    ("zstd-3", "zstd", 3, False),
    ("zstd-6", "zstd", 6, False),
    ("zstd-9", "zstd", 9, False),
    ("lz4", "lz4", None, False),
    ("snappy", "snappy", None, False),
    ("none", "none", None, False),
)


def codecs(scenario: str, controller: str, duration: float, repeats: int) -> dict:
    """Size and write time of one record with each Parquet codec of :data:`CODECS`, written whole (one
    row group, as a campaign worker does) and in the runner's chunks, and as ``record.npz`` (deflate and
    stored); the codecs alternate within each of ``repeats`` rounds and the medians are reported."""
    import io
    import statistics
    import time

    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from aeromanip.experiment import run
    from aeromanip.experiment import stream as st
    from aeromanip.experiment.runner import CHUNK_SAMPLES

    assert (st.COMPRESSION, st.COMPRESSION_LEVEL) == CODECS[0][1:3], "CODECS[0] is the shipped codec"
    rec = run(scenario, controller, duration=duration, seed=0)
    signals = dict(rec.signals)
    K = rec.t.size
    schema = st._schema(signals)

    def parquet(codec: str, level: int | None, stats: bool, chunk: int) -> bytes:
        opts = st._writer_options(schema, "none") | {
            "compression": codec,
            "compression_level": level,
            "write_statistics": stats,
        }
        sink = pa.BufferOutputStream()
        with pq.ParquetWriter(sink, schema, **opts) as writer:
            for a in range(0, K, chunk):
                rows = min(chunk, K - a)
                part = {k: v[a : a + rows] for k, v in signals.items()}
                writer.write_table(st._table(part, schema, rows), row_group_size=rows)
        return sink.getvalue().to_pybytes()

    def npz(compressed: bool) -> bytes:
        bio = io.BytesIO()
        (np.savez_compressed if compressed else np.savez)(bio, **signals)
        return bio.getvalue()

    cases = {}
    for label, codec, level, stats in CODECS:
        cases[f"parquet_{label}_whole"] = lambda c=codec, lv=level, s=stats: parquet(c, lv, s, K)
        cases[f"parquet_{label}_chunked"] = lambda c=codec, lv=level, s=stats: parquet(
            c, lv, s, CHUNK_SAMPLES
        )
    cases["npz_deflate"] = lambda: npz(True)
    cases["npz_stored"] = lambda: npz(False)
    st.encode_record(signals)  # pyarrow's first use loads its writer and codecs
    times: dict[str, list[float]] = {k: [] for k in cases}
    sizes: dict[str, int] = {}
    for _ in range(repeats):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            data = fn()
            times[name].append(time.perf_counter() - t0)
            sizes[name] = len(data)
    back = pq.read_table(pa.BufferReader(st.encode_record(signals)))
    assert back.num_rows == K  # the shipped writer's file reads back
    return {
        "samples": K,
        "chunk": CHUNK_SAMPLES,
        "repeats": repeats,
        "raw_bytes": int(sum(v.nbytes for v in signals.values())),
        "formats": {
            k: {
                "bytes": sizes[k],
                "bytes_per_sample": sizes[k] / K,
                "write_ms_median": 1e3 * statistics.median(times[k]),
                "write_us_per_sample": 1e6 * statistics.median(times[k]) / K,
            }
            for k in cases
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-s1")
    ap.add_argument("--controller", default="geometric")
    ap.add_argument("--durations", type=float, nargs=2, default=(60.0, 10800.0), metavar=("SHORT", "LONG"))
    ap.add_argument(
        "--in-memory", action="store_true", help="also measure the in-memory record (both lengths)"
    )
    ap.add_argument("--codecs", type=float, metavar="D", help="compare file formats on one D-second run")
    ap.add_argument("--repeats", type=int, default=9, help="rounds of --codecs (medians reported)")
    args = ap.parse_args(argv)
    if args.codecs:
        doc = codecs(args.scenario, args.controller, args.codecs, args.repeats)
        print(json.dumps({"benchmark": "record-codecs", **doc}, indent=2))
        return 0
    short, long = args.durations
    runs = [measure(args.scenario, args.controller, d, True) for d in (short, long)]
    if args.in_memory:
        runs += [measure(args.scenario, args.controller, d, False) for d in (short, long)]
    growth = runs[1]["peak_rss_bytes"] - runs[0]["peak_rss_bytes"]
    doc = {
        "benchmark": "record",
        "scenario": args.scenario,
        "controller": args.controller,
        "runs": runs,
        "streamed_peak_rss_growth_mb": growth / 1e6,
        "target_mb": 50.0,
        "within_target": abs(growth) <= 50e6,
    }
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
