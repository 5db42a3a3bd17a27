"""The rare periods of ``lpv-mpc``: those that impose the terminal rows and those whose lag step saturates.

Runs the scenario (default ``paper-s1``) for 40 s, ``--repeats`` times, after a 1 s warm-up, and marks each
period: a tube loop imposed its terminal rows (``terminal_solves`` grew), or the attitude's lag step went
through the allocation's saturating branch (``lag_saturations`` grew; where the loop has no such counter,
the periods whose lag step ran in Python, ``_lag_step``). Prints one JSON list, one entry per run:

  terminal_periods, lag_saturated_periods   how many periods of each kind (a period may be both)
  terminal, lag_saturated, other            median µs of the cascade step (``time.step``) and of each tube
                                            loop (``time.attitude``, ``time.arm``) over those periods,
                                            and over the periods of neither kind
  impose_us                                 median µs of ``TubeLPVMPC.complete`` on the steps that
                                            imposed the terminal rows (everything the rows cost there)
  terminal_rounds, no_terminal              over both loops: the cutting-plane rounds (0 where the MPC has
                                            no such counter) and the steps infeasible with the rows

The counting wraps the cascade and ``complete``, which adds a few µs to every period: compare these figures
with each other, not with ``bench_cascade.py``'s. Another revision is measured by running this file with
that revision's sources first on the path:

  PYTHONPATH=/tmp/at-REV/src python benchmarks/rare_periods.py

Usage: ``python benchmarks/rare_periods.py [--scenario paper-s1] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from aeromanip import load_config
from aeromanip.controllers.registry import make_controller
from aeromanip.controllers.tube import mpc as tube_mpc
from aeromanip.experiment import run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_cascade import _Proxy  # noqa: E402


def _saturation_counter(attitude) -> Callable[[], int]:
    """A function giving the attitude loop's count of lag steps through the saturating allocation."""
    if hasattr(attitude, "lag_saturations"):
        return lambda: attitude.lag_saturations
    count, lag_step = [0], attitude._lag_step

    def counted() -> None:
        count[0] += 1
        lag_step()

    attitude._lag_step = counted
    return lambda: count[0]


def _medians(us: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, float | None]:
    """Median µs of each signal over the periods of ``mask`` (None where there are none)."""
    return {k: round(float(np.median(v[mask])), 1) if mask.any() else None for k, v in us.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-s1")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config("paper")
    cascade = make_controller("lpv-mpc", cfg)
    run(args.scenario, cascade, cfg, duration=1.0)
    mpcs = (cascade.attitude.mpc, cascade.arm.mpc)
    saturations = _saturation_counter(cascade.attitude)

    impose: list[float] = []
    complete = tube_mpc.TubeLPVMPC.complete

    def timed_complete(self, flags, call_time_s):
        before, t0 = self.terminal_solves, time.perf_counter()
        out = complete(self, flags, call_time_s)
        if self.terminal_solves > before:
            impose.append(time.perf_counter() - t0)
        return out

    tube_mpc.TubeLPVMPC.complete = timed_complete
    marks: list[tuple[bool, bool]] = []

    def marked(*a, **k):
        terminal, saturated = sum(m.terminal_solves for m in mpcs), saturations()
        out = cascade(*a, **k)
        marks.append((sum(m.terminal_solves for m in mpcs) > terminal, saturations() > saturated))
        return out

    runs = []
    for _ in range(args.repeats):
        marks.clear()
        impose.clear()
        rec = run(args.scenario, _Proxy(cascade, marked), cfg, duration=40.0, seed=0)
        marked_as = np.array(marks)
        terminal, saturated = marked_as[:, 0], marked_as[:, 1]
        us = {k: 1e6 * np.asarray(rec[f"time.{k}"])[: len(marked_as)] for k in ("step", "attitude", "arm")}
        runs.append(
            {
                "terminal_periods": int(terminal.sum()),
                "lag_saturated_periods": int(saturated.sum()),
                "terminal": _medians(us, terminal),
                "lag_saturated": _medians(us, saturated),
                "other": _medians(us, ~terminal & ~saturated),
                "impose_us": round(1e6 * float(np.median(impose)), 1) if impose else None,
                "terminal_rounds": sum(getattr(mpc, "terminal_rounds", 0) for mpc in mpcs),
                "no_terminal": sum(mpc.fallbacks["no_terminal"] for mpc in mpcs),
            }
        )
    print(json.dumps(runs, indent=1))


if __name__ == "__main__":
    main()
