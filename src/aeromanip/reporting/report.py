"""``aeromanip reproduce``: run the paper's simulation study (sec. V) and write its report.

For every scenario (``paper-s1``, ``paper-s2``) and controller (``lpv-mpc``, ``ertf``, ``geometric`` by
default) it runs the closed loop with :func:`aeromanip.experiment.run`, saves the record and
:func:`aeromanip.metrics.compute_metrics`' document, then draws the figures and writes ``report.md``::

    DIR/report.md                               the report (tables, figures, timing, links)
    DIR/report.html                             the same report as a web page (figures, videos)
    DIR/summary.json                            what ran, for tools (the README generator)
    DIR/<scenario>/<controller>/record.npz      signals        (aeromanip.experiment.save_record)
    DIR/<scenario>/<controller>/meta.json       metadata
    DIR/<scenario>/<controller>/metrics.json    metrics + "run_key" (what the run was, for --resume)
    DIR/figures/<scenario>-<figure>.png         figures (reporting.figures.figure_set)
    DIR/videos/<scenario>.mp4                   the main controllers side by side (reporting.video)

Every file is written atomically. With ``resume=True`` a run whose ``metrics.json`` carries the same run key
(config digest, scenario digest, controller, duration, seed) and whose record exists is loaded instead of
rerun, so an interrupted study picks up where it stopped. The key does not include the source code: after
changing a controller, rerun without ``--resume``.

An unknown controller name is an error (a typo must not shrink a study silently).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aeromanip.experiment.records import Record, load_record, save_record, write_atomic
from aeromanip.experiment.status import ExitStatus
from aeromanip.params import Config
from aeromanip.reporting import comparison, frontier, tables
from aeromanip.reporting.colors import is_main
from aeromanip.reporting.figures import figure_set, write_figures
from aeromanip.reporting.html import report_page
from aeromanip.reporting.provenance import tree_hashes
from aeromanip.scenarios import ScenarioSpec

__all__ = [
    "PAPER_SCENARIOS",
    "PAPER_CONTROLLERS",
    "QUICK_DURATION_S",
    "ReproduceOptions",
    "RunOutcome",
    "ReproduceResult",
    "config_digest",
    "run_key",
    "is_current",
    "split_controllers",
    "figure_files",
    "render_report",
    "reproduce",
]

PAPER_SCENARIOS = ("paper-s1", "paper-s2")
#: The controllers of the study: ours, the paper's baseline, and our extra geometric baseline.
PAPER_CONTROLLERS = ("lpv-mpc", "ertf", "geometric")
#: Simulated time per run with ``quick`` (tests): it covers the start-up transient and gives every loop and
#: figure data, and the first joint step at t = 5 s (the arm's reaction is what the study is about).
QUICK_DURATION_S = 6.0

Log = Callable[[str], None]


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class ReproduceOptions:
    """What to run and where.

    Attributes
    ----------
    out : Path
        Output folder.
    controllers : tuple of str
        Controllers to run (in report order).
    scenarios : tuple of str
        Scenarios to run (in report order).
    config : str
        Config name or TOML path.
    seed : int
        Plant seed of every run.
    quick : bool
        :data:`QUICK_DURATION_S` per run (tests).
    duration : float or None
        Per-run duration, s (None: the scenario's, or the quick one).
    resume : bool
        Reuse runs whose metrics.json matches (see the module doc).
    videos : bool
        Write one video per scenario of the main controllers side by side (needs an OpenGL backend;
        without one the report says so).
    video_fps : float
        The videos' frame rate, frames per second.
    """

    out: Path
    controllers: tuple[str, ...] = PAPER_CONTROLLERS
    scenarios: tuple[str, ...] = PAPER_SCENARIOS
    config: str = "paper"
    seed: int = 0
    quick: bool = False
    duration: float | None = None
    resume: bool = False
    videos: bool = True
    video_fps: float = 30.0


@dataclass
class RunOutcome:
    """One (scenario, controller) run: where it is, its metrics document, whether it was reused.

    Attributes
    ----------
    scenario : str
        Scenario name.
    controller : str
        Controller name.
    dir : Path
        The run's folder (``record.npz``, ``meta.json``, ``metrics.json``).
    metrics : dict of str to object
        The parsed ``metrics.json``.
    message : str
        The run's exit message (empty where it completed without one).
    resumed : bool
        The run was reused (``--resume``), not run.
    wall_s : float
        Wall time of building and running it, s (0 for a reused run).
    """

    scenario: str
    controller: str
    dir: Path
    metrics: dict[str, Any]
    message: str
    resumed: bool
    wall_s: float

    @property
    def complete(self) -> bool:
        """The run's status is COMPLETE."""
        return self.metrics.get("status") == "COMPLETE"


@dataclass
class ReproduceResult:
    """What :func:`reproduce` did: the runs, the controllers skipped (name -> why), the files written.

    Attributes
    ----------
    outcomes : list of RunOutcome
        The runs, in the order they ran.
    unavailable : dict of str to str
        Registered controllers this host cannot run -> why (skipped).
    failed : dict of str to str
        Controllers that failed to build or run -> the error.
    report : Path
        The written ``report.md``.
    figures : list of Path
        The written figure files.
    interrupted : bool
        The study stopped early (Ctrl-C); ``--resume`` continues it.
    """

    outcomes: list[RunOutcome]
    unavailable: dict[str, str]
    failed: dict[str, str]
    report: Path
    figures: list[Path] = field(default_factory=list)
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        """Every run completed, no controller failed to build, and something ran."""
        return bool(self.outcomes) and not self.failed and all(o.complete for o in self.outcomes)


# ------------------------------------------------------------------------------------------------
# Run keys (--resume)
# ------------------------------------------------------------------------------------------------
def config_digest(cfg: Config) -> str:
    """Hash of the configuration's parameters (its TOML as a table).

    Parameters
    ----------
    cfg : Config
        The configuration.

    Returns
    -------
    str
        16 hex digits of SHA-256 over its sorted JSON.
    """
    return hashlib.sha256(json.dumps(cfg.raw, sort_keys=True, default=str).encode()).hexdigest()[:16]


def run_key(cfg: Config, spec: ScenarioSpec, controller: str, duration: float, seed: int) -> dict[str, Any]:
    """What makes two runs the same run: equal keys, equal numbers (for the same source code).

    Parameters
    ----------
    cfg : Config
        The configuration (its digest goes in the key).
    spec : ScenarioSpec
        The scenario (its name and digest go in the key).
    controller : str
        Controller name.
    duration : float
        Simulated duration, s.
    seed : int
        Plant seed.

    Returns
    -------
    dict of str to object
        ``config_digest``, ``scenario``, ``scenario_digest``, ``controller``, ``duration_s`` and ``seed``.
    """
    return {
        "config_digest": config_digest(cfg),
        "scenario": spec.name,
        "scenario_digest": spec.digest(),
        "controller": controller,
        "duration_s": float(duration),
        "seed": int(seed),
    }


def is_current(run_dir: Path, key: Mapping[str, Any]) -> bool:
    """True when ``run_dir`` holds a complete set of files written for run ``key``.

    Parameters
    ----------
    run_dir : Path
        The run's folder.
    key : Mapping of str to object
        The run key (:func:`run_key`) its ``metrics.json`` must hold.

    Returns
    -------
    bool
        Whether ``record.npz``, ``meta.json`` and a readable ``metrics.json`` with this key are there, and
        the run was not interrupted (an interrupted run is redone).
    """
    try:
        m = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return False
    files = all((run_dir / f).is_file() for f in ("record.npz", "meta.json"))
    finished = m.get("status") != ExitStatus.INTERRUPTED.value  # a run cut short by the user is redone
    return files and finished and m.get("run_key") == dict(key)


def split_controllers(names: Sequence[str], registered: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``names`` into (registered, unknown), each in the order given, without repeats.

    Parameters
    ----------
    names : sequence of str
        The controllers asked for.
    registered : sequence of str
        The registered names.

    Returns
    -------
    known : list of str
        The registered ones.
    unknown : list of str
        The unknown ones.
    """
    seen = list(dict.fromkeys(names))
    return [n for n in seen if n in registered], [n for n in seen if n not in registered]


def figure_files(scenarios: Sequence[str], controllers: Sequence[str] = PAPER_CONTROLLERS) -> list[str]:
    """The figure files the report links, relative to the output folder.

    Parameters
    ----------
    scenarios : sequence of str
        Scenario names.
    controllers : sequence of str, optional
        The controllers that ran (they decide which figures exist).

    Returns
    -------
    list of str
        ``figures/<stem>.png`` paths, per scenario in the order of :func:`figure_set`.
    """
    return [f"figures/{f.file_stem}.png" for s in scenarios for f in figure_set(controllers, s)]


#: Pixels of one controller's tile in the study's videos (three side by side: 1248 x 320).
VIDEO_TILE = (416, 320)


def _write_videos(
    out: Path, records: Mapping[str, Mapping[str, Record]], fps: float, log: Log
) -> tuple[dict[str, str], str]:
    """One video per scenario of its main controllers; (scenario -> relative path, why none were made)."""
    try:
        from aeromanip.plant import RenderingUnavailable
        from aeromanip.reporting.video import VideoOptions, render_runs
    except ImportError as exc:  # imageio or imageio-ffmpeg missing: the viz extra
        return {}, f"no videos: {exc} (install aeromanip[viz])"
    opts = VideoOptions(width=VIDEO_TILE[0], height=VIDEO_TILE[1], fps=fps, camera="chase")
    made: dict[str, str] = {}
    for scenario, by_c in records.items():
        runs = [(c, r) for c, r in by_c.items() if is_main(c)]
        if not runs:
            continue
        rel = f"videos/{scenario}.mp4"
        try:
            res = render_runs(runs, out / rel, opts)
        except RenderingUnavailable as exc:
            log(f"aeromanip reproduce: no videos: {exc}")
            return made, f"no videos: {exc}"
        log(
            f"aeromanip reproduce: wrote {rel} ({res.frames} frames, {res.duration_s:.2f} s; "
            f"rendered in {res.wall_s:.1f} s)"
        )
        made[scenario] = rel
    return made, ""


# ------------------------------------------------------------------------------------------------
# Running
# ------------------------------------------------------------------------------------------------
def _run_duration(opts: ReproduceOptions, spec: ScenarioSpec) -> float:
    if opts.duration is not None:
        return float(opts.duration)
    return min(QUICK_DURATION_S, spec.duration) if opts.quick else float(spec.duration)


def _run_one(
    cfg: Config,
    spec: ScenarioSpec,
    controller: str,
    duration: float,
    seed: int,
    run_dir: Path,
    progress: Callable[[float, float], None] | None,
) -> tuple[Record, dict[str, Any]]:
    from aeromanip.controllers.registry import make_controller
    from aeromanip.experiment import run
    from aeromanip.metrics import compute_metrics

    # A fresh controller per run: a run's numbers must not depend on what ran before it.
    cascade = make_controller(controller, cfg)
    record = run(spec, cascade, cfg, duration=duration, seed=seed, progress=progress, name=controller)
    save_record(record, run_dir)
    metrics = compute_metrics(record, cfg).to_json()
    metrics["run_key"] = run_key(cfg, spec, controller, duration, seed)
    # metrics.json last: its run key is what --resume trusts, so it must not exist before the record does.
    write_atomic(run_dir / "metrics.json", (json.dumps(metrics, indent=2) + "\n").encode())
    return record, metrics


def reproduce(
    opts: ReproduceOptions,
    *,
    log: Log = _stderr,
    progress: Callable[[float, float], None] | None = None,
) -> ReproduceResult:
    """Run the study of ``opts`` and write the report (see the module docstring).

    Parameters
    ----------
    opts : ReproduceOptions
        What to run.
    log : callable, optional
        Called with one line per event (default: stderr).
    progress : callable or None, optional
        Per-run progress callback ``(t, duration)`` passed to the runner.

    Returns
    -------
    ReproduceResult
        The runs, skipped controllers and written files.

    Raises
    ------
    UnknownController
        A name in ``opts.controllers`` that the project does not know.
    UnknownScenario
        A bad scenario.
    ConfigError
        A bad scenario or configuration.
    """
    from aeromanip.config import load_config
    from aeromanip.controllers.registry import UnknownController, controller_names, unavailable_reason
    from aeromanip.scenarios import get_scenario

    cfg = load_config(opts.config)
    specs = [get_scenario(s) for s in opts.scenarios]
    for spec in specs:
        spec.check_arm(cfg.uam.n_joints)
    avail, unknown = split_controllers(opts.controllers, controller_names())
    if unknown:
        raise UnknownController(
            f"unknown controller {unknown[0]!r}; registered: {', '.join(controller_names())}"
        )
    unavailable: dict[str, str] = {}
    for n in [n for n in avail if unavailable_reason(n) is not None]:  # an optional package is missing
        avail.remove(n)
        unavailable[n] = f"not available: {unavailable_reason(n)}"
        log(f"aeromanip reproduce: controller {n!r} is {unavailable[n]}; skipped")
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)

    outcomes: list[RunOutcome] = []
    failed: dict[str, str] = {}
    records: dict[str, dict[str, Record]] = {s.name: {} for s in specs}
    plan = [(spec, c) for spec in specs for c in avail]
    interrupted = False
    for i, (spec, c) in enumerate(plan, start=1):
        if c in failed:
            continue
        T = _run_duration(opts, spec)
        key = run_key(cfg, spec, c, T, opts.seed)
        run_dir = out / spec.name / c
        tag = f"[{i}/{len(plan)}] {spec.name} / {c}"
        if opts.resume and is_current(run_dir, key):
            rec = load_record(run_dir)
            metrics = json.loads((run_dir / "metrics.json").read_text())
            log(f"{tag}: up to date ({metrics.get('status')}), reused (--resume)")
            outcomes.append(RunOutcome(spec.name, c, run_dir, metrics, rec.meta.message, True, 0.0))
            records[spec.name][c] = rec
            continue
        log(f"{tag}: running {T:g} s ...")
        w0 = time.perf_counter()
        try:
            rec, metrics = _run_one(cfg, spec, c, T, opts.seed, run_dir, progress)
        except (KeyboardInterrupt, UnknownController):
            raise
        except Exception as exc:  # a controller that cannot be built is reported, the study goes on
            failed[c] = f"failed to build or run: {type(exc).__name__}: {exc}"
            log(f"{tag}: {failed[c]}")
            continue
        wall = time.perf_counter() - w0
        if progress is not None:
            sys.stderr.write("\n")
        sim_wall = rec.meta.wall_time_s
        log(
            f"{tag}: {rec.meta.status}, simulated {rec.t[-1] if rec.t.size else 0.0:g} s in {sim_wall:.1f} s "
            f"(real-time factor {rec.meta.real_time_factor:.1f}); set-up {max(0.0, wall - sim_wall):.1f} s"
            + (f": {rec.meta.message}" if rec.meta.message else "")
        )
        outcomes.append(RunOutcome(spec.name, c, run_dir, metrics, rec.meta.message, False, wall))
        records[spec.name][c] = rec
        if rec.status is ExitStatus.INTERRUPTED:
            # The runner turns Ctrl-C into an INTERRUPTED record; stop the study there, but still write the
            # report of what ran (--resume continues: an interrupted run is never reused).
            interrupted = True
            break

    figures: list[Path] = []
    ran = [c for c in avail if c not in failed]
    for spec in specs:
        by_c = {c: records[spec.name][c] for c in ran if c in records[spec.name]}
        for _, paths in write_figures(by_c, spec.name, out / "figures"):
            figures += paths
    videos, no_videos = ({}, "videos not requested")
    if opts.videos:
        videos, no_videos = _write_videos(out, records, opts.video_fps, log)
    durations = {s.name: _run_duration(opts, s) for s in specs}
    limits = {c: next((r[c].meta.actuator_limits for r in records.values() if c in r), None) for c in ran}
    report = render_report(
        metrics={s.name: {o.controller: o.metrics for o in outcomes if o.scenario == s.name} for s in specs},
        messages={(o.scenario, o.controller): o.message for o in outcomes},
        scenarios=[s.name for s in specs],
        controllers=ran,
        unavailable=unavailable,
        failed=failed,
        header=_header(opts, cfg, durations) | {"interrupted": "yes" if interrupted else "no"},
        limits=limits,
        videos=videos,
        no_videos=no_videos,
    )
    if not interrupted:  # the frontier section: nmpc against the cascades (empty when nmpc was not asked for)
        window = QUICK_DURATION_S if opts.quick else opts.duration or frontier.WINDOW_S
        window = min(frontier.WINDOW_S, window)
        section, frontier_files = frontier.study_section(cfg, ran, unavailable, out, window_s=window, log=log)
        report += section
        figures += frontier_files
    report_path = out / "report.md"
    write_atomic(report_path, report.encode())
    page = report_page(report, "aeromanip: reproduction of the paper's simulation study", ran)
    write_atomic(out / "report.html", page.encode())
    summary = {
        "scenarios": [s.name for s in specs],
        "controllers": ran,
        "not_available": unavailable,
        "failed": failed,
        "quick": opts.quick,
        "durations_s": durations,
        "seed": opts.seed,
        "config": opts.config,
        "config_digest": config_digest(cfg),
        "commit": _commit(),
        "source_trees": tree_hashes(),
        "actuator_limits": limits,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "runs": {
            s.name: {o.controller: f"{s.name}/{o.controller}" for o in outcomes if o.scenario == s.name}
            for s in specs
        },
        "figures": [str(p.relative_to(out)) for p in figures],
        "videos": videos,
        "interrupted": interrupted,
    }
    write_atomic(out / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    log(f"aeromanip reproduce: wrote {report_path} ({len(outcomes)} runs, {len(figures)} figures)")
    return ReproduceResult(outcomes, unavailable, failed, report_path, figures, interrupted)


def _commit() -> str:
    from aeromanip.experiment import git_commit

    return git_commit()


def _header(opts: ReproduceOptions, cfg: Config, durations: Mapping[str, float]) -> dict[str, str]:
    return {
        "command": "aeromanip reproduce"
        + (" --quick" if opts.quick else "")
        + (f" --duration {opts.duration:g}" if opts.duration is not None else "")
        + f" --config {opts.config} --seed {opts.seed}",
        "commit": _commit(),
        "config": f"{opts.config} (digest {config_digest(cfg)})",
        "durations": ", ".join(f"{s} {d:g} s" for s, d in durations.items()),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "quick": "yes" if opts.quick else "no",
    }


# ------------------------------------------------------------------------------------------------
# The report
# ------------------------------------------------------------------------------------------------
IAE_NOTE = (
    "The paper's columns are its printed Table III (scenario 1, LPV+MPC and ERTF). Its trajectories are not "
    "published, nor its plant and simulator settings (it ran ROS/Gazebo), so equal numbers are not expected: "
    "the ranking of the controllers is what can be compared. The paper prints the IAE with the units of "
    "the state (m, rad); they are integrals over time (m·s, rad·s). Attitude errors are against each "
    "controller's own outer-loop target η_r, as the attitude loop sees them."
)


def comparison_sections(
    metrics: Mapping[str, Mapping[str, Mapping[str, Any]]],
    scenarios: Sequence[str],
    controllers: Sequence[str],
    limits: Mapping[str, Mapping[str, Any] | None],
    level: str = "##",
    headline_only: bool = False,
) -> list[str]:
    """The comparison part of the report and the README (markdown lines): the task-metric table of the main
    controllers with its generated sentences, the ablations, the inner-loop diagnostics, the certificates
    and the actuator authority.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        The scenarios that ran, in order.
    controllers : sequence of str
        The controllers that ran, in order.
    limits : Mapping of str to Mapping or None
        Each controller's ``actuator_limits`` (``meta.json``).
    level : str, optional
        Markdown heading prefix of the sections.
    headline_only : bool, optional
        The task and diagnostic tables show the main controllers only (the README); the ablations keep
        their own table either way.

    Returns
    -------
    list of str
        Markdown lines.
    """
    main = [c for c in comparison.MAIN_CONTROLLERS if c in controllers]
    others = [c for c in controllers if c not in main]
    ablations = [c for c in others if c in comparison.ABLATIONS]
    L = [f"{level} Task metrics (the headline comparison)", ""]
    L += [
        "IAE of the metrics every controller shares: position, yaw, joint angles and the end effector's "
        "distance from where the reference pose (ζ_r, level, ψ_r) and the reference joint angles put it. "
        "The task cost is the sum of the state IAE (m·s and rad·s).",
        "",
        comparison.task_table(metrics, scenarios, main if headline_only else main + others),
        "",
    ]
    L += [f"- {s}" for s in comparison.comparison_sentences(metrics, scenarios, main)]
    L += [f"- {s}" for s in comparison.winner_sentences(metrics, scenarios, main)]
    L += [""]
    if ablations:
        L += [f"{level} What the tube, the terminal set and the other choices change", ""]
        L += [comparison.ablation_table(metrics, scenarios, ablations), ""]
        L += [f"- {s}" for s in comparison.ablation_sentences(metrics, scenarios, ablations)]
        L += [""]
    L += [f"{level} Inner-loop diagnostics", ""]
    L += [
        "Roll and pitch against each cascade's own outer-loop attitude target: how well the inner loop "
        "follows what its outer loop asks, not a task metric (the targets differ between cascades).",
        "",
        comparison.diagnostic_table(metrics, scenarios, main if headline_only else main + others),
        "",
    ]
    L += [f"{level} Certificates", ""]
    L += [
        "A tube's containment counts the samples whose tube was imposed when it was predicted (status "
        "`ok` or `no_terminal`); a loop clamped at more than half of its steps (`tube_clamped`: the "
        "tightened sets were empty and the nominal problem was solved) reports none. *Envelope exceeded*: "
        "loop steps whose scheduling signals left the envelope the designs are certified over. *Infeasible "
        "QPs*: steps whose QP failed and fell back. See docs/glossary.md.",
        "",
        comparison.certificate_table(metrics, scenarios, controllers),
        "",
    ]
    if any(limits.values()):
        L += [f"{level} Actuator authority", ""]
        L += [
            "The limits every controller imposes (one actuator model), against the rotors' full torque "
            "authority about mid-range thrust.",
            "",
            comparison.authority_table(limits),
            "",
        ]
    return L


def render_report(
    metrics: Mapping[str, Mapping[str, Mapping[str, Any]]],
    messages: Mapping[tuple[str, str], str],
    scenarios: Sequence[str],
    controllers: Sequence[str],
    unavailable: Mapping[str, str],
    failed: Mapping[str, str],
    header: Mapping[str, str],
    limits: Mapping[str, Mapping[str, Any] | None] | None = None,
    videos: Mapping[str, str] | None = None,
    no_videos: str = "",
) -> str:
    """The markdown of ``report.md`` from the runs' metrics documents (pure: no files are read).

    Links are relative to the report's folder: ``<scenario>/<controller>/{record.npz, meta.json,
    metrics.json}``, ``figures/<scenario>-<figure>.png`` and ``videos[scenario]``.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    messages : Mapping of (str, str) to str
        ``messages[(scenario, controller)]``: the run's exit message (``meta.json``).
    scenarios : sequence of str
        The scenarios, in report order.
    controllers : sequence of str
        The controllers that ran, in report order.
    unavailable : Mapping of str to str
        Controllers skipped as not available here -> why.
    failed : Mapping of str to str
        Controllers that failed to build or run -> the error.
    header : Mapping of str to str
        ``command``, ``commit``, ``config``, ``durations``, ``created``, and ``quick`` and
        ``interrupted`` (``"yes"`` adds the matching note).
    limits : Mapping of str to Mapping or None, optional
        Each controller's ``actuator_limits`` (``meta.json``); None: no authority section.
    videos : Mapping of str to str or None, optional
        Scenario -> relative path of its video; None or empty: the figures only.
    no_videos : str, optional
        Why there are no videos (shown where ``videos`` is empty).

    Returns
    -------
    str
        The markdown of ``report.md``.
    """
    videos = videos or {}
    links = {(s, c): f"{s}/{c}/metrics.json" for s in scenarios for c in metrics.get(s, {})}
    L: list[str] = ["# Reproduction of the paper's simulation study (sec. V, Figs. 4–15, Table III)", ""]
    L += [
        f"- command: `{header.get('command', '')}`",
        f"- commit: `{header.get('commit', '')}`",
        f"- config: {header.get('config', '')}",
        f"- simulated time per run: {header.get('durations', '')}",
        f"- created: {header.get('created', '')}",
        "",
    ]
    if header.get("quick") == "yes":
        L += [
            "> **Quick run** (for tests): every run is short, so the IAE integrates over a few seconds and "
            "is not comparable with the paper's 40 s values.",
            "",
        ]
    if header.get("interrupted") == "yes":
        L += ["> **Interrupted**: the study stopped early; `--resume` continues it.", ""]
    L += ["## Controllers", ""]
    L += [f"- ran: {', '.join(f'`{c}`' for c in controllers) or 'none'}"]
    for c, why in unavailable.items():
        L += [f"- `{c}`: {why}"]
    for c, why in failed.items():
        L += [f"- `{c}`: {why}"]
    L += ["", "## Runs", "", tables.runs_table(metrics, scenarios, controllers, links, messages), ""]
    L += comparison_sections(metrics, scenarios, controllers, limits or {})
    L += ["## IAE (Table III)", "", IAE_NOTE, ""]
    L += [tables.iae_table(metrics, scenarios, controllers), ""]
    if any(m.get("status") != "COMPLETE" for by_c in metrics.values() for m in by_c.values()):
        L += ["† the run stopped early: its IAE covers less time and is not comparable.", ""]
    L += ["Ranking per state (lowest IAE first; complete runs only):", ""]
    L += [tables.ranking_table(metrics, scenarios, controllers), ""]
    L += ["## Videos", ""]
    if videos:
        L += [
            "Each run replayed from its record (no new simulation), the main controllers side by side, "
            "the reference path black and the end effector's path in the controller's colour.",
            "",
        ]
        for s in scenarios:
            if s in videos:
                mains = [c for c in controllers if is_main(c) and c in metrics.get(s, {})]
                L += [f"[{s}: {', '.join(mains)}]({videos[s]})", ""]
    else:
        L += [f"None: {no_videos or 'no main controller ran'}.", ""]
    L += ["## Figures", ""]
    for s in scenarios:
        L += [f"### {s}", ""]
        for f in figure_set(controllers, s):
            L += [
                f"**{f.caption}** (cf. the paper's {f.paper})",
                "",
                f"![{s} {f.caption}](figures/{f.file_stem}.png)",
                "",
            ]
    L += ["## Solver timing", ""]
    L += [
        "Wall time per step of each loop where it ran (ms), of the whole cascade call, and the real-time "
        "factor (simulated time / wall time of the closed loop, plant included). Fallbacks and infeasible "
        "QPs are counted over all loops: a step is infeasible when its QP failed and the loop fell back; "
        "every other outcome is counted by status in each run's metrics.json (`statuses`). Containment as "
        "in the Certificates section.",
        "",
        tables.timing_table(metrics, scenarios, controllers, links),
        "",
    ]
    return "\n".join(L)
