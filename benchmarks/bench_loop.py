"""Benchmark of the closed loop: LMPC and attitude-reference steps, and the real-time factor of paper-s1.

Prints JSON:
  lmpc_step_us             {median, p99}: one TranslationalLMPC step on the paper-s1 reference (preview of
                           N = 8 points), measured inside a geometric closed loop (so warm-started and with
                           the states the loop really visits)
  attitude_reference_us    {median, p99}: one AttitudeReference step (eqs. 19-21 and the body-rate law)
  outer_loop_us            {median, p99}: the whole outer loop (preview, LMPC, reaction terms, reference)
  control_step_us          {median, p99}: one whole cascade call of geometric
  real_time_factor         {RK4, implicitfast}: simulated / wall time of the full paper-s1 (40 s) with
                           geometric, plant integrator RK4 and implicitfast: the median of ``--repeats``
                           runs, each on a cascade warmed by a 1 s run (``runs``: every run's figure)
  default_integrator       the paper config's ``sim.integrator``; its figure is the one held to the target
  targets                  lmpc median <= 100 us; real-time factor >= 100
Usage: python benchmarks/bench_loop.py [--duration 40] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from aeromanip import load_config
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run


def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e6
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "n": int(a.size)}


class _Timed:
    """Wraps a callable and keeps the wall time of each call."""

    def __init__(self, fn):
        self.fn, self.samples = fn, []

    def __getattr__(self, name):
        return getattr(self.fn, name)

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = self.fn(*args, **kwargs)
        self.samples.append(time.perf_counter() - t0)
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config("paper")
    cascade = make_controller("geometric", cfg)
    run("paper-s1", cascade, cfg, duration=1.0)  # warm caches and imports
    lmpc = cascade.outer.lmpc = _Timed(cascade.outer.lmpc)
    aref = cascade.outer.attitude_reference = _Timed(cascade.outer.attitude_reference)
    rec = run("paper-s1", cascade, cfg, duration=args.duration)
    out: dict[str, object] = {
        "lmpc_step_us": _stats(lmpc.samples),
        "attitude_reference_us": _stats(aref.samples),
        "outer_loop_us": _stats([s for s in rec["time.outer"] if np.isfinite(s)]),
        "control_step_us": _stats([s for s in rec["time.step"] if np.isfinite(s)]),
    }
    rtf = {}
    for integrator in ("RK4", "implicitfast"):
        c = load_config("paper", overrides={"sim": {"integrator": integrator}})
        casc = make_controller("geometric", c)
        run("paper-s1", casc, c, duration=1.0)  # first calls outside the measurement
        runs = [run("paper-s1", casc, c, duration=args.duration) for _ in range(args.repeats)]
        rtf[integrator] = {
            "real_time_factor": float(np.median([r.meta.real_time_factor for r in runs])),
            "runs": [round(r.meta.real_time_factor, 1) for r in runs],
            "status": sorted({r.meta.status for r in runs}),
        }
    out["real_time_factor"] = rtf
    out["default_integrator"] = cfg.sim.integrator
    out["duration_s"] = args.duration
    out["targets"] = {"lmpc_median_us": 100.0, "real_time_factor": 100.0}
    out["machine"] = platform.processor() or platform.machine()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
