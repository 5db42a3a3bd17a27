"""Command line: ``aeromanip run | check | scenarios | controllers | reproduce | tune | plot | render |
campaign``; ``aeromanip --version``.

Exit codes: 0 success; 1 a run that did not complete (DIVERGED, NAN, ...; its record is still written);
2 bad input (unknown scenario or controller, bad configuration, a check of :mod:`aeromanip.validation`,
unwritable output folder), reported as one line on stderr, before anything runs; 130 interrupted
(Ctrl-C, SIGTERM or SIGHUP: a run in progress still writes its partial record, status INTERRUPTED).
Warnings are one line on stderr too (``aeromanip: warning: ...``).

Every command that writes a result folder writes it through :func:`aeromanip.experiment.output.atomic_dir`:
the folder named by ``--out`` holds one complete result or the previous one. ``run --check`` and
``reproduce --check`` validate their arguments and stop before building any controller. Each subcommand is
a function ``cmd_<name>(args) -> int`` registered in :data:`COMMANDS` with a function that adds its
arguments; adding a subcommand means adding both.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from aeromanip.params import ConfigError

__all__ = ["main", "UsageError", "COMMANDS", "summary_table"]


class UsageError(Exception):
    """Bad input: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse prints usage + message; we want one line
        raise UsageError(message)


# ------------------------------------------------------------------------------------------------
# shared
# ------------------------------------------------------------------------------------------------
def _writable_parent(out: Path) -> None:
    """Raise :class:`UsageError` unless a result folder ``out`` can be created (nothing is created)."""
    if out.exists() and not out.is_dir():
        raise UsageError(
            f"--out: output folder {str(out)!r} is not writable (it is a file); choose another --out"
        )
    probe = out.parent.resolve() if str(out.parent) else Path.cwd()
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(
            f"--out: output folder {str(out)!r} is not writable ({probe} is not a writable folder)"
        )


def _check_writable(out: Path) -> None:
    """Create the folder ``out`` or raise :class:`UsageError` naming it (for commands that write files
    into an existing folder one by one, each atomically)."""
    _writable_parent(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(
            f"--out: output folder {str(out)!r} is not writable ({exc.strerror or exc})"
        ) from None


def _open_out(out: Path, *, keep: bool = False):
    """:func:`atomic_dir` of ``out``, its set-up errors as :class:`UsageError`."""
    from aeromanip.experiment.output import prepare_parent

    try:
        prepare_parent(out)
    except OSError as exc:
        raise UsageError(
            f"--out: output folder {str(out)!r} is not writable ({exc.strerror or exc})"
        ) from None
    from aeromanip.experiment.output import atomic_dir

    return atomic_dir(out, keep=keep)


def _progress_printer(quiet: bool = False) -> Callable[[float, float], None] | None:
    if quiet or not sys.stderr.isatty():
        return None

    def show(t: float, duration: float) -> None:
        width = 30
        done = int(width * min(t / duration, 1.0))
        sys.stderr.write(f"\r  [{'#' * done}{'.' * (width - done)}] t = {t:6.2f} / {duration:.2f} s")
        sys.stderr.flush()

    return show


def _progress_listener(quiet: bool):
    """The listener of :mod:`aeromanip.progress`: one line on stderr per message (none with --quiet)."""
    if quiet:
        return None

    def show(event) -> None:
        print(f"aeromanip: {event}", file=sys.stderr, flush=True)

    return show


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--check",
        action="store_true",
        help="validate the arguments, files and output folder, then stop (nothing is built or run)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress and no table: one summary line")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON document on stdout")


def _emit_json(doc: Mapping[str, Any]) -> None:
    print(json.dumps(doc, indent=2, allow_nan=True))


