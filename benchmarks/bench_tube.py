"""Benchmark of the tube LPV-MPCs: per-step latency of the attitude and arm loops, design time.

Prints JSON:
  step_us        {attitude, arm}: {lpv, tighten, qp, total}: {median, p99, max} µs over every step of a
                 closed-loop ``lpv-mpc`` run on ``paper-s1`` (MuJoCo plant, ``--duration`` s, 40 Hz loops:
                 1200 steps each at the default 30 s). On the stage-by-stage path (``AEROMANIP_NATIVE=0``):
                 ``lpv``: evaluating the LPV model at the measured scheduling signals
                 (``LoopInfo.details['lpv_time_s']``); ``tighten``: prediction matrices, W, reachable sets,
                 the QP's H and f, and the tightened bounds (``TubeStep.tighten_time_s``). On the compiled
                 path (one call per period, ``code_path`` in the output): ``lpv`` is the loop's Python
                 before that call and ``tighten`` the call itself, the solve included. ``qp``: DAQP's
                 reported solve time (``TubeStep.qp_time_s``); ``total``: the whole loop call
                 (``LoopInfo.solve_time_s``: also the terminal rows, DAQP's update, the bookkeeping).
                 ``steps``: count. ``terminal_solves``: steps whose plan needed the terminal rows imposed
                 (``TubeLPVMPC.terminal_solves``; the others' plan met them without).
  design_s       in a fresh process with an empty temporary ``AEROMANIP_CACHE``: ``model_cold``: building
                 the paper model and touching every generated function (codegen, not part of the design);
                 then ``{attitude, arm}_cold``: the offline design (K, Schur check, P, rate bounds, terminal
                 set) with the model warm; ``{attitude, arm}_cached``: the same call again (load from disk);
                 ``{attitude, arm}_cached_fresh_process``: the first call in a second fresh process on that
                 cache (the model's codegen cache warm too).
  statuses       {attitude, arm}: the status counts of the run.
  targets, misses  step median <= 150 µs, p99 <= 1000 µs; design <= 60 s cold, <= 1 s cached.
Usage: python benchmarks/bench_tube.py [--duration 30] [--skip-design]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import Counter

import numpy as np

TARGETS = {"step_median_us": 150.0, "step_p99_us": 1000.0, "design_cold_s": 60.0, "design_cached_s": 1.0}
LOOPS = ("attitude", "arm")


class _Timed:
    """A cascade loop that keeps the timing split of every step."""

    def __init__(self, loop):
        self._loop = loop
        self.rows: list[tuple[float, float, float, float]] = []
        self.statuses: Counter = Counter()

    def __getattr__(self, name):
        return getattr(self._loop, name)

    def reset(self) -> None:
        self._loop.reset()
        self.rows.clear()
        self.statuses.clear()

    def __call__(self, *args):
        command, info = self._loop(*args)
        step = info.details["tube"]
        self.rows.append((info.details["lpv_time_s"], step.tighten_time_s, step.qp_time_s, info.solve_time_s))
        self.statuses[info.status] += 1
        return command, info


def _stats(seconds: np.ndarray) -> dict[str, float]:
    us = 1e6 * np.asarray(seconds)
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "max": float(us.max())}


def step_latency(duration: float) -> tuple[dict, dict, str]:
    """Closed-loop run with timed loops; returns per-loop stats, status counts and the run status."""
    from aeromanip import load_config
    from aeromanip.controllers.lpv_mpc import make_lpv_mpc
    from aeromanip.experiment import run

    cfg = load_config("paper")
    cascade = make_lpv_mpc(cfg)
    cascade.attitude, cascade.arm = _Timed(cascade.attitude), _Timed(cascade.arm)
    record = run("paper-s1", cascade, cfg, duration=duration, name="lpv-mpc")
    out, statuses = {}, {}
    for name in LOOPS:
        loop = getattr(cascade, name)
        rows = np.array(loop.rows)
        out[name] = {part: _stats(rows[:, i]) for i, part in enumerate(("lpv", "tighten", "qp", "total"))}
        out[name]["steps"] = int(rows.shape[0])
        out[name]["terminal_solves"] = int(loop.mpc.terminal_solves)
        out[name]["code_path"] = loop.code_path
        statuses[name] = dict(loop.statuses)
    return out, statuses, record.meta.status


def _child_design(mode: str) -> dict[str, float]:
    """Runs in a fresh process (``AEROMANIP_CACHE`` set by the parent): times the designs."""
    from aeromanip import load_config
    from aeromanip.controllers.arm import arm_design
    from aeromanip.controllers.attitude import attitude_design, attitude_lag
    from aeromanip.modelling import UAMModel

    cfg = load_config("paper")
    lag = attitude_lag(cfg)  # the design lpv-mpc's attitude loop uses
    t0 = time.perf_counter()
    model = UAMModel(cfg.uam, "paper")
    for name in model._fn:
        model._fn[name]
    out = {"model_cold" if mode == "cold" else "model_cached": time.perf_counter() - t0}
    designs = (("attitude", lambda c, m: attitude_design(c, m, lag=lag)), ("arm", arm_design))
    for name, fn in designs:
        t0 = time.perf_counter()
        fn(cfg, model)
        first = time.perf_counter() - t0
        if mode == "cold":
            out[f"{name}_cold"] = first
            t0 = time.perf_counter()
            fn(cfg, model)
            out[f"{name}_cached"] = time.perf_counter() - t0
        else:
            out[f"{name}_cached_fresh_process"] = first
    return out


def _in_fresh_process(mode: str, cache: str) -> dict[str, float]:
    env = dict(os.environ, AEROMANIP_CACHE=cache)
    res = subprocess.run(
        [sys.executable, __file__, "--child", mode], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def design_times() -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="aeromanip-bench-tube-") as cache:
        out = _in_fresh_process("cold", cache)
        out.update(_in_fresh_process("cached", cache))
    return out


def _misses(steps: dict, design: dict | None) -> list[str]:
    misses = []
    for name in LOOPS:
        total = steps[name]["total"]
        if total["median"] > TARGETS["step_median_us"]:
            misses.append(f"{name} step median {total['median']:.0f} µs > {TARGETS['step_median_us']:.0f} µs")
        if total["p99"] > TARGETS["step_p99_us"]:
            misses.append(f"{name} step p99 {total['p99']:.0f} µs > {TARGETS['step_p99_us']:.0f} µs")
        if design is None:
            continue
        if design[f"{name}_cold"] > TARGETS["design_cold_s"]:
            misses.append(
                f"{name} design cold {design[f'{name}_cold']:.1f} s > {TARGETS['design_cold_s']:.0f} s"
            )
        cached = max(design[f"{name}_cached"], design[f"{name}_cached_fresh_process"])
        if cached > TARGETS["design_cached_s"]:
            misses.append(f"{name} design cached {cached:.2f} s > {TARGETS['design_cached_s']:.0f} s")
    return misses


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="closed-loop run length, s (40 Hz loops)")
    ap.add_argument("--skip-design", action="store_true", help="skip the cold/cached design timing")
    ap.add_argument("--child", choices=("cold", "cached"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(_child_design(args.child)))
        return
    steps, statuses, run_status = step_latency(args.duration)
    design = None if args.skip_design else design_times()
    out = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
        },
        "scenario": "paper-s1",
        "duration_s": args.duration,
        "run_status": run_status,
        "step_us": steps,
        "statuses": statuses,
        "design_s": design,
        "targets": TARGETS,
        "misses": _misses(steps, design),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
