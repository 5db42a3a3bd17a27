"""Benchmark of DAQP's two entries at the tube loops' QP sizes: its Python binding and its C API.

After 2 s of a closed-loop ``lpv-mpc`` run on ``paper-s1`` (so that each loop's QP buffers hold a real
step's numbers), each loop's QP is handed over and solved ``--repeats`` times per round, in rounds that
alternate between

  binding   ``DenseQP.update`` (H, f, A and the bounds) then ``DenseQP.solve``: DAQP through its Python
            binding, as the stage-by-stage path calls it;
  c_api     ``CompiledDAQP.solve``: the same through ``kernels/daqp.c``, called here from Python (a compiled
            loop calls ``qp_solve`` from C, without this call's ctypes overhead).

Prints JSON: per loop, the median µs of each entry, DAQP's own reported solve time, and the ratio.

Usage: ``python benchmarks/bench_daqp.py [--repeats 2000] [--rounds 5]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from aeromanip import load_config
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    cfg = load_config("paper")
    cascade = make_controller("lpv-mpc", cfg)
    run("paper-s1", cascade, cfg, duration=2.0)
    out: dict[str, object] = {"load_average": list(os.getloadavg())}
    for name in ("attitude", "arm"):
        mpc = getattr(cascade, name).mpc
        qp, compiled = mpc.qp, getattr(mpc, "_compiled_qp", None)
        if compiled is None:
            out[name] = "no compiled step (no compiler, or another daqp release)"
            continue

        def binding(qp=qp):
            qp.update(f_changed=True, bounds_changed=True, H_changed=True, A_changed=True)
            return qp.solve()

        samples: dict[str, list[float]] = {"binding": [], "c_api": []}
        for _ in range(args.rounds):
            samples["binding"] += _time(binding, args.repeats)
            samples["c_api"] += _time(compiled.solve, args.repeats)
        med = {k: float(np.median(v)) * 1e6 for k, v in samples.items()}
        out[name] = {
            "variables": qp.n,
            "rows": qp.m,
            "binding_us": round(med["binding"], 2),
            "c_api_us": round(med["c_api"], 2),
            "daqp_solve_us": round(binding().solve_time * 1e6, 2),
            "c_api_over_binding": round(med["c_api"] / med["binding"], 3),
        }
    out["machine"] = {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
