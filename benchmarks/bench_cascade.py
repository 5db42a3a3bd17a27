"""Benchmark of the full cascade: control-step latency and real-time factor on ``paper-s1``.

For each of ``lpv-mpc``, ``ertf`` and ``geometric`` (reference) it runs ``paper-s1`` for ``--duration``
simulated seconds (after a 1 s warm-up run that fills caches and imports) and prints JSON:

  <controller>.step_us       {median, p99, max, n}: one whole cascade call (``time.step``: outer loop when
                             due, attitude and arm loops, the recorded reaction estimate), µs
  <controller>.outer_us      {median, p99, n}: the outer loop (LMPC + attitude reference) when it ran
  <controller>.attitude_us   {median, p99, n}: the attitude loop (model, LPV build, tube, QP)
  <controller>.arm_us        {median, p99, n}: the arm loop
  <controller>.real_time_factor  simulated / wall time of a run (``record.meta.real_time_factor``:
                             includes the plant's physics, 2.9 µs (implicitfast, the paper config) or
                             10.3 µs (RK4) per 1 ms step, and the recording): the median of ``--repeats``
                             runs on the same warmed cascade (``real_time_factor_runs``: each run's)
  <controller>.status        how the run ended
  targets                    step median <= 500 µs; real-time factor >= 50 (lpv-mpc and ertf)
  machine                    processor, CPU count, Python and NumPy versions

Timings are wall-clock on whatever machine runs it (CPU only; no accelerator is used).

The step statistics pool the steps of every repeat.

Usage: ``python benchmarks/bench_cascade.py [--duration 20] [--repeats 3] [--controllers NAME ...]``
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


def bench(name: str, duration: float, repeats: int) -> dict[str, object]:
    cfg = load_config("paper")
    cascade = make_controller(name, cfg)
    run("paper-s1", cascade, cfg, duration=1.0)  # warm-up: design caches, generated modules, imports
    recs = [run("paper-s1", cascade, cfg, duration=duration, seed=0) for _ in range(repeats)]

    def pooled(signal: str) -> dict[str, float]:
        return _stats(np.concatenate([r[signal] for r in recs]))

    rtfs = [float(r.meta.real_time_factor) for r in recs]
    return {
        "step_us": pooled("time.step"),
        "outer_us": pooled("time.outer"),
        "attitude_us": pooled("time.attitude"),
        "arm_us": pooled("time.arm"),
        "real_time_factor": round(float(np.median(rtfs)), 2),
        "real_time_factor_runs": [round(x, 2) for x in rtfs],
        "status": sorted({r.meta.status for r in recs}),
        "integrator": cfg.sim.integrator,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds of paper-s1 (default 20)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per controller (default 3)")
    ap.add_argument("--controllers", nargs="+", default=["lpv-mpc", "ertf", "geometric"])
    args = ap.parse_args()
    out: dict[str, object] = {"scenario": "paper-s1", "duration_s": args.duration}
    for name in args.controllers:
        out[name] = bench(name, args.duration, args.repeats)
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
