"""Benchmark of the full cascade: control-step latency and real-time factor on ``paper-s1`` (issue 6).

For each of ``lpv-mpc``, ``ertf`` and ``geometric`` (reference) it runs ``paper-s1`` for ``--duration``
simulated seconds (after a 1 s warm-up run that fills caches and imports) and prints JSON:

  <controller>.step_us       {median, p99, max, n}: one whole cascade call (``time.step``: outer loop when
                             due, attitude and arm loops, the recorded reaction estimate), µs
  <controller>.outer_us      {median, p99, n}: the outer loop (LMPC + attitude reference) when it ran
  <controller>.attitude_us   {median, p99, n}: the attitude loop (model, LPV build, tube, QP)
  <controller>.arm_us        {median, p99, n}: the arm loop
  <controller>.real_time_factor  simulated / wall time of the run (``record.meta.real_time_factor``:
                             includes the plant's RK4 physics, ~10 µs per 1 ms step, and the recording)
  <controller>.status        how the run ended
  targets                    step median <= 500 µs; real-time factor >= 50 (lpv-mpc and ertf)
  machine                    processor, CPU count, Python and NumPy versions

Timings are wall-clock on whatever machine runs it (CPU only; no accelerator is used).

Usage: ``python benchmarks/bench_cascade.py [--duration 20] [--controllers lpv-mpc ertf geometric]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform

import numpy as np

from aeromanip import load_config
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run

TARGET_STEP_MEDIAN_US = 500.0
TARGET_RTF = 50.0


def _stats(samples_s: np.ndarray) -> dict[str, float]:
    a = np.asarray(samples_s, dtype=float)
    a = a[np.isfinite(a)] * 1e6
    if a.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan"), "n": 0}
    return {
        "median": round(float(np.median(a)), 1),
        "p99": round(float(np.percentile(a, 99)), 1),
        "max": round(float(a.max()), 1),
        "n": int(a.size),
    }


def bench(name: str, duration: float) -> dict[str, object]:
    cfg = load_config("paper")
    cascade = make_controller(name, cfg)
    run("paper-s1", cascade, cfg, duration=1.0)  # warm-up: design caches, generated modules, imports
    rec = run("paper-s1", cascade, cfg, duration=duration, seed=0)
    out: dict[str, object] = {
        "step_us": _stats(rec["time.step"]),
        "outer_us": _stats(rec["time.outer"]),
        "attitude_us": _stats(rec["time.attitude"]),
        "arm_us": _stats(rec["time.arm"]),
        "real_time_factor": round(float(rec.meta.real_time_factor), 2),
        "wall_s": round(float(rec.meta.wall_time_s), 3),
        "status": rec.meta.status,
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds of paper-s1 (default 20)")
    ap.add_argument("--controllers", nargs="+", default=["lpv-mpc", "ertf", "geometric"])
    args = ap.parse_args()
    out: dict[str, object] = {"scenario": "paper-s1", "duration_s": args.duration}
    for name in args.controllers:
        out[name] = bench(name, args.duration)
    checks = {}
    for name in ("lpv-mpc", "ertf"):
        r = out.get(name)
        if isinstance(r, dict):
            checks[name] = {
                "step_median_ok": r["step_us"]["median"] <= TARGET_STEP_MEDIAN_US,
                "real_time_factor_ok": r["real_time_factor"] >= TARGET_RTF,
            }
    out["targets"] = {"step_median_us": TARGET_STEP_MEDIAN_US, "real_time_factor": TARGET_RTF, "met": checks}
    out["machine"] = {
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "note": "CPU only (no accelerator used)",
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
