"""The smoke campaign end to end: LocalCluster with 1 and 2 workers, SIGKILL + resume, a real scheduler with
two worker processes, ``--only``, refused runs and bad axes.

Expected values come from set properties (every run exactly once), from the uninterrupted 2-worker
campaign itself (identical metrics but wall-clock timings, exact equality), and from the campaign file
(12 runs: 2 plant masses x (1 noise-free + 2 noisy seeds) x 2 controllers).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from aeromanip.campaigns import CampaignOptions, run_campaign
from aeromanip.cli import main

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "configs" / "campaigns" / "smoke.toml"
N_RUNS = 12
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}


def _metrics(out: Path) -> dict[str, dict]:
    """run id -> metrics.json without its wall-clock timings."""
    got = {}
    for folder in sorted((out / "runs").iterdir()):
        assert not folder.name.startswith("."), f"left-over temporary folder {folder}"
        m = json.loads((folder / "metrics.json").read_text())
        m.pop("timing")
        got[folder.name] = m
    return got


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("smoke2")
    r = run_campaign(CampaignOptions(campaign=SMOKE, out=out, workers=2, progress=None))
    assert (r.total, r.ran, r.failed, r.refused) == (N_RUNS, N_RUNS, 0, 0)
    assert len(r.worker_warm_up_s) == 2 and min(r.worker_warm_up_s) > 0.0  # each worker warmed up once
    return out


def test_table_report_and_fresh_worker_caches(two_workers):
    rows = pq.read_table(two_workers / "results.parquet").to_pylist()
    assert len(rows) == N_RUNS and {r["status"] for r in rows} == {"COMPLETE"}
    assert {r["controller"] for r in rows} == {"geometric", "lpv-mpc-notube"}
    assert {r["axis:plant.uam.uav.mass"] for r in rows} == {5.0, 5.5}
    assert all(r["iae.x"] > 0.0 and "rmse.q3" in r for r in rows)
    assert (two_workers / "results.csv").read_text().count("\n") == N_RUNS + 1
    report = (two_workers / "report.md").read_text()
    assert "## Paired comparisons" in report and "figures/box_position_paper_s1.png" in report
    page = (two_workers / "report.html").read_text()  # the same content as a web page, figures linked
    assert '<img src="figures/box_position_paper_s1.png"' in page and "Paired comparisons" in page
    for folder in (two_workers / "runs").iterdir():
        run = json.loads((folder / "run.json").read_text())
        # Each worker loaded the client's designs from a fresh folder of its own and computed nothing.
        assert run["worker_built"] == [], run["worker_built"]
        assert Path(run["worker_cache"]).name.startswith("aeromanip-campaign-")
        assert run["code_path"]["native"] is True and run["code_path"]["codegen"] == "c"
        assert run["rerun"].endswith(f"--only {folder.name}")
        meta = json.loads((folder / "meta.json").read_text())
        mismatch = run["axis_values"]["plant.uam.uav.mass"] != 5.0
        assert (meta["plant_config_digest"] != meta["config_digest"]) == mismatch


def test_one_worker_gives_identical_metrics(two_workers, tmp_path):
    run_campaign(CampaignOptions(campaign=SMOKE, out=tmp_path, workers=1, progress=None))
    assert _metrics(tmp_path) == _metrics(two_workers)


def test_sigkill_then_resume(two_workers, tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "aeromanip",
        "campaign",
        str(SMOKE),
        "--out",
        str(tmp_path),
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(
        cmd, env=ENV, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    runs = tmp_path / "runs"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if runs.is_dir() and sum(not p.name.startswith(".") for p in runs.iterdir()) >= 3:
                break
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the campaign's client, scheduler and workers
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    before = {p.name for p in runs.iterdir() if not p.name.startswith(".")}
    assert 3 <= len(before) < N_RUNS
    assert main(["campaign", str(SMOKE), "--out", str(tmp_path), "--workers", "2"]) == 2  # needs --resume
    r = run_campaign(CampaignOptions(campaign=SMOKE, out=tmp_path, workers=2, resume=True, progress=None))
    assert (r.skipped, r.ran) == (len(before), N_RUNS - len(before))
    assert _metrics(tmp_path) == _metrics(two_workers)  # every run once, nothing left over


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_real_scheduler_and_two_worker_processes(two_workers, tmp_path):
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    assert dask is not None
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [dask, "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
                    env=ENV | {"AEROMANIP_CACHE": str(tmp_path / "empty-host-cache")},
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        from distributed import Client

        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
        out = tmp_path / "out"
        assert main(["campaign", str(SMOKE), "--out", str(out), "--scheduler", address]) == 0
        assert _metrics(out) == _metrics(two_workers)
        runs = [json.loads((p / "run.json").read_text()) for p in (out / "runs").iterdir()]
        # Workers whose host cache is empty: each loaded the shipped bundle and computed nothing itself.
        assert all(r["worker_built"] == [] for r in runs)
        assert 1 <= len({r["worker_cache"] for r in runs}) <= 2  # one fresh bundle folder per worker process
        assert not (tmp_path / "empty-host-cache").exists()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_a_run_record_equals_the_same_run_made_directly(two_workers):
    """Expected value: the run's closed loop made here with :func:`aeromanip.experiment.run` from the
    run's own documents (bit-identical signals, wall times aside; same dtypes); the worker's
    ``record.parquet`` reads back with :func:`load_record`, and each worker reports its one-off warm-up."""
    from aeromanip.experiment import load_record, run
    from aeromanip.params import Config
    from aeromanip.scenarios import scenario_from_dict

    folder = sorted(p for p in (two_workers / "runs").iterdir())[0]
    doc = json.loads((folder / "run.json").read_text())
    assert sorted(p.name for p in folder.iterdir()) == [
        "meta.json",
        "metrics.json",
        "record.parquet",
        "run.json",
    ]
    cfg = Config.from_dict(doc["controller_config"])
    direct = run(
        scenario_from_dict(doc["scenario_doc"], source=doc["scenario"]),
        doc["controller"],
        cfg,
        duration=doc["duration_s"],
        seed=doc["seed"],
        plant_cfg=Config.from_dict(doc["plant_config"]),
    )
    back = load_record(folder)
    assert back.equal_signals(direct)
    assert all(back[k].dtype == direct[k].dtype for k in direct.signals)
    assert doc["encode_s"] > 0.0 and doc["task_s"] >= doc["run_s"] + doc["build_s"] + doc["encode_s"]


def test_only_reruns_one_run_alone(two_workers, tmp_path):
    shutil.copytree(two_workers, tmp_path / "c")
    rid = sorted(p.name for p in (tmp_path / "c" / "runs").iterdir())[0]
    before = _metrics(tmp_path / "c")[rid]
    assert main(["campaign", str(SMOKE), "--out", str(tmp_path / "c"), "--only", rid]) == 0
    assert _metrics(tmp_path / "c")[rid] == before


def test_refused_rows_and_bad_axis(tmp_path, capsys):
    heavy = tmp_path / "heavy.toml"
    heavy.write_text(
        SMOKE.read_text().replace(
            "[axes]", '[axes]\n"scenario.disturbances.payload.mass" = { values = [12.0] }'
        )
    )
    r = run_campaign(CampaignOptions(campaign=heavy, out=tmp_path / "h", workers=1, progress=None))
    assert (r.refused, r.ran) == (N_RUNS, 0)
    rows = pq.read_table(tmp_path / "h" / "results.parquet").to_pylist()
    assert {x["status"] for x in rows} == {"REFUSED"} and all("thrust_max" in x["message"] for x in rows)
    bad = tmp_path / "bad.toml"
    bad.write_text(SMOKE.read_text().replace('"plant.uam.uav.mass"', '"plant.uam.uav.mas"'))
    assert main(["campaign", str(bad), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('aeromanip: error: axes."plant.uam.uav.mas"') and "\n" not in err
    assert not (tmp_path / "b" / "runs").exists()
