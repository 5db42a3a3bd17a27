"""Command line: ``aeromanip run | scenarios | controllers | reproduce | campaign``.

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
    from aeromanip.reporting.report import PAPER_CONTROLLERS, ReproduceOptions, reproduce

    if args.duration is not None and not args.duration > 0.0:
        raise UsageError(f"--duration: expected a positive number of seconds, got {args.duration}")
    out = Path(args.out)
    _check_writable(out)
    opts = ReproduceOptions(
        out=out,
        controllers=tuple(args.controllers or PAPER_CONTROLLERS),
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
    "campaign": (
        "run a robustness campaign on Dask and write its table and report",
        _add_campaign,
        cmd_campaign,
    ),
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
    from aeromanip.controllers.registry import UnknownController
    from aeromanip.scenarios import UnknownScenario

    try:
        args = build_parser().parse_args(argv)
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