# ------------------------------------------------------------------------------------------------
# run
# ------------------------------------------------------------------------------------------------
def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="registered scenario name or path to a scenario TOML file")
    p.add_argument(
        "--controller", required=True, help="registered controller name (see `aeromanip controllers`)"
    )
    p.add_argument("--config", default="paper", help="config name or TOML path (default: paper)")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated time, s, a whole number of control periods (default: the scenario's)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of sensor noise and gusts, >= 0 (default: 0)")
    p.add_argument(
        "--out", default=None, help="output folder (default: results/<scenario>-<controller>-s<seed>)"
    )
    _add_common(p)


_UNITS = {"x": "m·s", "y": "m·s", "z": "m·s"}


def summary_table(metrics: Mapping[str, Any], setup_s: float | None = None) -> str:
    """The short table ``run`` ends with: status, IAE per state, end-effector error where the metrics have
    it, control-step time, setup and simulation time.

    Parameters
    ----------
    metrics : Mapping of str to object
        A ``metrics.json`` document.
    setup_s : float or None, optional
        Wall time before the closed loop started, s; None leaves the setup time out.

    Returns
    -------
    str
        The table's lines (– for a value the metrics lack or that is not finite).
    """

    def num(v: Any, spec: str) -> str:
        return format(v, spec) if isinstance(v, (int, float)) and math.isfinite(v) else "–"

    lines = []
    iae = metrics.get("iae", {})
    if iae:
        lines.append(f"  {'state':<8} {'IAE':>10}  unit")
        for k, v in iae.items():
            lines.append(f"  {k:<8} {num(v, '>10.4g'):>10}  {_UNITS.get(k, 'rad·s')}")
    ee = metrics.get("end_effector")
    if isinstance(ee, Mapping):
        for k, v in ee.items():
            lines.append(f"  {'ee ' + k:<8} {num(v, '>10.4g'):>10}")
    timing = metrics.get("timing", {})
    step = timing.get("control_step_ms", {})
    if step:
        lines.append(
            f"  control step: median {num(step.get('median'), '.3g')} ms, "
            f"p99 {num(step.get('p99'), '.3g')} ms, max {num(step.get('max'), '.3g')} ms"
        )
    rtf = timing.get("real_time_factor")
    sim = metrics.get("duration_s") or 0.0
    wall = sim / rtf if isinstance(rtf, (int, float)) and rtf else None
    times = (
        f"  simulation {num(wall, '.2f')} s for {sim:.2f} s simulated (real-time factor {num(rtf, '.1f')})"
    )
    if setup_s is not None:
        times = f"  setup {setup_s:.1f} s (model and designs, cached after first use);" + times[1:]
    lines.append(times)
    return "\n".join(lines)


def _run_inputs(args: argparse.Namespace):
    from aeromanip.config import load_config
    from aeromanip.scenarios import get_scenario
    from aeromanip.validation import check_controllers, check_environment, validate_run

    check_environment()
    cfg = load_config(args.config)
    spec = get_scenario(args.scenario)
    sel = check_controllers([args.controller], "--controller")
    if not sel.run:
        raise UsageError(f"--controller: {args.controller!r} is {sel.skipped[args.controller]}")
    out = Path(args.out or f"results/{spec.name}-{args.controller}-s{args.seed}")
    _writable_parent(out)
    plan = validate_run(
        cfg,
        spec,
        duration=args.duration,
        seed=args.seed,
        out=out,
        duration_field="scenario.duration" if args.duration is None else "--duration",
        seed_field="--seed",
        streamed=True,
    )
    return cfg, spec, out, plan


def cmd_run(args: argparse.Namespace) -> int:
    cfg, spec, out, plan = _run_inputs(args)
    if args.check:
        doc = {
            "check": "ok",
            "scenario": spec.name,
            "controller": args.controller,
            "duration_s": plan.duration_s,
            "steps": plan.steps,
            "record_bytes": plan.record.disk_bytes,
            "out": str(out),
        }
        if args.json:
            _emit_json(doc)
        elif not args.quiet:
            print(
                f"ok: {spec.name} with {args.controller}, {plan.duration_s:g} s ({plan.steps} control "
                f"periods), record up to {plan.record.disk_bytes / 1e6:.3g} MB in {out}; "
                "nothing was run (--check)"
            )
        return 0

    from aeromanip import progress as progress_hook
    from aeromanip.controllers.registry import make_controller
    from aeromanip.experiment import run
    from aeromanip.experiment.records import write_atomic
    from aeromanip.metrics import compute_metrics

    t0 = time.perf_counter()
    with progress_hook.listen(_progress_listener(args.quiet or args.json)):
        with progress_hook.step(
            f"setting up {args.controller} (first use derives the model and designs, cached)"
        ):
            cascade = make_controller(args.controller, cfg)
    setup_s = time.perf_counter() - t0
    progress = _progress_printer(args.quiet or args.json)
    with _open_out(out) as tmp:  # the record streams into it; metrics from its chunks
        record = run(
            spec,
            cascade,
            cfg,
            duration=args.duration,
            seed=args.seed,
            progress=progress,
            name=args.controller,
            out=tmp,
        )
        if progress is not None:
            sys.stderr.write("\n")
        metrics = compute_metrics(record, cfg).to_json()
        write_atomic(tmp / "metrics.json", (json.dumps(metrics, indent=2) + "\n").encode())
    m = record.meta
    simulated_s = (m.steps - 1) * m.control_dt_s  # the last sample's time
    if args.json:
        _emit_json(
            {
                "status": m.status,
                "message": m.message,
                "scenario": spec.name,
                "scenario_source": m.scenario_source,
                "controller": args.controller,
                "simulated_s": simulated_s,
                "setup_s": setup_s,
                "simulation_wall_s": m.wall_time_s,
                "real_time_factor": m.real_time_factor,
                "iae": metrics["iae"],
                "control_step_ms": metrics["timing"]["control_step_ms"],
                "out": str(out),
            }
        )
    else:
        print(
            f"{m.status}: {spec.name} with {args.controller}, {simulated_s:.2f} s simulated; "
            f"wrote {out}/record.parquet, meta.json, metrics.json"
        )
        if not args.quiet:
            print(summary_table(metrics, setup_s))
    if m.message:
        print(f"aeromanip: {m.message}", file=sys.stderr)
    if record.status.value == "INTERRUPTED":
        return 130
    return 0 if record.status.ok else 1


# ------------------------------------------------------------------------------------------------
# check
# ------------------------------------------------------------------------------------------------
def _add_check(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="CONFIG|SCENARIO", help="TOML files or registered names")
    p.add_argument(
        "--config", default="paper", help="config the scenarios are checked against (default: paper)"
    )
    p.add_argument("--json", action="store_true", help="print the results as one JSON document")


def cmd_check(args: argparse.Namespace) -> int:
    from aeromanip.config import load_config
    from aeromanip.validation import check_files

    results = check_files(args.files, load_config(args.config))
    if args.json:
        _emit_json({"results": [dataclasses.asdict(r) for r in results]})
    for r in results:
        if r.ok and not args.json:
            print(f"ok: {r.target} ({r.kind} {r.name})")
        elif not r.ok:
            print(f"aeromanip: error: {r.target}: {r.error}", file=sys.stderr)
    return 0 if all(r.ok for r in results) else 2


# ------------------------------------------------------------------------------------------------
# reproduce
# ------------------------------------------------------------------------------------------------
def _controller_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated controller names, got {text!r}")
    return names


def _add_reproduce(p: argparse.ArgumentParser) -> None:
    from aeromanip.reporting.report import PAPER_CONTROLLERS, QUICK_DURATION_S

    p.add_argument("--out", default="results/paper", help="output folder (default: results/paper)")
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_DURATION_S:g} s per run instead of the scenario's (tests)",
    )
    p.add_argument(
        "--controllers",
        type=_controller_list,
        action="extend",
        default=None,
        help=f"comma-separated controllers (default: {','.join(PAPER_CONTROLLERS)}); an unknown name is an "
        "error; a known one not available in this installation is reported and skipped",
    )
    p.add_argument("--config", default="paper", help="config name or TOML path (default: paper)")
    p.add_argument(
        "--scenarios", type=_controller_list, default=None,
        help="comma-separated registered scenario names or scenario TOML files (default: paper-s1,paper-s2)",
    )  # fmt: skip
    p.add_argument("--no-videos", action="store_true", help="skip the videos of the main controllers")
    p.add_argument("--seed", type=int, default=0, help="seed of every run, >= 0 (default: 0)")
    p.add_argument(
        "--duration", type=float, default=None, help="simulated time per run, s (overrides --quick)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="reuse runs whose metrics.json matches (config, scenario digest, controller, duration, seed)",
    )
    p.add_argument(
        "--readme",
        default=None,
        metavar="README",
        help="also rewrite the results block of this README (figures go to docs/figures/ beside it)",
    )
    _add_common(p)


