"""Running a campaign: one Dask task per run, each run's files written atomically under ``DIR/runs/<id>/``.

The client expands the grid, writes the refused runs itself, builds the designs once
(:func:`~aeromanip.campaigns.designs.prepare_designs`), scatters the bundle to every worker, has each
worker do its one-off work (:func:`warm_up`: install the bundle, import and build each controller once) and
submits the runs that ``DIR/runs/`` does not hold yet, the longest first. A worker returns the run's files
as bytes; the client writes them into ``DIR/runs/.tmp-<id>-*`` and renames the folder to ``DIR/runs/<id>``,
so a run folder is complete or absent whenever the campaign is killed, and a resumed campaign runs exactly
the missing ones.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from aeromanip.campaigns.designs import DesignBundle, WorkerRefused, built_locally, code_path, install_bundle
from aeromanip.campaigns.grid import RunSpec, expand
from aeromanip.campaigns.spec import CampaignSpec, load_campaign
from aeromanip.experiment.output import TEMP_MARKER, atomic_dir
from aeromanip.experiment.records import write_atomic
from aeromanip.experiment.stream import META_FILE, RECORD_FILE, encode_record
from aeromanip.params import Config, ConfigError
from aeromanip.scenarios import ScenarioSpec, scenario_from_dict
from aeromanip.validation import check_config, check_scenario

__all__ = [
    "REFUSED",
    "ERROR",
    "CampaignOptions",
    "CampaignResult",
    "run_campaign",
    "execute_run",
    "warm_up",
    "completed_runs",
    "estimate_wall_s",
    "rerun_command",
]

#: Status of a run the up-front physical checks refuse (it never runs).
REFUSED = "REFUSED"
#: Status of a run whose task raised outside the closed loop (its message says what).
ERROR = "ERROR"

#: Wall seconds per simulated second of one run on one worker, for ``--dry-run``: measured by
#: ``benchmarks/bench_campaign.py`` (1 worker, paper-s1 with noise, 10 s runs) on a 2-core host at load
#: 4.6-6.1;
#: other controllers get the slowest of these.
_WALL_PER_SIM_S = {"lpv-mpc": 0.069, "lpv-mpc-notube": 0.067, "ertf": 0.047, "geometric": 0.028}
_WALL_PER_SIM_S_OTHER = max(_WALL_PER_SIM_S.values())


@dataclass(frozen=True)
class CampaignOptions:
    """How to run a campaign.

    Attributes
    ----------
    campaign : Path
        The campaign file.
    out : Path
        The output folder.
    workers : int or None
        LocalCluster worker processes (None: one per core).
    scheduler : str or None
        Address of an existing Dask scheduler (overrides ``workers``).
    resume : bool
        Skip runs ``out/runs`` already holds.
    only : tuple of str
        Run just these run ids, in this process.
    dry_run : bool
        Print the plan, run nothing.
    progress : file-like or None
        Where progress lines go (None: nowhere).
    """

    campaign: Path
    out: Path
    workers: int | None = None
    scheduler: str | None = None
    resume: bool = False
    only: tuple[str, ...] = ()
    dry_run: bool = False
    progress: Any = sys.stderr


@dataclass(frozen=True)
class CampaignResult:
    """What a campaign did.

    Attributes
    ----------
    total : int
        Runs in the campaign.
    skipped : int
        Runs already present (resume).
    ran : int
        Runs run now.
    refused : int
        Runs refused (REFUSED).
    failed : int
        Runs run now and not COMPLETE.
    not_run : int
        Runs left for a later ``--resume`` (refused workers).
    wall_s : float
        Wall time, s.
    table : Path or None
        ``results.parquet`` (None for a dry run).
    report : Path or None
        ``report.md`` (None for a dry run).
    prepare_s : float
        Building the designs on the client, s.
    cluster_s : float
        Starting or joining the cluster, s.
    execute_s : float
        From the first submission to the last run written, s.
    worker_peak_rss_mb : tuple of float
        Peak resident memory of each worker process, MiB (empty without a cluster).
    worker_warm_up_s : tuple of float
        Each worker's one-off work before its first run (the code-path check and :func:`warm_up`), s,
        sorted (empty without a cluster; a worker whose warm-up failed is left out).
    write_s : float
        The client's writing of the runs' folders (files, fsync, rename), s in all.
    """

    total: int
    skipped: int
    ran: int
    refused: int
    failed: int
    not_run: int
    wall_s: float
    table: Path | None
    report: Path | None
    prepare_s: float = 0.0
    cluster_s: float = 0.0
    execute_s: float = 0.0
    worker_peak_rss_mb: tuple[float, ...] = ()
    worker_warm_up_s: tuple[float, ...] = ()
    write_s: float = 0.0


def _refusal(cfg: Config, spec: ScenarioSpec) -> str | None:
    """Why the plant of ``cfg`` cannot fly ``spec`` at all (None: it may run): the project's up-front
    physical checks (:func:`aeromanip.validation.check_config` and
    :func:`~aeromanip.validation.check_scenario`: realisable inertias, hover thrust margin with the
    scenario's payloads, rotor indices, joint references within the joint limits, the initial state within
    the divergence limits), their one-line message as the reason."""
    try:
        check_config(cfg)
        check_scenario(spec, cfg)
    except ConfigError as exc:
        return str(exc)
    return None


def estimate_wall_s(runs: Sequence[RunSpec], workers: int) -> float:
    """Estimated wall time of ``runs`` on ``workers`` single-threaded workers (design time excluded).

    Parameters
    ----------
    runs : sequence of RunSpec
        The runs; each costs its duration times the measured wall seconds per simulated second of its
        controller (the slowest measured rate for a controller not measured).
    workers : int
        Single-threaded worker processes (fewer than 1 counts as 1).

    Returns
    -------
    float
        Estimated wall time, s.
    """
    total = sum(r.duration * _WALL_PER_SIM_S.get(r.controller, _WALL_PER_SIM_S_OTHER) for r in runs)
    return total / max(1, workers)


# ------------------------------------------------------------------------------------------------
# Worker side
# ------------------------------------------------------------------------------------------------
#: The cascades this worker built, by controller and configuration, most recently used last.
_CASCADES: OrderedDict[tuple[str, str], Any] = OrderedDict()
#: How many cascades a worker keeps (a grid over controller settings builds one per grid point).
CASCADES_KEPT = 8


def _cascade(name: str, cfg: Config) -> Any:
    """The cascade of ``name`` under ``cfg``, reused across this worker's runs: the runner resets it
    before each run, and a reset cascade gives the numbers of a new one bit for bit (its QP solvers'
    working sets included), so a run's result does not depend on which runs came before it on its
    worker. Building one from the installed designs costs 10-15 ms."""
    from aeromanip.controllers.registry import make_controller
    from aeromanip.experiment.runner import config_digest

    key = (name, config_digest(cfg))
    cascade = _CASCADES.pop(key, None)
    if cascade is None:
        cascade = make_controller(name, cfg)
    _CASCADES[key] = cascade
    while len(_CASCADES) > CASCADES_KEPT:
        _CASCADES.popitem(last=False)
    return cascade


def warm_up(bundle: DesignBundle, jobs: Sequence[tuple[str, Mapping[str, Any]]]) -> float:
    """A worker's one-off work before its runs: install ``bundle``, build one cascade of each controller
    of ``jobs`` (imports its modules, loads its compiled code) and drop it, and encode a two-sample record
    (pyarrow loads its Parquet writer and codec on first use, about 0.15 s).

    Parameters
    ----------
    bundle : DesignBundle
        Designs built by the client.
    jobs : sequence of (str, Mapping)
        ``(controller name, controller config table)`` pairs; the first pair of each name is built.

    Returns
    -------
    float
        Wall time of the warm-up, s.

    Raises
    ------
    WorkerRefused : this process runs another code path or code version than the bundle's builder.
    """
    from aeromanip.metrics import compute_metrics  # noqa: F401 - imported for the runs

    t0 = time.perf_counter()
    install_bundle(bundle)
    first: dict[str, Mapping[str, Any]] = {}
    for name, table in jobs:
        first.setdefault(name, table)
    for name, table in first.items():
        _cascade(name, Config.from_dict(table))
    from aeromanip.experiment.records import RecordBuilder

    encode_record({k: v[:2] for k, v in RecordBuilder(2, 3).buf.items()})
    return time.perf_counter() - t0


def _json(doc: Any) -> bytes:
    return (json.dumps(doc, indent=2, sort_keys=True, allow_nan=True, default=repr) + "\n").encode()


def rerun_command(campaign: Path | str, out: Path | str, run_id: str) -> str:
    """The command that reruns one run alone.

    Parameters
    ----------
    campaign : Path or str
        The campaign file.
    out : Path or str
        The campaign's output folder.
    run_id : str
        Id of the run.

    Returns
    -------
    str
        An ``aeromanip campaign ... --only <run_id>`` command line.
    """
    return f"aeromanip campaign {campaign} --out {out} --only {run_id}"


def _run_doc(run: RunSpec, status: str, message: str, **extra: Any) -> dict[str, Any]:
    return {
        "run_id": run.run_id,
        "controller": run.controller,
        "scenario": run.scenario,
        "point": run.point,
        "seed": run.seed,
        "random": run.random,
        "mismatch": run.mismatch,
        "duration_s": run.duration,
        "axis_values": dict(run.axis_values),
        "random_axes": list(run.random_axes),
        "status": status,
        "message": message,
        **extra,
        "controller_config": run.controller_config,
        "plant_config": run.plant_config,
        "scenario_doc": run.scenario_doc,
    }


def execute_run(run: RunSpec, bundle: DesignBundle | None, rerun: str = "") -> dict[str, bytes]:
    """Run one campaign run (on a worker or here) and return its files: ``run.json`` always,
    ``metrics.json``, ``meta.json`` and ``record.parquet`` when the closed loop ran.

    Parameters
    ----------
    run : RunSpec
        The run: controller, configurations, scenario, seed and duration.
    bundle : DesignBundle or None
        Designs built by the client, installed before the run; None uses this host's design cache
        (``--only``).
    rerun : str, optional
        The command that reruns this run alone, stored in ``run.json``.

    Returns
    -------
    dict of str to bytes
        File name -> contents.

    Raises
    ------
    WorkerRefused : this process runs another code path or code version than the bundle's builder.
    """
    from aeromanip.experiment import run as run_loop
    from aeromanip.metrics import compute_metrics

    t0 = time.perf_counter()
    folder = install_bundle(bundle) if bundle is not None else None
    files: dict[str, bytes] = {}
    extra: dict[str, Any] = {
        "rerun": rerun,
        "code_path": asdict(code_path()),
        "host": os.uname().nodename,
        "pid": os.getpid(),
        "started_unix_s": time.time(),
    }
    try:
        cfg = Config.from_dict(run.controller_config)
        plant_cfg = Config.from_dict(run.plant_config)
        spec = scenario_from_dict(run.scenario_doc, source=run.scenario)
        t_build = time.perf_counter()
        cascade = _cascade(run.controller, cfg)
        t_loop = time.perf_counter()
        record = run_loop(
            spec,
            cascade,
            cfg,
            duration=run.duration,
            seed=run.seed,
            name=run.controller,
            plant_cfg=plant_cfg,
        )
        metrics = compute_metrics(record, cfg).to_json()
        t_done = time.perf_counter()
        files[RECORD_FILE] = encode_record(record.signals)
        files[META_FILE] = _json(record.meta.to_json())
        files["metrics.json"] = _json(metrics)
        status, message = record.meta.status, record.meta.message
        extra |= {
            "setup_s": t_build - t0,
            "build_s": t_loop - t_build,
            "loop_s": record.meta.wall_time_s,
            "run_s": t_done - t_loop,
            "encode_s": time.perf_counter() - t_done,
            "config_digest": record.meta.config_digest,
            "plant_config_digest": record.meta.plant_config_digest,
        }
    except Exception as exc:
        status, message = ERROR, f"{type(exc).__name__}: {exc}"
    if bundle is not None and folder is not None:
        extra["design_bundle"] = bundle.digest
        extra["worker_built"] = built_locally(bundle, folder)
        extra["worker_cache"] = str(folder)
    extra["task_s"] = time.perf_counter() - t0
    extra["finished_unix_s"] = time.time()
    files["run.json"] = _json(_run_doc(run, status, message, **extra))
    return files


# ------------------------------------------------------------------------------------------------
# Client side
# ------------------------------------------------------------------------------------------------
def completed_runs(out: Path) -> set[str]:
    """Run ids with a complete folder under ``out/runs`` (renamed into place, so complete).

    Parameters
    ----------
    out : Path
        The campaign's output folder.

    Returns
    -------
    set of str
        Run ids; empty where ``out/runs`` does not exist.
    """
    runs = out / "runs"
    if not runs.is_dir():
        return set()
    return {
        p.name
        for p in runs.iterdir()
        if p.is_dir() and not p.name.startswith(".") and (p / "run.json").is_file()
    }


def _write_run(out: Path, run_id: str, files: Mapping[str, bytes], replace: bool = False) -> None:
    """Write one run's files as ``out/runs/<run_id>/`` with the shared atomic-folder protocol
    (:func:`~aeromanip.experiment.output.atomic_dir`); a run already there is kept unless ``replace``
    (a task the scheduler ran twice leaves its first copy)."""
    final = out / "runs" / run_id
    if final.exists() and not replace:
        return
    with atomic_dir(final) as tmp:
        for name, data in files.items():
            with open(tmp / name, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())


def _clean_tmp(out: Path) -> None:
    runs = out / "runs"
    if runs.is_dir():
        for p in runs.iterdir():
            if TEMP_MARKER in p.name and p.name.startswith("."):
                shutil.rmtree(p, ignore_errors=True)


class _Progress:
    """Runs done / total, failures, ETA: a live line on a terminal, one line per 10 % otherwise."""

    def __init__(self, stream: Any, total: int):
        self.stream, self.total, self.done, self.failed = stream, total, 0, 0
        self.t0 = time.perf_counter()
        self.tty = bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())
        self.decile = 0

    def step(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if self.stream is None or self.total == 0:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done)
        line = f"runs {self.done}/{self.total}, failures {self.failed}, ETA {eta:.0f} s"
        if self.tty:
            self.stream.write(f"\r  {line}   ")
            if self.done == self.total:
                self.stream.write("\n")
        elif math.floor(10 * self.done / self.total) > self.decile:
            self.decile = math.floor(10 * self.done / self.total)
            self.stream.write(f"  {line}\n")
        self.stream.flush()


def _client(opts: CampaignOptions) -> tuple[Any, Any]:
    from distributed import Client, LocalCluster

    if opts.scheduler:
        return Client(opts.scheduler, timeout=30), None
    n = opts.workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, scheduler_port=0
    )
    return Client(cluster), cluster


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _timed_code_path() -> dict[str, Any]:
    """This process's code path and the seconds it took (its first call imports the model's code)."""
    t0 = time.perf_counter()
    path = asdict(code_path())
    return {"path": path, "s": time.perf_counter() - t0}


def _check_workers(client: Any, bundle: DesignBundle) -> dict[str, float]:
    """Refuse workers on another code path than ``bundle``'s; each worker's seconds for the check."""
    got = client.run(_timed_code_path)
    paths = {w: g["path"] for w, g in got.items()}
    bad = {w: p for w, p in paths.items() if p != asdict(bundle.path)}
    if bad:
        w, p = next(iter(bad.items()))
        raise ConfigError(
            "--scheduler",
            f"workers with the client's code path {asdict(bundle.path)}; {len(bad)} differ, e.g. {w}: {p}",
            show_got=False,
        )
    return {w: g["s"] for w, g in got.items()}


def _warm_workers(
    client: Any, shipped: Any, jobs: Sequence[tuple[str, Mapping[str, Any]]]
) -> dict[str, float]:
    """Each current worker's :func:`warm_up`, one task pinned to it; worker address -> wall time, s. A
    warm-up that fails is left out: that worker's runs meet the same failure and report it."""
    from distributed import wait

    unique = list({json.dumps([c, dict(d)], sort_keys=True): (c, dict(d)) for c, d in jobs}.values())
    futures = {
        w: client.submit(warm_up, shipped, unique, workers=[w], allow_other_workers=False, pure=False)
        for w in client.scheduler_info()["workers"]
    }
    wait(list(futures.values()))
    return {w: f.result() for w, f in futures.items() if f.status == "finished"}


