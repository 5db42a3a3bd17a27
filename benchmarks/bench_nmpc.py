"""Benchmark of the whole-body NMPC against the cascades: step time, real-time factor and tracking in one run.

For each controller (default ``nmpc``, ``nmpc-converged``, ``lpv-mpc``, ``ertf``, ``geometric``) it runs
``paper-s1`` for ``--duration`` simulated seconds, after a 1 s warm-up run on the same controller object
(caches, imports). ``--repeats`` runs per controller are interleaved (controller order rotates each round)
so a machine shared with other work loads every controller alike. It prints JSON:

  <controller>.step_ms           {median, p99, max, n}: one whole controller call (``time.step``), ms
  <controller>.real_time_factor  simulated / wall time of a run, plant included (median over the repeats)
  <controller>.iae               per state of the last repeat (null where the controller has no such loop)
  <controller>.statuses          per loop, how many steps ended with each status
  ratio_nmpc_over_lpv_mpc        {median, p99}: nmpc's step time over lpv-mpc's
  targets                        nmpc step median <= 1.0 ms, p99 <= 2.0 ms
  machine                        processor, CPU count, load average at the start, Python and NumPy versions

With ``--frontier FILE.png`` it also runs the frontier of ``aeromanip reproduce``'s report
(:mod:`aeromanip.reporting.frontier`: ``nmpc`` at horizons 10/20/40 and 1/2/3 iterations per step and the
cascades, all with ``sim.compute_delay = "measured"``) on ``--duration`` s and draws it to FILE.

Usage: ``python benchmarks/bench_nmpc.py [--duration 20] [--repeats 2] [--controllers NAME ...]
[--frontier docs/figures/nmpc-frontier.png]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from aeromanip import load_config
from aeromanip.controllers.registry import make_controller, unavailable_reason
from aeromanip.experiment import run
from aeromanip.metrics import compute_metrics
from aeromanip.reporting.frontier import draw, run_frontier, task_error

CONTROLLERS = ("nmpc", "nmpc-converged", "lpv-mpc", "ertf", "geometric")
TARGET_MEDIAN_MS, TARGET_P99_MS = 1.0, 2.0
SCENARIO = "paper-s1"


def _stats(samples_s: np.ndarray) -> dict[str, float]:
    a = np.asarray(samples_s, dtype=float)
    a = a[np.isfinite(a)] * 1e3
    if a.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan"), "n": 0}
    return {
        "median": round(float(np.median(a)), 4),
        "p99": round(float(np.percentile(a, 99)), 4),
        "max": round(float(a.max()), 4),
        "n": int(a.size),
    }


def compare(names: list[str], duration: float, repeats: int) -> dict[str, object]:
    cfg = load_config("paper")
    ctrls = {}
    for name in names:
        if (reason := unavailable_reason(name)) is not None:
            print(f"bench_nmpc: {name} skipped: {reason}", file=sys.stderr)
            continue
        ctrls[name] = make_controller(name, cfg)
        run(SCENARIO, ctrls[name], cfg, duration=1.0)  # warm-up
    recs: dict[str, list] = {n: [] for n in ctrls}
    order = list(ctrls)
    for r in range(repeats):
        for name in order[r % len(order) :] + order[: r % len(order)]:
            recs[name].append(run(SCENARIO, ctrls[name], cfg, duration=duration, seed=0))
    out: dict[str, object] = {}
    for name, rs in recs.items():
        m = compute_metrics(rs[-1], cfg)
        out[name] = {
            "step_ms": _stats(np.concatenate([x["time.step"] for x in rs])),
            "real_time_factor": round(float(np.median([x.meta.real_time_factor for x in rs])), 2),
            "iae": {k: (None if v is None else round(v, 4)) for k, v in m.iae.items()},
            "task_error": round(task_error(m.iae), 4),
            "statuses": {lp: dict(v) for lp, v in m.statuses.items() if v},
            "status": sorted({x.meta.status for x in rs}),
        }
    if "nmpc" in out and "lpv-mpc" in out:
        a, b = out["nmpc"]["step_ms"], out["lpv-mpc"]["step_ms"]
        out["ratio_nmpc_over_lpv_mpc"] = {k: round(a[k] / b[k], 2) for k in ("median", "p99")}
    return out


def frontier(duration: float, path: Path) -> dict[str, object]:
    """The report's frontier (:mod:`aeromanip.reporting.frontier`) on ``duration`` s, drawn to ``path``."""
    f = run_frontier(load_config("paper"), window_s=duration, log=lambda s: print(s, file=sys.stderr))
    draw(f, path)
    return f.to_json() | {"figure": str(path)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds of paper-s1 (default 20)")
    ap.add_argument("--repeats", type=int, default=2, help="interleaved runs per controller (default 2)")
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    ap.add_argument("--frontier", type=Path, default=None, help="also draw the frontier figure to this file")
    args = ap.parse_args()
    out: dict[str, object] = {"scenario": SCENARIO, "duration_s": args.duration}
    out |= compare(args.controllers, args.duration, args.repeats)
    out["targets"] = {"nmpc_step_median_ms": TARGET_MEDIAN_MS, "nmpc_step_p99_ms": TARGET_P99_MS}
    if args.frontier is not None:
        out["frontier"] = frontier(args.duration, args.frontier)
    out["machine"] = {
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