def _reproduce_inputs(args: argparse.Namespace):
    from aeromanip.config import load_config
    from aeromanip.reporting.report import PAPER_CONTROLLERS, PAPER_SCENARIOS, QUICK_DURATION_S
    from aeromanip.scenarios import get_scenario
    from aeromanip.validation import check_controllers, check_environment, validate_run

    check_environment()
    cfg = load_config(args.config)
    sel = check_controllers(args.controllers or PAPER_CONTROLLERS, "--controllers")
    out = Path(args.out)
    _writable_parent(out)
    for name in args.scenarios or PAPER_SCENARIOS:
        spec = get_scenario(name)
        duration = args.duration
        if duration is None and args.quick:
            duration = min(QUICK_DURATION_S, spec.duration)
        validate_run(
            cfg,
            spec,
            duration=duration,
            seed=args.seed,
            out=out,
            duration_field="scenario.duration" if args.duration is None else "--duration",
            seed_field="--seed",
        )
    return sel, out


def cmd_reproduce(args: argparse.Namespace) -> int:
    from aeromanip import progress as progress_hook
    from aeromanip.reporting.report import PAPER_SCENARIOS, ReproduceOptions, reproduce

    sel, out = _reproduce_inputs(args)
    if args.check:
        if args.json:
            _emit_json({"check": "ok", "controllers": list(sel.run), "skipped": sel.skipped, "out": str(out)})
        elif not args.quiet:
            skipped = f"; skipped: {', '.join(sel.skipped)}" if sel.skipped else ""
            print(f"ok: would run {', '.join(sel.run)}{skipped} into {out}; nothing was run (--check)")
        return 0
    videos = not args.no_videos
    if videos and getattr(args, "gl_problem", None):
        print(f"aeromanip reproduce: no videos: {args.gl_problem}", file=sys.stderr)
        videos = False
    opts = ReproduceOptions(
        out=out,
        controllers=tuple(sel.run) + tuple(sel.skipped),
        scenarios=tuple(args.scenarios or PAPER_SCENARIOS),
        videos=videos,
        config=args.config,
        seed=args.seed,
        quick=args.quick,
        duration=args.duration,
        resume=args.resume,
    )
    quiet = args.quiet or args.json
    kwargs: dict[str, Any] = {"log": lambda msg: None} if quiet else {}
    t0 = time.perf_counter()
    with progress_hook.listen(_progress_listener(quiet)), _open_out(out, keep=args.resume) as tmp:
        result = reproduce(dataclasses.replace(opts, out=tmp), progress=_progress_printer(quiet), **kwargs)
    total_s = time.perf_counter() - t0
    report = out / result.report.relative_to(tmp)
    if args.readme:
        from aeromanip.reporting.readme import update_readme

        update_readme(out, Path(args.readme))
    ran = [o for o in result.outcomes if not o.resumed]
    sim_s = sum(_simulation_wall(o.metrics) for o in ran)
    simulated = sum(float(o.metrics.get("duration_s", 0.0)) for o in ran)
    status = "COMPLETE" if result.ok else "INTERRUPTED" if result.interrupted else "INCOMPLETE"
    if args.json:
        _emit_json(
            {
                "status": status,
                "runs": len(result.outcomes),
                "reused": len(result.outcomes) - len(ran),
                "not_available": dict(result.unavailable),
                "failed": dict(result.failed),
                "total_s": total_s,
                "simulation_wall_s": sim_s,
                "setup_and_reporting_s": total_s - sim_s,
                "simulated_s": simulated,
                "report": str(report),
            }
        )
    else:
        print(
            f"{status}: {len(result.outcomes)} runs"
            + (f", not available: {', '.join(result.unavailable)}" if result.unavailable else "")
            + (f", failed: {', '.join(result.failed)}" if result.failed else "")
            + f"; wrote {report}"
        )
        if not args.quiet:
            rtf = simulated / sim_s if sim_s > 0 else float("nan")
            print(
                f"  {total_s:.1f} s in all: setup and reporting {total_s - sim_s:.1f} s (model, designs: "
                f"cached after first use; figures), simulation {sim_s:.1f} s for {simulated:.1f} s "
                f"simulated (real-time factor {rtf:.1f})"
            )
    if result.interrupted:
        print("aeromanip: interrupted (rerun with --resume to continue)", file=sys.stderr)
        return 130
    return 0 if result.ok else 1


