"""Campaign throughput on Dask: runs per minute at 1 and 2 workers, scaling efficiency, the scheduler and
I/O overhead per run as a share of the run's own time, and peak memory per worker. Prints JSON.

The campaign: paper-s1 for ``--duration`` s with the four controllers of the robustness campaign, two plant
masses, sensor noise and ``--seeds`` seeds (``4 x 2 x seeds`` runs), or any campaign file (``--campaign``).

A run's own time is its closed loop and metrics (``run_s`` in ``run.json``). Two overhead shares, each
against the sum of the runs' own time:

- ``overhead_share_per_run``: what every run costs besides its own time, ``(execute wall x workers - own) /
  own``, the execution wall running from the first submission to the last run written. It holds each
  task's install check, parsing, cascade build, record encoding (``in_task_s``), and the scheduler's round
  trip, the transfer, the client's atomic write and the workers idle at the start and the end
  (``outside_task``; ``between_tasks`` is the part between one task's end and the same worker's next).
- ``overhead_share_with_one_off``: the same plus what each worker does once before its first run (the
  warm-up: the code-path check, installing the designs, importing and building each controller,
  pyarrow's first write; ``warm_up_s``).

Design preparation on the client and the cluster's start-up (worker processes, Dask itself) are reported
apart (``prepare_s``, ``cluster_s``), as is the whole wall time. The load average is printed: the numbers
mean little on a busy host.

    PYTHONPATH=src python benchmarks/bench_campaign.py [--duration 20] [--seeds 3] [--workers 1,2]
    PYTHONPATH=src python benchmarks/bench_campaign.py --campaign configs/campaigns/smoke.toml --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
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


def _between_tasks(runs: list[dict]) -> float:
    """Seconds the workers spent between the end of one task and the start of their next, in all."""
    gaps = 0.0
    for pid in {(x["host"], x["pid"]) for x in runs}:
        mine = sorted(
            (x["started_unix_s"], x["finished_unix_s"]) for x in runs if (x["host"], x["pid"]) == pid
        )
        gaps += sum(b[0] - a[1] for a, b in zip(mine, mine[1:], strict=False))
    return gaps


def measure(workers: int, campaign: Path | None, duration: float, seeds: int) -> dict:
    """One campaign on a fresh LocalCluster of ``workers`` workers; its throughput and overhead."""
    with tempfile.TemporaryDirectory() as tmp:
        path = campaign
        if path is None:
            path = Path(tmp) / "bench.toml"
            path.write_text(CAMPAIGN.format(seeds=seeds, duration=duration))
        r = run_campaign(
            CampaignOptions(campaign=path, out=Path(tmp) / "out", workers=workers, progress=None)
        )
        runs = [json.loads((p / "run.json").read_text()) for p in (Path(tmp) / "out" / "runs").iterdir()]
    runs = [x for x in runs if "run_s" in x]  # refused and failed tasks have no own time
    own = sum(x["run_s"] for x in runs)
    in_task = sum(x["task_s"] - x["run_s"] for x in runs)
    busy = r.execute_s * workers
    warm = sum(r.worker_warm_up_s)
    per_sim = {}
    for c in sorted({x["controller"] for x in runs}):
        xs = [x for x in runs if x["controller"] == c]
        per_sim[c] = sum(x["loop_s"] for x in xs) / sum(x["duration_s"] for x in xs)

    def median_ms(key: str) -> float:
        return 1e3 * statistics.median(x[key] for x in runs)

    return {
        "workers": workers,
        "runs": len(runs),
        "runs_per_minute": 60.0 * len(runs) / r.execute_s,
        "wall_s": r.wall_s,
        "prepare_s": r.prepare_s,
        "cluster_s": r.cluster_s,
        "execute_s": r.execute_s,
        "run_own_s_total": own,
        "overhead_share_per_run": (busy - own) / own,
        "overhead_share_with_one_off": (busy + warm - own) / own,
        "warm_up_s": list(r.worker_warm_up_s),
        "per_run_ms": {
            "own_median": median_ms("run_s"),
            "in_task": 1e3 * in_task / len(runs),
            "in_task_median": 1e3 * statistics.median(x["task_s"] - x["run_s"] for x in runs),
            "setup_median": median_ms("setup_s"),
            "build_median": median_ms("build_s"),
            "encode_median": median_ms("encode_s"),
            "outside_task": 1e3 * (busy - own - in_task) / len(runs),
            "between_tasks": 1e3 * _between_tasks(runs) / len(runs),
            "client_write": 1e3 * r.write_s / len(runs),
        },
        "wall_per_simulated_s": per_sim,
        "worker_peak_rss_mb": list(r.worker_peak_rss_mb),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", type=Path, help="a campaign file instead of the built-in one")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", default="1,2")
    a = ap.parse_args()
    load = os.getloadavg()[0]
    results = [measure(int(w), a.campaign, a.duration, a.seeds) for w in a.workers.split(",")]
    out = {
        "cpu_count": os.cpu_count(),
        "load_avg_1min": [load, os.getloadavg()[0]],
        "campaign": str(a.campaign) if a.campaign else f"built-in, {a.duration} s, {a.seeds} seeds",
        "target_overhead_share": 0.05,
        "results": results,
    }
    if len(results) >= 2:
        r1, rn = results[0], results[-1]
        out["scaling_efficiency"] = rn["runs_per_minute"] / (
            r1["runs_per_minute"] * rn["workers"] / r1["workers"]
        )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
