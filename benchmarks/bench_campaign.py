"""Campaign throughput on Dask: runs per minute at 1 and 2 workers, scaling efficiency, the scheduler and
I/O overhead per run as a share of the run's own time, and peak memory per worker. Prints JSON.

The campaign: paper-s1 for ``--duration`` s with the four controllers of the robustness campaign, two plant
masses, sensor noise and ``--seeds`` seeds (``4 x 2 x seeds`` runs). Overhead share = (execution wall x
workers - sum of the runs' own time on the workers) / sum of the runs' own time, where a run's own time is
its closed loop and metrics (``run_s`` in ``run.json``); ``overhead_share_after_build`` also takes out each
worker's one building of each controller from the shipped designs (``build_s``); design preparation on the
client and cluster start-up are reported apart. The load average is printed: the numbers mean little on a
busy host.

    PYTHONPATH=src python benchmarks/bench_campaign.py [--duration 20] [--seeds 3] [--workers 1,2]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from aeromanip.campaigns import CampaignOptions, run_campaign

CAMPAIGN = """
name = "bench"
config = "paper"
scenarios = ["paper-s1"]
controllers = ["lpv-mpc", "lpv-mpc-notube", "ertf", "geometric"]
seeds = {seeds}
duration = {duration}
[axes]
"plant.uam.uav.mass" = {{ values = [5.0, 5.5] }}
"config.sim.noise_pos" = {{ values = [0.01] }}
"""


def measure(workers: int, duration: float, seeds: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(CAMPAIGN.format(seeds=seeds, duration=duration))
        r = run_campaign(
            CampaignOptions(campaign=path, out=Path(tmp) / "out", workers=workers, progress=None)
        )
        runs = [json.loads((p / "run.json").read_text()) for p in (Path(tmp) / "out" / "runs").iterdir()]
    own = sum(x["run_s"] for x in runs)
    build = sum(x.get("build_s", 0.0) for x in runs)
    per_sim = {}
    for c in sorted({x["controller"] for x in runs}):
        xs = [x for x in runs if x["controller"] == c]
        per_sim[c] = sum(x["loop_s"] for x in xs) / sum(x["duration_s"] for x in xs)
    return {
        "workers": workers,
        "runs": len(runs),
        "runs_per_minute": 60.0 * len(runs) / r.execute_s,
        "execute_s": r.execute_s,
        "prepare_s": r.prepare_s,
        "cluster_s": r.cluster_s,
        "run_own_s_total": own,
        "overhead_share": (r.execute_s * workers - own) / own,
        "worker_build_s_total": build,
        "overhead_share_after_build": (r.execute_s * workers - own - build) / own,
        "wall_per_simulated_s": per_sim,
        "worker_peak_rss_mb": list(r.worker_peak_rss_mb),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", default="1,2")
    a = ap.parse_args()
    results = [measure(int(w), a.duration, a.seeds) for w in a.workers.split(",")]
    out = {"cpu_count": os.cpu_count(), "load_avg_1min": os.getloadavg()[0], "results": results}
    if len(results) >= 2:
        r1, rn = results[0], results[-1]
        out["scaling_efficiency"] = rn["runs_per_minute"] / (
            r1["runs_per_minute"] * rn["workers"] / r1["workers"]
        )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