def _simulation_wall(metrics: Mapping[str, Any]) -> float:
    """Wall time of a run's closed loop, s, from its metrics (simulated time / real-time factor)."""
    rtf = metrics.get("timing", {}).get("real_time_factor") or 0.0
    return float(metrics.get("duration_s", 0.0)) / rtf if rtf > 0 else 0.0


# ------------------------------------------------------------------------------------------------
# plot, render (seeing runs)
# ------------------------------------------------------------------------------------------------
def _load_runs(dirs: Sequence[str]) -> list:
    from aeromanip.experiment import load_record

    runs = []
    for d in dirs:
        has_record = any((Path(d) / name).is_file() for name in ("record.parquet", "record.npz"))
        if not has_record or not (Path(d) / "meta.json").is_file():
            raise UsageError(
                f"RUN_DIR {d!r} has no record (record.parquet or record.npz) and meta.json "
                "(write one with `aeromanip run`)"
            )
        runs.append(load_record(d))
    return runs


def _add_plot(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="folders written by `aeromanip run`")
    p.add_argument("--out", default=None, help="figure folder (default: RUN_DIR/figures of the first run)")
    p.add_argument(
        "--format", dest="formats", type=_controller_list, default=["png"],
        help="comma-separated figure formats: png, svg, pdf (default: png)",
    )  # fmt: skip


