"""Benchmark of the symbolic model: cold derivation, cached load, µs per call.

Prints JSON, for the paper arm (``configs/paper.toml``) and both couplings:
  cold_s                 {paper, exact}: in a fresh process with an empty temporary ``AEROMANIP_CACHE``,
                         ``UAMModel(cfg.uam, coupling)`` plus touching every generated function of
                         ``model._fn`` (derivation, code generation, compiling, writing the cache), s
  cached_load_s          {paper, exact}: in a fresh process with that (now warm) cache, the same: model
                         construction and importing every generated function, s (``import_s``: importing
                         aeromanip.modelling itself, sympy included, before the clock starts)
  function_us            {coupling: {name: µs}}: one call of each generated function with the argument
                         arrays model.py passes (``arm_mcg``: the M, C, G part of ``arm_terms``)
  backend                the code-generation backend measured (``c`` or ``python``, see
                         aeromanip.modelling.codegen; ``AEROMANIP_CODEGEN`` chooses)
  method_us              {coupling: {name: µs}}: the public methods forward_dynamics, reaction,
                         reaction_wrench, arm_terms (argument conversion and unpacking included)
  targets                cached load <= 0.5 s, each generated function <= 10 µs/call, cold <= 30 s (3 links)
  misses                 every figure above its target
Per-call figures are the median over ``--batches`` batches of ``--calls`` calls each (per-call mean of a
batch), at random states. Usage: python benchmarks/bench_model.py [--batches 51] [--calls 200]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

COUPLINGS = ("paper", "exact")
TARGETS = {"cached_load_s": 0.5, "function_us": 10.0, "cold_s": 30.0}


def _child_load(coupling: str) -> dict[str, float]:
    """Runs in a fresh process: import, then time model construction + every generated function."""
    t0 = time.perf_counter()
    from aeromanip import load_config
    from aeromanip.modelling import UAMModel

    cfg = load_config("paper")
    t1 = time.perf_counter()
    model = UAMModel(cfg.uam, coupling)
    for name in model._fn:
        model._fn[name]
    t2 = time.perf_counter()
    return {"import_s": t1 - t0, "load_s": t2 - t1, "functions": len(model._fn)}


def _in_fresh_process(coupling: str, cache: str) -> dict[str, float]:
    env = dict(os.environ, AEROMANIP_CACHE=cache)
    out = subprocess.run(
        [sys.executable, __file__, "--child", coupling],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _per_call_us(fn, batches: int, calls: int) -> float:
    fn()  # first call outside the clock
    samples = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(samples)


def _timings(coupling: str, batches: int, calls: int) -> tuple[dict[str, float], dict[str, float], str]:
    import numpy as np

    from aeromanip import Inputs, State, load_config
    from aeromanip.modelling import UAMModel
    from aeromanip.modelling.derivation import ARGUMENTS

    cfg = load_config("paper")
    n = cfg.uam.n_joints
    model = UAMModel(cfg.uam, coupling)
    rng = np.random.default_rng(0)
    s = State(
        pos=rng.normal(size=3),
        vel=rng.normal(size=3),
        euler=rng.uniform(-0.5, 0.5, 3),
        omega=rng.normal(size=3),
        q=rng.uniform(-1.0, 1.0, n),
        dq=rng.normal(size=n),
    )
    u = Inputs(f_z=55.0, tau=rng.normal(size=3), tau_arm=rng.normal(size=n))
    ddq, domega, f_z = rng.normal(size=n), rng.normal(size=3), 55.0
    # The argument groups of each generated function (derivation.ARGUMENTS), as model.py passes them.
    L = dict(q=s.q, dq=s.dq, ddq=ddq, w=s.omega, dw=domega, f_z=(f_z,))
    groups = dict(ARGUMENTS, arm_mcg=ARGUMENTS["arm_terms"])  # arm_mcg: the leading part of arm_terms
    fn_us = {}
    for name in model._fn:
        if name not in groups:
            raise SystemExit(f"bench_model: no argument order known for generated function {name!r}")
        f, args = model._fn[name], [L[g] for g in groups[name]]
        fn_us[name] = _per_call_us(lambda f=f, args=args: f(*args), batches, calls)
    methods = {
        "forward_dynamics": lambda: model.forward_dynamics(s, u),
        "reaction": lambda: model.reaction(s, ddq, domega, f_z),
        "reaction_wrench": lambda: model.reaction_wrench(s, ddq, domega, f_z),
        "arm_terms": lambda: model.arm_terms(s, domega, f_z),
        "arm_mcg": lambda: model.arm_mcg(s, domega, f_z),
        "reaction_force_terms": lambda: model.reaction_force_terms(s, ddq, domega),
    }
    m_us = {k: _per_call_us(fn, batches, calls) for k, fn in methods.items()}
    return fn_us, m_us, model._fn.backend


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=51)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--child", choices=COUPLINGS, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(_child_load(args.child)))
        return
    out: dict[str, object] = {
        "cold_s": {},
        "cached_load_s": {},
        "import_s": {},
        "function_us": {},
        "method_us": {},
    }
    with tempfile.TemporaryDirectory(prefix="aeromanip-bench-") as root:
        for coupling in COUPLINGS:
            cache = os.path.join(root, coupling)  # a fresh cache per coupling: each cold run derives all
            cold = _in_fresh_process(coupling, cache)
            warm = _in_fresh_process(coupling, cache)
            out["cold_s"][coupling] = cold["load_s"]
            out["cached_load_s"][coupling] = warm["load_s"]
            out["import_s"][coupling] = warm["import_s"]
        os.environ["AEROMANIP_CACHE"] = os.path.join(root, "exact")  # per-call timings use the fresh caches
        for coupling in COUPLINGS:
            os.environ["AEROMANIP_CACHE"] = os.path.join(root, coupling)
            out["function_us"][coupling], out["method_us"][coupling], out["backend"] = _timings(
                coupling, args.batches, args.calls
            )
    misses = []
    for c in COUPLINGS:
        if out["cold_s"][c] > TARGETS["cold_s"]:
            misses.append(f"cold_s.{c} = {out['cold_s'][c]:.1f} > {TARGETS['cold_s']}")
        if out["cached_load_s"][c] > TARGETS["cached_load_s"]:
            misses.append(f"cached_load_s.{c} = {out['cached_load_s'][c]:.3f} > {TARGETS['cached_load_s']}")
        for name, us in out["function_us"][c].items():
            if us > TARGETS["function_us"]:
                misses.append(f"function_us.{c}.{name} = {us:.1f} > {TARGETS['function_us']}")
    out["targets"] = TARGETS
    out["misses"] = misses
    out["machine"] = platform.processor() or platform.machine()
    out["python"] = platform.python_version()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
