"""Per-step latency of the translational LMPC and of the attitude reference at the paper sizes.

Prints JSON. The LMPC runs in closed loop on its own discrete model (13) tracking the paper-s1 circle
(N = 8, dt = 0.05, Table II weights), so the QP sees realistic warm data; the attitude reference is fed
the LMPC forces with constant reaction terms of arm size. Target: LMPC median <= 100 µs.

Usage: ``python benchmarks/bench_lmpc.py [--steps 4000]``
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from dataclasses import replace

import numpy as np

from aeromanip.config import load_config
from aeromanip.controllers import AttitudeReference, TranslationalLMPC


def _stats(t: np.ndarray) -> dict:
    us = 1e6 * t
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "n": int(us.size),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    args = ap.parse_args()

    cfg = load_config("paper")
    lmpc = TranslationalLMPC(cfg)
    att = AttitudeReference(cfg.controller.attitude_gain)
    om = 2.0 * math.pi / 20.0

    def r_at(t: float) -> np.ndarray:
        s, c = math.sin(om * t), math.cos(om * t)
        return np.array([1.5 * s, 1.5 * om * c, 1.5 * c - 1.5, -1.5 * om * s, 1.0 + 0.1 * t, 0.1])

    n, dt, N = args.steps, lmpc.dt, lmpc.N
    refs = np.array([[r_at(dt * (k + i + 1)) for i in range(N)] for k in range(n)])
    M_f, f_bar = np.array([0.01, -0.02, 0.05]), np.array([0.3, -0.1, -4.9])
    gdist = lmpc.Bd_m @ np.array([0.0, 0.0, -lmpc.g])
    t_lmpc, t_lmpc_const, t_att = np.empty(n), np.empty(n), np.empty(n)
    x, euler = r_at(0.0), np.zeros(3)
    fallbacks, iters = 0, 0
    for k in range(n):
        t = k * dt
        t0 = time.perf_counter()
        u, info = lmpc(t, x, refs[k])
        t1 = time.perf_counter()
        out = att(t, u, 0.0, M_f, f_bar, euler)
        t2 = time.perf_counter()
        t_lmpc[k], t_att[k] = t1 - t0, t2 - t1
        fallbacks += info.fallback
        iters += info.iterations
        x = lmpc.A_m @ x + lmpc.B_m @ u + gdist
        euler = out.euler
    # Constant reference (6,): the cheaper path (no trajectory term).
    lmpc.reset()
    x = np.zeros(6)
    ref = np.array([1.0, 0.0, -1.0, 0.0, 0.5, 0.0])
    for k in range(n):
        t0 = time.perf_counter()
        u, _ = lmpc(k * dt, x, ref)
        t_lmpc_const[k] = time.perf_counter() - t0
        x = lmpc.A_m @ x + lmpc.B_m @ u + gdist
    # Active constraints: 20 m steps from rest with a position-weighted tuning (velocity and tilt bounds
    # bind for seconds), restarted every 10 s.
    hard = TranslationalLMPC(
        cfg, params=replace(cfg.controller.translation, Q=np.r_[[1.0] * 6, [100.0, 5.0] * 3])
    )
    t_active, active_iters = np.empty(n), 0
    x = np.zeros(6)
    ref = np.array([20.0, 0.0, -20.0, 0.0, 10.0, 0.0])
    for k in range(n):
        if k % 200 == 0:
            hard.reset()
            x = np.zeros(6)
        t0 = time.perf_counter()
        u, info = hard(k * dt, x, ref)
        t_active[k] = time.perf_counter() - t0
        active_iters += info.iterations
        x = hard.A_m @ x + hard.B_m @ u + gdist
    lm = _stats(t_lmpc)
    print(
        json.dumps(
            {
                "lmpc_step": lm | {"target_median_us": 100.0, "meets_target": lm["median_us"] <= 100.0},
                "lmpc_step_constant_ref": _stats(t_lmpc_const),
                "lmpc_step_active_constraints": _stats(t_active) | {"mean_qp_iterations": active_iters / n},
                "attitude_reference_step": _stats(t_att),
                "sizes": {
                    "horizon": N,
                    "qp_variables": lmpc.qp.n,
                    "qp_constraints": lmpc.qp.m,
                    "input_rows": lmpc.n_input_rows,
                    "velocity_rows": lmpc.n_vel_rows,
                },
                "mean_qp_iterations": iters / n,
                "fallbacks": int(fallbacks),
                "machine": platform.processor() or platform.machine(),
                "python": platform.python_version(),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
