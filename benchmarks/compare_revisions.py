"""Before/after timing of two revisions: ``bench_cascade.py`` of each, alternating, several rounds.

On a shared machine the speed of the same code can change by a factor of two from one minute to the next,
so one run of each revision says little. This script checks the old revision out beside the working tree
(``git worktree add``, removed afterwards), then runs each tree's own ``benchmarks/bench_cascade.py``
with that tree's ``src`` first on ``PYTHONPATH``, old and new taking turns, ``--rounds`` times, and
prints one JSON document:

  old, new                 the revisions (``new`` is the working tree unless ``--new`` names one)
  rounds                   how many runs of each
  load                     the 1-minute load average before each run, in run order
  <controller>.<figure>    {old: {median, best, all}, new: {...}, ratio}: ``step_us.mean``,
                           ``step_us.p99``, ``step_with_outer_us.median``, ``step_without_outer_us.median``,
                           ``outer_us.median``, ``attitude_us.median``, ``arm_us.median``,
                           ``real_time_factor`` and, where the tree's benchmark has them,
                           ``split_us.cascade_glue`` and the tube loops' stages
                           ``split_us.<attitude|arm>.<tightening|qp|plan|glue>``. ``best`` is the
                           lowest value of the rounds (the highest for the real-time factor): the
                           rounds least slowed by other work on the machine; ``ratio`` is new / old of
                           the medians.

A figure one tree's benchmark does not print is left out for both.

Usage: ``python benchmarks/compare_revisions.py --old REV [--new REV] [--rounds 6] [--duration 40]
[--repeats 3] [--controllers lpv-mpc geometric]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: (figure name, path into one controller's result of bench_cascade.py, whether higher is better).
FIGURES = (
    ("step_us.mean", ("step_us", "mean"), False),
    ("step_us.p99", ("step_us", "p99"), False),
    ("step_with_outer_us.median", ("step_with_outer_us", "median"), False),
    ("step_without_outer_us.median", ("step_without_outer_us", "median"), False),
    ("outer_us.median", ("outer_us", "median"), False),
    ("attitude_us.median", ("attitude_us", "median"), False),
    ("arm_us.median", ("arm_us", "median"), False),
    ("real_time_factor", ("real_time_factor",), True),
    ("split_us.cascade_glue", ("split_us", "cascade_glue"), False),
) + tuple(
    (f"split_us.{loop}.{stage}", ("split_us", loop, stage), False)
    for loop in ("attitude", "arm")
    for stage in ("tightening", "qp", "plan", "glue")
)


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def _bench(tree: Path, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, str(tree / "benchmarks" / "bench_cascade.py"), "--duration", str(args.duration)]
    cmd += ["--repeats", str(args.repeats), "--controllers", *args.controllers]
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    done = subprocess.run(cmd, cwd=tree, env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


def _value(result: dict, path: tuple[str, ...]) -> float | None:
    for key in path:
        if not isinstance(result, dict) or key not in result:
            return None
        result = result[key]
    return float(result) if isinstance(result, (int, float)) else None


def _summary(values: list[float], higher_is_better: bool) -> dict[str, object]:
    best = max(values) if higher_is_better else min(values)
    return {"median": round(float(np.median(values)), 2), "best": round(best, 2), "all": values}


def compare(args: argparse.Namespace) -> dict[str, object]:
    """Run the rounds and summarise them (the JSON document of the module docstring)."""
    load: list[float] = []
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory(prefix="aeromanip-compare-") as tmp:
        trees = {"old": Path(tmp) / "old", "new": ROOT if args.new is None else Path(tmp) / "new"}
        made = []
        try:
            for side, rev in (("old", args.old), ("new", args.new)):
                if rev is not None:
                    _git("worktree", "add", "--detach", str(trees[side]), rev)
                    made.append(trees[side])
            for _ in range(args.rounds):
                for side in ("old", "new"):
                    load.append(round(os.getloadavg()[0], 2))
                    runs[side].append(_bench(trees[side], args))
        finally:
            for tree in made:
                _git("worktree", "remove", "--force", str(tree))
    out: dict[str, object] = {
        "old": _git("rev-parse", "--short", args.old),
        "new": "working tree" if args.new is None else _git("rev-parse", "--short", args.new),
        "rounds": args.rounds,
        "load": load,
    }
    for name in args.controllers:
        figures = {}
        for figure, path, higher in FIGURES:
            old = [_value(r[name], path) for r in runs["old"]]
            new = [_value(r[name], path) for r in runs["new"]]
            if None in old or None in new:
                continue
            o, n = _summary(old, higher), _summary(new, higher)
            figures[figure] = {"old": o, "new": n, "ratio": round(n["median"] / o["median"], 3)}
        out[name] = figures
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", required=True, help="the revision to compare against (a commit, tag, branch)")
    ap.add_argument("--new", default=None, help="the new revision (default: the working tree)")
    ap.add_argument("--rounds", type=int, default=6, help="runs of each revision, alternating (default 6)")
    ap.add_argument("--duration", type=float, default=40.0, help="simulated seconds of paper-s1 (default 40)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per controller in each bench (default 3)")
    ap.add_argument("--controllers", nargs="+", default=["lpv-mpc", "geometric"])
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error("--rounds: expected a positive number of rounds")
    for flag, rev in (("--old", args.old), ("--new", args.new)):
        if (
            rev is not None
            and subprocess.run(
                ["git", "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
                cwd=ROOT,
                capture_output=True,
            ).returncode
        ):
            ap.error(f"{flag}: {rev!r} is not a commit of this repository; give a commit, tag or branch")
    print(json.dumps(compare(args), indent=2))


if __name__ == "__main__":
    main()
