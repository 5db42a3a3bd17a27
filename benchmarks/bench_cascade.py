"""Benchmark of the full cascade: control-step latency, per-stage split and real-time factor on ``paper-s1``.

For each controller (default ``lpv-mpc``, ``ertf``, ``geometric``) it warms the cascade up (a 1 s run:
design caches, generated modules, imports), then runs ``paper-s1`` for ``--duration`` simulated seconds
``--repeats`` times on the same cascade, then once more with the stages timed. Prints one JSON document:

  <controller>.step_us            {mean, median, p99, max, n}: one whole cascade call (``time.step``), µs,
                                  pooled over the repeats
  <controller>.step_with_outer_us, step_without_outer_us
                                  the same over the periods where the 20 Hz outer loop ran / did not run
                                  (the pooled median jumps between the two)
  <controller>.outer_us, attitude_us, arm_us
                                  {mean, median, p99, max, n}: each loop's own call (``time.<loop>``)
  <controller>.split_us           per loop, the median µs of each stage, from the timed run:
                                  ``model`` (the model's generated functions: RNE reaction terms,
                                  M, C, G of the arm), ``lpv`` (LPV evaluation along the horizon),
                                  ``tightening`` (prediction, W(i|k), tube, margins, QP data and bounds:
                                  ``TubeStep.tighten_time_s``), ``qp`` (DAQP's own reported solve time),
                                  ``glue`` (the loop's call minus the stages: Python between the native
                                  calls, DAQP's update, terminal rows, bookkeeping); the outer loop has
                                  ``model`` (reaction-force terms), ``qp`` (the LMPC's DAQP time) and ``glue``
                                  (the rest of the LMPC and the attitude reference); on its compiled path
                                  (``code_path`` ``compiled``) the stages inside its one call: ``lmpc``
                                  (horizon reference, QP data, bookkeeping), ``qp`` (DAQP's update and
                                  solve), ``model``, ``reference`` (the attitude reference), ``glue`` the
                                  Python around it; ``cascade_glue``: the
                                  step minus its loops (signal estimates, the settle step, the command
                                  and info objects).
                                  A loop on the compiled path (``code_path`` ``compiled``) times the same
                                  stages inside its one call (``TubeLPVMPC.stage_s``): ``model``, ``lpv``
                                  (with the monitors), ``tightening`` (with the QP data), ``qp`` (DAQP's
                                  update and solve, not only its reported solve time) and ``plan`` (the
                                  terminal check and the plan); ``glue`` is the Python around the call.
                                  Stage timers add about 0.2 µs per timed call; the headline figures come
                                  from the untimed repeats.
  <controller>.rare_paths         from one more run: periods, ``terminal_periods`` (a loop imposed its
                                  terminal rows: cutting-plane rounds), how many of them took over
                                  300 µs, the p99 of the other periods (µs), ``terminal_rounds`` (QPs
                                  solved with some of the rows, over the run), ``terminal_full`` (steps
                                  whose rounds ran out: every row imposed) and ``lag_saturated_periods``
                                  (the attitude's lag step through the allocation's saturating branch);
                                  null without tube loops
  <controller>.real_time_factor   simulated / wall time of a ``--duration`` run (includes the plant's 1 kHz
                                  physics and the recording): median of the repeats (``..._runs``: each)
  <controller>.code_path          which implementation ran, per loop (``compiled``: one compiled call per
                                  step, DAQP's solve included; ``compiled-mpc``: the tube MPC's step one
                                  call, the model and LPV stage by stage; for the outer loop
                                  ``compiled``: its period one call, ``compiled-lmpc``: its LMPC one
                                  call; ``numpy``; ``python``: no tube kernels), the
                                  model's code-generation backend, and the plant's period
                                  (``compiled`` or ``python``)
  <controller>.status             how the runs ended
  targets, met                    lpv-mpc: step mean <= 100 µs, p99 <= 300 µs, outer loop <= 25 µs, each tube
                                  loop <= 35 µs (medians), real-time factor >= 110 at 40 s
  machine                         processor, CPU count, Python and NumPy versions

Timings are wall-clock on whatever machine runs it (CPU only). Compare figures only from the same machine.

Usage: ``python benchmarks/bench_cascade.py [--duration 40] [--repeats 3] [--controllers NAME ...]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections import defaultdict

import numpy as np

from aeromanip import load_config, native
from aeromanip.controllers.cascade import code_path
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run

TARGETS = {
    "step_mean_us": 100.0,
    "step_p99_us": 300.0,
    "outer_median_us": 25.0,
    "tube_loop_median_us": 35.0,
    "real_time_factor": 110.0,
}


def _stats(samples_s: np.ndarray) -> dict[str, float]:
    a = np.asarray(samples_s, dtype=float)
    a = a[np.isfinite(a)] * 1e6
    if a.size == 0:
        return {**{k: float("nan") for k in ("mean", "median", "p99", "max")}, "n": 0}
    return {
        "mean": round(float(a.mean()), 1),
        "median": round(float(np.median(a)), 1),
        "p99": round(float(np.percentile(a, 99)), 1),
        "max": round(float(a.max()), 1),
        "n": int(a.size),
    }


class _Stages:
    """Wall time per stage of the current loop step, µs; one row per loop step."""

    def __init__(self) -> None:
        self.current: dict[str, float] = defaultdict(float)
        self.rows: dict[str, list[dict[str, float]]] = defaultdict(list)

    def timed(self, fn, stage: str):
        current = self.current

        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                current[stage] += time.perf_counter() - t0

        return wrapper

    def close(self, loop: str, total_s: float, **known_s: float) -> None:
        row = {k: v * 1e6 for k, v in self.current.items()}
        row.update({k: v * 1e6 for k, v in known_s.items()})
        row["glue"] = total_s * 1e6 - sum(row.values())
        row["total"] = total_s * 1e6
        self.rows[loop].append(row)
        self.current.clear()

    def medians(self) -> dict[str, dict[str, float]]:
        out = {}
        for loop, rows in self.rows.items():
            keys = sorted({k for r in rows for k in r})
            out[loop] = {k: round(float(np.median([r.get(k, 0.0) for r in rows])), 2) for k in keys}
            out[loop]["steps"] = len(rows)
        return out


def _instrument(cascade, stages: _Stages) -> bool:
    """Wrap the stages of a tube cascade's loops (instance attributes only); False if it has none."""
    att, arm, outer = (getattr(cascade, k, None) for k in ("attitude", "arm", "outer"))
    if not (hasattr(att, "_horizon") and hasattr(arm, "_params") and hasattr(outer, "lmpc")):
        return False
    model = att.model
    for name in ("reaction", "reaction_wrench"):
        if hasattr(model, name):
            setattr(model, name, stages.timed(getattr(model, name), "model"))
    att._horizon = stages.timed(att._horizon, "lpv")
    params = arm._params
    params.model.arm_terms = stages.timed(params.model.arm_terms, "model")
    params._lpv = stages.timed(params._lpv, "lpv")
    outer.reaction_force = stages.timed(outer.reaction_force, "model")

    def wrap_loop(loop, name: str):
        call = loop.__call__

        def timed_loop(*args, **kwargs):
            stages.current.clear()
            cmd, info = call(*args, **kwargs)
            step = info.details.get("tube") if info.details else None
            if step is not None:
                if getattr(loop, "compiled", False):  # one call: its stages timed inside it
                    model, lpv, tightening, daqp, plan = loop.mpc.stage_s
                    stages.close(
                        name,
                        info.solve_time_s,
                        model=model,
                        lpv=lpv,
                        tightening=tightening,
                        qp=daqp,
                        plan=plan,
                    )
                else:
                    stages.close(name, info.solve_time_s, tightening=step.tighten_time_s, qp=step.qp_time_s)
            else:
                stages.close(name, info.solve_time_s)
            return cmd, info

        return timed_loop

    cascade.attitude = _Proxy(att, wrap_loop(att, "attitude"))
    cascade.arm = _Proxy(arm, wrap_loop(arm, "arm"))
    lmpc_call = outer.lmpc.__call__
    lmpc_qp: list[float] = []

    def timed_lmpc(*args, **kwargs):
        u, info = lmpc_call(*args, **kwargs)
        lmpc_qp.append(info.qp_time_s)
        return u, info

    outer.lmpc = _Proxy(outer.lmpc, timed_lmpc)
    outer_call = outer.__call__

    def timed_outer(*args, **kwargs):
        stages.current.clear()
        lmpc_qp.clear()
        cmd, info = outer_call(*args, **kwargs)
        inside = getattr(outer, "stage_s", None)
        if inside is not None:  # one compiled call: its stages timed inside it
            lmpc, daqp, model, reference = inside
            stages.close("outer", info.solve_time_s, lmpc=lmpc, qp=daqp, model=model, reference=reference)
        else:
            stages.close("outer", info.solve_time_s, qp=sum(lmpc_qp))
        return cmd, info

    cascade.outer = _Proxy(outer, timed_outer)
    return True


