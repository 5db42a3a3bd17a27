"""Peak memory of a streamed run against its length: a short and a long run of the same cheap controller.

Each run is a fresh subprocess (``run(..., out=DIR)`` then the metrics from the chunks, as ``aeromanip run
--out`` does) that reports its peak resident set (``VmHWM`` of ``/proc/self/status``, or
``ru_maxrss``), the record file's size and its wall time. Prints one JSON document.

    PYTHONPATH=src python benchmarks/bench_record.py                       # 60 s against 3 h
    PYTHONPATH=src python benchmarks/bench_record.py --durations 60 600    # quicker
    PYTHONPATH=src python benchmarks/bench_record.py --in-memory           # the in-memory record too
    PYTHONPATH=src python benchmarks/bench_record.py --codecs 120          # size, write time per codec

``--codecs D``: one D-second run's record written in the runner's chunks with each Parquet codec
(``none``, ``snappy``, ``zstd``) and as ``record.npz`` (compressed), with the bytes per sample and the
write time per chunk.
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


def codecs(scenario: str, controller: str, duration: float) -> dict:
    """Size and write time of one record in each format (the runner's chunk size)."""
    import time

    from aeromanip.experiment import run, save_record
    from aeromanip.experiment.runner import CHUNK_SAMPLES
    from aeromanip.experiment.stream import ParquetSink

    rec = run(scenario, controller, duration=duration, seed=0)
    K = rec.t.size
    out = {"samples": K, "chunk": CHUNK_SAMPLES}
    with tempfile.TemporaryDirectory(prefix="bench-record-") as tmp:
        warm = ParquetSink(Path(tmp) / "warm.parquet", rec.signals)  # pyarrow's first use loads its kernels
        warm.write(rec.signals, min(K, CHUNK_SAMPLES))
        warm.close()
        for codec in ("none", "snappy", "zstd"):
            path = Path(tmp) / f"{codec}.parquet"
            t0 = time.perf_counter()
            sink = ParquetSink(path, rec.signals, compression=codec)
            for a in range(0, K, CHUNK_SAMPLES):
                rows = min(CHUNK_SAMPLES, K - a)
                sink.write({k: v[a : a + rows] for k, v in rec.signals.items()}, rows)
            sink.close()
            wall = time.perf_counter() - t0
            out[f"parquet_{codec}"] = {
                "bytes_per_sample": path.stat().st_size / K,
                "write_us_per_sample": 1e6 * wall / K,
            }
        t0 = time.perf_counter()
        save_record(rec, Path(tmp) / "npz")
        wall = time.perf_counter() - t0
        out["npz_compressed_whole_run"] = {
            "bytes_per_sample": (Path(tmp) / "npz" / "record.npz").stat().st_size / K,
            "write_us_per_sample": 1e6 * wall / K,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-s1")
    ap.add_argument("--controller", default="geometric")
    ap.add_argument("--durations", type=float, nargs=2, default=(60.0, 10800.0), metavar=("SHORT", "LONG"))
    ap.add_argument(
        "--in-memory", action="store_true", help="also measure the in-memory record (both lengths)"
    )
    ap.add_argument("--codecs", type=float, metavar="D", help="compare file formats on one D-second run")
    args = ap.parse_args(argv)
    if args.codecs:
        doc = codecs(args.scenario, args.controller, args.codecs)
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
