"""Choose the NMPC's weights on the tuning scenario (never on the evaluation scenarios) and print JSON.

Rule: over a grid of the joint, attitude, body-rate and position weights (the others at their defaults;
a first grid over the joint-rate and joint-torque weights kept w_dq = 0.5 and w_tau_arm = 0.1: lower
torque weights tipped the UAV over on both scenarios), pick the candidate with the smallest task error,
the sum of the IAE of x, y, z (m·s) and of every joint (rad·s), on ``configs/tuning/tune-steps.toml``
(a position step and joint steps) and the ``hover`` scenario, among the candidates whose runs complete.
Run::

    PYTHONPATH=src python benchmarks/tune_nmpc.py [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
from pathlib import Path

from aeromanip import load_config
from aeromanip.experiment import run
from aeromanip.metrics import compute_metrics
from aeromanip.scenarios import get_scenario

TUNING = Path(__file__).resolve().parents[1] / "configs" / "tuning" / "tune-steps.toml"
GRID = {
    "w_q": [200.0, 1000.0, 3000.0],
    "w_rot": [[1.0, 1.0, 20.0], [10.0, 10.0, 20.0]],
    "w_omega": [[0.5, 0.5, 1.0], [2.0, 2.0, 2.0]],
    "w_pos": [60.0, 300.0],
}


def task_error(iae: dict) -> float:
    """Sum of the IAE of the position (m·s) and of the joints (rad·s)."""
    return sum(v for k, v in iae.items() if k in ("x", "y", "z") or (k[0] == "q" and k[1:].isdigit()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the first and last grid points only")
    args = ap.parse_args()
    base = load_config("paper")
    scenarios = [get_scenario(str(TUNING)), get_scenario("hover")]
    keys = list(GRID)
    grid = list(itertools.product(*GRID.values()))
    if args.quick:
        grid = [grid[0], grid[-1]]
    rows = []
    for values in grid:
        table = dict(base.controller.nmpc) | dict(zip(keys, values))
        cfg = dataclasses.replace(base, controller=dataclasses.replace(base.controller, nmpc=table))
        err, ok, per = 0.0, True, {}
        for spec in scenarios:
            rec = run(spec, "nmpc", cfg, seed=0)
            m = compute_metrics(rec, cfg)
            ok = ok and rec.status.ok
            per[spec.name] = {k: round(v, 4) for k, v in m.iae.items() if v is not None}
            err += task_error(m.iae)
        rows.append({"weights": dict(zip(keys, values)), "complete": ok, "task_error": err, "iae": per})
        print(json.dumps(rows[-1]), file=sys.stderr)
    best = min((r for r in rows if r["complete"]), key=lambda r: r["task_error"])
    print(json.dumps({"rule": "min sum IAE(x, y, z, q) on tune-steps + hover", "best": best, "all": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