class _Proxy:
    """An object whose call is replaced; everything else is the wrapped object's."""

    def __init__(self, inner, call):
        self.__dict__["_inner"], self.__dict__["_call"] = inner, call

    def __call__(self, *args, **kwargs):
        return self._call(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def __setattr__(self, name, value):
        setattr(self._inner, name, value)


def _rare_paths(cascade, cfg, duration: float) -> dict[str, object] | None:
    """One more run, counting the periods that take a rare path (the terminal rows imposed, with their
    rounds) and the lag steps through a saturating allocation; with the p99 of the other periods. None for
    a cascade without tube loops."""
    mpcs = [
        lp.mpc
        for lp in (cascade.attitude, cascade.arm)
        if hasattr(getattr(lp, "mpc", None), "terminal_solves")
    ]
    if not mpcs:
        return None
    terminal: list[bool] = []

    def counted(*args, **kwargs):
        before = sum(m.terminal_solves for m in mpcs)
        result = cascade(*args, **kwargs)
        terminal.append(sum(m.terminal_solves for m in mpcs) > before)
        return result

    rec = run("paper-s1", _Proxy(cascade, counted), cfg, duration=duration, seed=0)
    flags = np.array(terminal)
    step = np.asarray(rec["time.step"])[: flags.size]
    return {
        "periods": int(flags.size),
        "terminal_periods": int(flags.sum()),
        "terminal_periods_over_300us": int((step[flags] > 300e-6).sum()),
        "step_p99_us_other_periods": _stats(step[~flags])["p99"],
        "terminal_rounds": sum(m.terminal_rounds for m in mpcs),
        "terminal_full": sum(m.terminal_full for m in mpcs),
        "lag_saturated_periods": getattr(cascade.attitude, "lag_saturations", None),
    }


def _code_path(cascade, rec) -> dict[str, object]:
    plant = rec.meta.code_path["plant"]
    return {"native_enabled": native.native_enabled(), **code_path(cascade), "plant": plant}


def bench(name: str, duration: float, repeats: int) -> dict[str, object]:
    cfg = load_config("paper")
    cascade = make_controller(name, cfg)
    run("paper-s1", cascade, cfg, duration=1.0)  # warm-up: design caches, generated modules, imports
    recs = [run("paper-s1", cascade, cfg, duration=duration, seed=0) for _ in range(repeats)]

    def pooled(signal: str, mask: str | None = None) -> dict[str, float]:
        parts = []
        for r in recs:
            a = r[signal]
            if mask is not None:
                ran = np.isfinite(r["time.outer"])
                a = a[ran] if mask == "with" else a[~ran]
            parts.append(a)
        return _stats(np.concatenate(parts))

    rtfs = [float(r.meta.real_time_factor) for r in recs]
    out: dict[str, object] = {
        "code_path": _code_path(cascade, recs[0]),
        "step_us": pooled("time.step"),
        "step_with_outer_us": pooled("time.step", "with"),
        "step_without_outer_us": pooled("time.step", "without"),
        "outer_us": pooled("time.outer"),
        "attitude_us": pooled("time.attitude"),
        "arm_us": pooled("time.arm"),
        "real_time_factor": round(float(np.median(rtfs)), 2),
        "real_time_factor_runs": [round(x, 2) for x in rtfs],
        "status": sorted({r.meta.status for r in recs}),
        "integrator": cfg.sim.integrator,
    }
    out["rare_paths"] = _rare_paths(cascade, cfg, duration)
    stages = _Stages()
    if _instrument(cascade, stages):
        timed = run("paper-s1", cascade, cfg, duration=duration, seed=0)
        split = stages.medians()
        loops = np.nansum([timed[f"time.{lp}"] for lp in ("outer", "attitude", "arm")], axis=0)
        split["cascade_glue"] = round(float(np.nanmedian(timed["time.step"] - loops) * 1e6), 2)
        out["split_us"] = split
    return out


def _met(r: dict) -> dict[str, bool]:
    return {
        "step_mean": r["step_us"]["mean"] <= TARGETS["step_mean_us"],
        "step_p99": r["step_us"]["p99"] <= TARGETS["step_p99_us"],
        "outer": r["outer_us"]["median"] <= TARGETS["outer_median_us"],
        "attitude": r["attitude_us"]["median"] <= TARGETS["tube_loop_median_us"],
        "arm": r["arm_us"]["median"] <= TARGETS["tube_loop_median_us"],
        "real_time_factor": r["real_time_factor"] >= TARGETS["real_time_factor"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0, help="simulated seconds of paper-s1 (default 40)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per controller (default 3)")
    ap.add_argument("--controllers", nargs="+", default=["lpv-mpc", "ertf", "geometric"])
    args = ap.parse_args()
    out: dict[str, object] = {"scenario": "paper-s1", "duration_s": args.duration, "repeats": args.repeats}
    for name in args.controllers:
        out[name] = bench(name, args.duration, args.repeats)
    lpv = out.get("lpv-mpc")
    out["targets"] = {**TARGETS, "met": _met(lpv) if isinstance(lpv, dict) else None}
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