def cmd_plot(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from aeromanip.reporting.colors import CYCLE_COLORS, controller_style, is_main
    from aeromanip.reporting.figures import FIGURE_FORMATS, run_labels, write_figures

    bad = [f for f in args.formats if f not in FIGURE_FORMATS]
    if bad:
        raise UsageError(f"--format: unknown format {bad[0]!r}; expected some of {', '.join(FIGURE_FORMATS)}")
    runs = _load_runs(args.run_dirs)
    labels = run_labels(runs)
    styles, owner = {}, {}
    for i, (label, rec) in enumerate(zip(labels, runs)):
        st = controller_style(rec.meta.controller)
        repeat = label != rec.meta.controller  # the same controller twice: its own colour per run
        styles[label] = replace(st, color=CYCLE_COLORS[i % len(CYCLE_COLORS)]) if repeat else st
        owner[label] = rec.meta.controller
    out = Path(args.out or Path(args.run_dirs[0]) / "figures")
    _check_writable(out)
    scenarios = sorted({r.meta.scenario for r in runs})
    name = scenarios[0] if len(scenarios) == 1 else " / ".join(scenarios)
    written = write_figures(
        dict(zip(labels, runs)), name, out, tuple(args.formats), styles, lambda lb: is_main(owner[lb])
    )
    files = [p for _, ps in written for p in ps]
    print(f"wrote {len(files)} figures of {len(runs)} runs ({', '.join(labels)}) to {out}")
    return 0


def _add_render(p: argparse.ArgumentParser) -> None:
    from aeromanip.plant.mjcf import CAMERAS

    p.add_argument("run_dir", metavar="RUN_DIR", help="folder written by `aeromanip run`")
    p.add_argument("--out", default=None, help="video file, .mp4 or .webm (default: RUN_DIR/run.mp4)")
    p.add_argument(
        "--camera", default="chase", help=f"one of {', '.join((*CAMERAS, 'scene'))} (default: chase)"
    )
    p.add_argument("--speed", type=float, default=1.0, help="simulated s per video s (default: 1.0)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default: 30)")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels (default: 640x480)")
    p.add_argument("--shadows", action="store_true", help="MuJoCo's shadows and reflections (slower)")


def _early_gl(argv: Sequence[str] | None) -> str | None:
    """Choose MuJoCo's headless backend before anything imports mujoco (commands that render only).

    Returns the reason when none works (None otherwise); the command reports it where it needs one.
    """
    words = list(sys.argv[1:] if argv is None else argv)
    if not words or words[0] not in ("render", "reproduce") or "--no-videos" in words:
        return None
    from aeromanip.gl import GLBackendUnavailable, choose_gl_backend

    try:
        choose_gl_backend()
    except GLBackendUnavailable as exc:
        return str(exc)
    return None


def cmd_render(args: argparse.Namespace) -> int:
    if getattr(args, "gl_problem", None):
        raise UsageError(args.gl_problem)
    backend = os.environ.get("MUJOCO_GL", "")
    from aeromanip.plant import RenderingUnavailable
    from aeromanip.reporting.video import VideoOptions, progress_bar, render_video

    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size: expected WIDTHxHEIGHT such as 640x480, got {args.size!r}") from None
    opts = VideoOptions(width, height, args.fps, args.speed, args.camera, args.shadows, args.shadows)
    (record,) = _load_runs([args.run_dir])
    out = Path(args.out or Path(args.run_dir) / "run.mp4")
    _check_writable(out.parent)
    try:
        res = render_video(record, out, opts, progress_bar())
    except RenderingUnavailable as exc:
        raise UsageError(str(exc)) from None
    print(
        f"wrote {res.path}: {res.frames} frames, {res.duration_s:.2f} s at {opts.fps:g} fps, "
        f"{res.width}x{res.height}, camera {opts.camera}, rendered in {res.wall_s:.1f} s "
        f"(MUJOCO_GL={backend})"
    )
    return 0


# ------------------------------------------------------------------------------------------------
# campaign
# ------------------------------------------------------------------------------------------------
def _add_campaign(p: argparse.ArgumentParser) -> None:
    p.add_argument("campaign", help="campaign TOML file (see docs/campaigns.md)")
    p.add_argument(
        "--out", required=True, help="output folder (runs/, results.parquet, results.csv, report.md)"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, default=None, help="LocalCluster worker processes (default: cores)"
    )
    where.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:port)"
    )
    p.add_argument("--resume", action="store_true", help="skip the runs the output folder already holds")
    p.add_argument(
        "--only", action="append", default=[], metavar="RUN_ID", help="rerun one run here (repeatable)"
    )
    p.add_argument("--dry-run", action="store_true", help="print the number of runs and a wall-time estimate")


