"""Command line: ``aeromanip run | scenarios | controllers | reproduce | plot | render``.

Exit codes: 0 success; 1 a run that did not complete (DIVERGED, NAN, ...; its record is still written);
2 bad input (unknown scenario or controller, bad configuration, unwritable output folder), reported as one
line on stderr. Each subcommand is a function ``cmd_<name>(args) -> int`` registered in :data:`COMMANDS`
with a function that adds its arguments; adding a subcommand means adding both.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from aeromanip.params import ConfigError

__all__ = ["main", "UsageError", "COMMANDS"]


class UsageError(Exception):
    """Bad input: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse prints usage + message; we want one line
        raise UsageError(message)


# ------------------------------------------------------------------------------------------------
# run
# ------------------------------------------------------------------------------------------------
def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="registered scenario name or path to a scenario TOML file")
    p.add_argument(
        "--controller", required=True, help="registered controller name (see `aeromanip controllers`)"
    )
    p.add_argument("--config", default="paper", help="config name or TOML path (default: paper)")
    p.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the scenario's)")
    p.add_argument("--seed", type=int, default=0, help="seed of sensor noise and gusts (default: 0)")
    p.add_argument(
        "--out", default=None, help="output folder (default: results/<scenario>-<controller>-s<seed>)"
    )


def _check_writable(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise UsageError(f"output folder {str(out)!r} is not writable ({exc.strerror or exc})") from None


def _progress_printer() -> Callable[[float, float], None] | None:
    if not sys.stderr.isatty():
        return None

    def show(t: float, duration: float) -> None:
        width = 30
        done = int(width * min(t / duration, 1.0))
        sys.stderr.write(f"\r  [{'#' * done}{'.' * (width - done)}] t = {t:6.2f} / {duration:.2f} s")
        sys.stderr.flush()

    return show


def cmd_run(args: argparse.Namespace) -> int:
    from aeromanip.config import load_config
    from aeromanip.controllers.registry import controller_names, make_controller
    from aeromanip.experiment import run, save_record
    from aeromanip.experiment.records import write_atomic
    from aeromanip.metrics import compute_metrics
    from aeromanip.scenarios import get_scenario

    cfg = load_config(args.config)
    spec = get_scenario(args.scenario)
    spec.check_arm(cfg.uam.n_joints)
    if args.controller not in controller_names():
        raise UsageError(
            f"unknown controller {args.controller!r}; registered: {', '.join(controller_names())}"
        )
    if args.duration is not None and not args.duration > 0.0:
        raise UsageError(f"--duration: expected a positive number of seconds, got {args.duration}")
    out = Path(args.out or f"results/{spec.name}-{args.controller}-s{args.seed}")
    _check_writable(out)
    cascade = make_controller(args.controller, cfg)
    progress = _progress_printer()
    record = run(
        spec, cascade, cfg, duration=args.duration, seed=args.seed, progress=progress, name=args.controller
    )
    if progress is not None:
        sys.stderr.write("\n")
    save_record(record, out)
    metrics = compute_metrics(record, cfg).to_json()
    write_atomic(out / "metrics.json", (json.dumps(metrics, indent=2) + "\n").encode())
    m = record.meta
    print(
        f"{m.status}: {spec.name} with {args.controller}, {record.t[-1]:.2f} s simulated, "
        f"real-time factor {m.real_time_factor:.1f}; wrote {out}/record.npz, meta.json, metrics.json"
    )
    if m.message:
        print(m.message, file=sys.stderr)
    return 0 if record.status.ok else 1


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
        help=f"comma-separated controllers (default: {','.join(PAPER_CONTROLLERS)}); "
        "one the project has not registered yet is reported as not available and skipped",
    )
    p.add_argument("--config", default="paper", help="config name or TOML path (default: paper)")
    p.add_argument(
        "--scenarios", type=_controller_list, default=None,
        help="comma-separated registered scenario names or scenario TOML files (default: paper-s1,paper-s2)",
    )  # fmt: skip
    p.add_argument("--no-videos", action="store_true", help="skip the videos of the main controllers")
    p.add_argument("--seed", type=int, default=0, help="seed of every run (default: 0)")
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


def cmd_reproduce(args: argparse.Namespace) -> int:
    from aeromanip.reporting.report import PAPER_CONTROLLERS, PAPER_SCENARIOS, ReproduceOptions, reproduce

    if args.duration is not None and not args.duration > 0.0:
        raise UsageError(f"--duration: expected a positive number of seconds, got {args.duration}")
    out = Path(args.out)
    _check_writable(out)
    videos = not args.no_videos
    if videos and getattr(args, "gl_problem", None):
        print(f"aeromanip reproduce: no videos: {args.gl_problem}", file=sys.stderr)
        videos = False
    opts = ReproduceOptions(
        out=out,
        controllers=tuple(args.controllers or PAPER_CONTROLLERS),
        scenarios=tuple(args.scenarios or PAPER_SCENARIOS),
        videos=videos,
        config=args.config,
        seed=args.seed,
        quick=args.quick,
        duration=args.duration,
        resume=args.resume,
    )
    result = reproduce(opts, progress=_progress_printer())
    if args.readme:
        from aeromanip.reporting.readme import update_readme

        update_readme(out, Path(args.readme))
    print(
        f"{'COMPLETE' if result.ok else 'INCOMPLETE'}: {len(result.outcomes)} runs"
        + (f", not available: {', '.join(result.unavailable)}" if result.unavailable else "")
        + (f", failed: {', '.join(result.failed)}" if result.failed else "")
        + f"; wrote {result.report}"
    )
    if result.interrupted:
        print("aeromanip: interrupted (rerun with --resume to continue)", file=sys.stderr)
        return 130
    return 0 if result.ok else 1


# ------------------------------------------------------------------------------------------------
# plot, render (seeing runs)
# ------------------------------------------------------------------------------------------------
def _load_runs(dirs: Sequence[str]) -> list:
    from aeromanip.experiment import load_record

    runs = []
    for d in dirs:
        if not (Path(d) / "record.npz").is_file() or not (Path(d) / "meta.json").is_file():
            raise UsageError(
                f"RUN_DIR {d!r} has no record.npz and meta.json (write one with `aeromanip run`)"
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
        print(f"{e.name:<16} {e.description}")
    return 0


#: name -> (help, add-arguments function, command function).
COMMANDS: dict[
    str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]
] = {
    "run": ("run one scenario with one controller", _add_run, cmd_run),
    "scenarios": ("list the registered scenarios", lambda p: None, cmd_scenarios),
    "controllers": ("list the registered controllers", lambda p: None, cmd_controllers),
    "reproduce": ("run the paper's simulation study and write its report", _add_reproduce, cmd_reproduce),
    "plot": ("draw the figures of one or several runs, overlaid", _add_plot, cmd_plot),
    "render": ("replay a run's record as a video of the UAM", _add_render, cmd_render),
}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="aeromanip", description="Aerial manipulator simulation and control.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (help_, add, fn) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        add(p)
        p.set_defaults(func=fn)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (see the module docstring)."""
    gl_problem = _early_gl(argv)  # before the imports below: they load mujoco
    from aeromanip.controllers.registry import UnknownController
    from aeromanip.scenarios import UnknownScenario

    try:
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


if __name__ == "__main__":
    sys.exit(main())
