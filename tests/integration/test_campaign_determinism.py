"""A run's metrics do not depend on the runs its worker process ran before it.

Expected value: the same run executed first in this process (exact equality of every metric but the
wall-clock timings). The sequence (six robustness-campaign runs drawn with ``random.Random(1)`` between
the two executions) is one where state carried from run to run inside a worker changes ``iae.x`` in its
12th digit; with a cascade built per run nothing is carried.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

from aeromanip.campaigns.execute import execute_run
from aeromanip.campaigns.grid import expand
from aeromanip.campaigns.spec import load_campaign

ROBUSTNESS = Path(__file__).resolve().parents[2] / "configs" / "campaigns" / "robustness.toml"


def _metrics(files: dict[str, bytes]) -> dict:
    m = json.loads(files["metrics.json"])
    m.pop("timing")
    return m


def test_metrics_do_not_depend_on_the_runs_before():
    runs = expand(load_campaign(ROBUSTNESS))
    target = next(r for r in runs if r.controller == "lpv-mpc" and r.point == 0 and r.seed == 2)
    pool = [r for r in runs if r.controller in ("lpv-mpc", "ertf", "lpv-mpc-notube")]
    first = _metrics(execute_run(target, None))
    rng = random.Random(1)
    for _ in range(2):
        for r in rng.sample(pool, 3):
            execute_run(r, None)
        assert _metrics(execute_run(target, None)) == first