def cmd_campaign(args: argparse.Namespace) -> int:
    from aeromanip.campaigns import CampaignOptions, run_campaign

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: expected a positive integer, got {args.workers}")
    out = Path(args.out)
    if not args.dry_run:
        _check_writable(out)
    opts = CampaignOptions(
        campaign=Path(args.campaign),
        out=out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        only=tuple(args.only),
        dry_run=args.dry_run,
    )
    r = run_campaign(opts)
    if args.dry_run:
        return 0
    print(
        f"{r.total} runs: {r.ran} run now, {r.skipped} already done, {r.refused} refused, "
        f"{r.failed} not COMPLETE, {r.not_run} left for --resume; {r.wall_s:.1f} s; "
        f"wrote {r.table}, {r.report}"
    )
    return 0 if r.not_run == 0 else 1


# ------------------------------------------------------------------------------------------------
# listings
# ------------------------------------------------------------------------------------------------
def cmd_scenarios(args: argparse.Namespace) -> int:
    from aeromanip.scenarios import get_scenario, scenario_names

    for name in scenario_names():
        s = get_scenario(name)
        print(f"{s.name:<12} v{s.version}  {s.duration:5.1f} s  {s.description}")
    return 0


def cmd_controllers(args: argparse.Namespace) -> int:
    from aeromanip.controllers.registry import entries

    for e in entries():
        reason = e.unavailable()
        print(f"{e.name:<16} {e.description}" + (f" [unavailable: {reason}]" if reason else ""))
    return 0