def _write_campaign_doc(out: Path, spec: CampaignSpec, runs: Sequence[RunSpec]) -> None:
    doc = {
        "name": spec.name,
        "source": spec.source,
        "axes": [a.key for a in spec.axes],
        "controllers": list(spec.controllers),
        "runs": [r.run_id for r in runs],
    }
    write_atomic(out / "campaign.json", _json(doc))


def run_campaign(opts: CampaignOptions) -> CampaignResult:
    """Run (or resume) a campaign and write its table and report.

    Parameters
    ----------
    opts : CampaignOptions
        The campaign file, output folder, workers or scheduler, and what to run.

    Returns
    -------
    CampaignResult
        Run counts, timings and the paths of the table and report.

    Raises
    ------
    ConfigError : a bad campaign file or axis (before any run), an existing output without ``resume``,
        an unknown ``only`` id, or workers whose code path differs from the client's.
    """
    from aeromanip.campaigns.report import write_report
    from aeromanip.campaigns.table import write_table

    t0 = time.perf_counter()
    spec = load_campaign(opts.campaign)
    runs = expand(spec)
    by_id = {r.run_id: r for r in runs}
    out = opts.out
    if opts.dry_run:
        workers = opts.workers or os.cpu_count() or 1
        est = estimate_wall_s(runs, workers)
        print(f"{spec.name}: {len(runs)} runs; estimated wall time {est:.0f} s on {workers} workers")
        return CampaignResult(len(runs), 0, 0, 0, 0, 0, time.perf_counter() - t0, None, None)
    for rid in opts.only:
        if rid not in by_id:
            raise ConfigError("--only", f"a run id of this campaign (see {out}/campaign.json)", rid)
    done = completed_runs(out)
    if done and not opts.resume and not opts.only:
        raise ConfigError(
            "--out", f"an empty folder, or --resume ({out} already holds {len(done)} runs)", show_got=False
        )
    out.mkdir(parents=True, exist_ok=True)
    _clean_tmp(out)
    _write_campaign_doc(out, spec, runs)
    selected = [by_id[r] for r in opts.only] if opts.only else runs
    skipped = 0 if opts.only else sum(r.run_id in done for r in runs)
    todo = selected if opts.only else [r for r in runs if r.run_id not in done]
    refused = 0
    to_submit: list[RunSpec] = []
    for r in todo:
        reason = _refusal(Config.from_dict(r.plant_config), scenario_from_dict(r.scenario_doc))
        if reason is None:
            to_submit.append(r)
        else:
            refused += 1
            files = {"run.json": _json(_run_doc(r, REFUSED, reason))}
            _write_run(out, r.run_id, files, replace=bool(opts.only))
    progress = _Progress(opts.progress, len(to_submit))
    failed = not_run = 0
    prepare_s = cluster_s = execute_s = 0.0
    peak: tuple[float, ...] = ()
    warm: tuple[float, ...] = ()
    write_s = 0.0
    rerun = {r.run_id: rerun_command(opts.campaign, out, r.run_id) for r in to_submit}
    if opts.only:
        for r in to_submit:
            files = execute_run(r, None, rerun[r.run_id])
            _write_run(out, r.run_id, files, replace=True)
            ok = json.loads(files["run.json"])["status"] == "COMPLETE"
            failed += 0 if ok else 1
            progress.step(ok)
    elif to_submit:
        from distributed import as_completed

        from aeromanip.campaigns.designs import prepare_designs

        t_prep = time.perf_counter()
        bundle = prepare_designs([(r.controller, r.controller_config) for r in to_submit])
        t_cluster = time.perf_counter()
        prepare_s = t_cluster - t_prep
        client, cluster = _client(opts)
        try:
            check = _check_workers(client, bundle)
            cluster_s = time.perf_counter() - t_cluster
            shipped = client.scatter(bundle, broadcast=True)
            jobs = [(r.controller, r.controller_config) for r in to_submit]
            warmed = _warm_workers(client, shipped, jobs)
            warm = tuple(sorted(s + check.get(w, 0.0) for w, s in warmed.items()))
            t_exec = time.perf_counter()
            # Longest first, so the last runs to finish are short ones and no worker idles long at the end.
            futures = {
                client.submit(
                    execute_run,
                    r,
                    shipped,
                    rerun[r.run_id],
                    key=f"run-{r.run_id}",
                    pure=False,
                    priority=round(1e3 * estimate_wall_s([r], 1)),
                ): r
                for r in to_submit
            }
            for fut in as_completed(list(futures)):
                r = futures.pop(fut)
                try:
                    files = fut.result()
                except WorkerRefused as exc:
                    not_run += 1
                    print(f"aeromanip: run {r.run_id} not run: {exc}", file=sys.stderr)
                    progress.step(False)
                    continue
                except Exception as exc:  # the worker died (KilledWorker) or the task could not run
                    files = {"run.json": _json(_run_doc(r, ERROR, f"{type(exc).__name__}: {exc}"))}
                finally:
                    # Held futures keep their results in the workers' memory: drop each once it is here.
                    fut.release()
                t_write = time.perf_counter()
                _write_run(out, r.run_id, files)
                write_s += time.perf_counter() - t_write
                ok = json.loads(files["run.json"])["status"] == "COMPLETE"
                failed += 0 if ok else 1
                progress.step(ok)
            execute_s = time.perf_counter() - t_exec
            peak = tuple(sorted(client.run(_peak_rss_mb).values()))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table = write_table(out, [r.run_id for r in runs])
    report = write_report(out, spec)
    return CampaignResult(
        total=len(runs),
        skipped=skipped,
        ran=len(to_submit) - not_run,
        refused=refused,
        failed=failed,
        not_run=not_run,
        wall_s=time.perf_counter() - t0,
        table=table,
        report=report,
        prepare_s=prepare_s,
        cluster_s=cluster_s,
        execute_s=execute_s,
        worker_peak_rss_mb=peak,
        worker_warm_up_s=warm,
        write_s=write_s,
    )