# ------------------------------------------------------------------------------------------------
# tune
# ------------------------------------------------------------------------------------------------
def _add_tune(p: argparse.ArgumentParser) -> None:
    p.add_argument("controller", help="the controller to tune (one with a tuning grid)")
    p.add_argument("--config", default="paper", help="config name or TOML path (default: paper)")
    p.add_argument("--scenario", default="tune", help="the tuning scenario (default: tune)")
    p.add_argument("--duration", type=float, default=None, help="simulated time per run, s")
    p.add_argument("--json", action="store_true", help="print every trial as JSON instead of a table")


def cmd_tune(args: argparse.Namespace) -> int:
    from aeromanip.tuning import tunable, tune

    if args.controller not in tunable():
        raise UsageError(
            f"controller {args.controller!r} has no tuning grid; tunable: {', '.join(tunable())}"
        )
    quiet = args.json or not sys.stderr.isatty()
    result = tune(
        args.controller,
        args.config,
        args.scenario,
        duration=args.duration,
        log=None if quiet else lambda line: print(line, file=sys.stderr),
    )
    if args.json:
        trials = [
            {"stage": t.stage, "settings": dict(t.settings), "status": t.status, "cost": t.cost, "iae": t.iae}
            for t in result.trials
        ]
        print(json.dumps({"controller": result.controller, "best": dict(result.best), "trials": trials}))
        return 0
    stages = sorted({t.stage for t in result.trials})
    best = [
        t
        for s in stages
        for t in sorted((t for t in result.trials if t.stage == s), key=lambda t: t.cost)[:5]
    ]
    for t in best:
        shown = ", ".join(f"{k.rsplit('.', 1)[1]}={v}" for k, v in t.settings.items())
        print(f"stage {t.stage + 1}  J = {t.cost:9.4f}  {t.status:<10} {shown}")
    print(result.toml())
    return 0


#: name -> (help, add-arguments function, command function).
COMMANDS: dict[
    str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]
] = {
    "run": ("run one scenario with one controller", _add_run, cmd_run),
    "check": ("validate config and scenario files without running anything", _add_check, cmd_check),
    "scenarios": ("list the registered scenarios", lambda p: None, cmd_scenarios),
    "controllers": ("list the registered controllers", lambda p: None, cmd_controllers),
    "reproduce": ("run the paper's simulation study and write its report", _add_reproduce, cmd_reproduce),
    "tune": (
        "choose a controller's free gains on the tuning scenario (the tuning rule)",
        _add_tune,
        cmd_tune,
    ),
    "plot": ("draw the figures of one or several runs, overlaid", _add_plot, cmd_plot),
    "render": ("replay a run's record as a video of the UAM", _add_render, cmd_render),
    "campaign": (
        "run a robustness campaign on Dask and write its table and report",
        _add_campaign,
        cmd_campaign,
    ),
}


def build_parser() -> argparse.ArgumentParser:
    from aeromanip import __version__

    parser = _Parser(prog="aeromanip", description="Aerial manipulator simulation and control.")
    parser.add_argument("--version", action="version", version=f"aeromanip {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (help_, add, fn) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        add(p)
        p.set_defaults(func=fn)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    text = " ".join(str(message).split())
    print(f"aeromanip: warning: {text}", file=sys.stderr if file is None else file, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``aeromanip`` command (see the module docstring).

    Parameters
    ----------
    argv : sequence of str or None, optional
        Arguments after the program name; None reads ``sys.argv``.

    Returns
    -------
    int
        The exit code: 0 success, 1 a run that did not complete, 2 bad input (a one-line error on
        stderr), 130 interrupted.
    """
    gl_problem = _early_gl(argv)  # before the imports below: they load mujoco
    from aeromanip.controllers.registry import UnknownController
    from aeromanip.experiment.runner import catch_stop_signals
    from aeromanip.scenarios import UnknownScenario

    restore_signals = catch_stop_signals()  # SIGTERM, SIGHUP: as Ctrl-C, whatever the command is doing
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            args = build_parser().parse_args(argv)
            args.gl_problem = gl_problem
            return int(args.func(args))
    except (UsageError, ConfigError, UnknownScenario, UnknownController) as exc:
        print(f"aeromanip: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aeromanip: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `aeromanip scenarios | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        restore_signals()


if __name__ == "__main__":
    sys.exit(main())
