"""The compute/accuracy frontier: controller step time against task error, the NMPC against the cascades.

``nmpc`` runs at every horizon of :data:`HORIZONS` and iteration budget of :data:`ITERATIONS`, the cascades
of :data:`CASCADES` once each, all on the same scenario window and all with ``sim.compute_delay =
"measured"`` (each command acts only after its own solve time, so a slower controller pays for it in
tracking). Each run gives one point: the median controller step (``time.step``, ms) with its 99th
percentile, against the task error (sum of the IAE of x, y, z in m·s and of every joint in rad·s).

:func:`run_frontier` runs them, :func:`draw` writes the figure, :func:`where_lpv_mpc_sits` is the sentence
computed from the points, and :func:`study_section` is what ``aeromanip reproduce`` adds to its report.
"""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aeromanip.experiment.records import write_atomic
from aeromanip.params import Config

__all__ = [
    "HORIZONS",
    "ITERATIONS",
    "CASCADES",
    "SCENARIO",
    "WINDOW_S",
    "FIGURE",
    "FrontierPoint",
    "Frontier",
    "task_error",
    "run_frontier",
    "draw",
    "where_lpv_mpc_sits",
    "study_section",
]

#: nmpc horizons N (nodes) on the frontier.
HORIZONS = (10, 20, 40)
#: nmpc Box-FDDP iterations per step on the frontier.
ITERATIONS = (1, 2, 3)
#: The cascades drawn as single points.
CASCADES = ("lpv-mpc", "ertf", "geometric")
#: The scenario of every run.
SCENARIO = "paper-s1"
#: Simulated time of each run, s: the first 20 s of the scenario (two joint steps and half the circle), so
#: the twelve runs stay under about a minute on a 2-core machine.
WINDOW_S = 20.0
#: File name of the figure (under the report's figures/ folder).
FIGURE = "nmpc-frontier.png"


@dataclass(frozen=True)
class FrontierPoint:
    """One run on the frontier.

    Attributes
    ----------
    controller : str
        Registered controller name.
    horizon : int or None
        nmpc's horizon N (None for a cascade).
    iterations : int or None
        nmpc's iterations per step (None for a cascade).
    step_median_ms : float
        Median controller step, ms.
    step_p99_ms : float
        99th percentile of the controller step, ms.
    task_error : float
        Sum of the IAE of x, y, z (m·s) and of the joints (rad·s).
    status : str
        The run's exit status (``COMPLETE`` or why it stopped; an incomplete run's integral is shorter).
    """

    controller: str
    horizon: int | None
    iterations: int | None
    step_median_ms: float
    step_p99_ms: float
    task_error: float
    status: str

    @property
    def complete(self) -> bool:
        """Whether the run simulated the whole window."""
        return self.status == "COMPLETE"

    @property
    def label(self) -> str:
        """``nmpc N=20 x1`` or the cascade's name."""
        if self.horizon is None:
            return self.controller
        return f"{self.controller} N={self.horizon} x{self.iterations}"


@dataclass(frozen=True)
class Frontier:
    """The frontier's runs.

    Attributes
    ----------
    scenario : str
        Scenario name.
    window_s : float
        Simulated time of each run, s.
    points : tuple of FrontierPoint
        nmpc's points (horizon-major), then the cascades'.
    """

    scenario: str
    window_s: float
    points: tuple[FrontierPoint, ...]

    def to_json(self) -> dict[str, object]:
        """The frontier as a JSON-ready document."""
        return {
            "scenario": self.scenario,
            "window_s": self.window_s,
            "compute_delay": "measured",
            "points": [dataclasses.asdict(p) for p in self.points],
        }


def task_error(iae: Mapping[str, float | None]) -> float:
    """Sum of the IAE of the position (x, y, z; m·s) and of every joint (q1, q2, ...; rad·s).

    Parameters
    ----------
    iae : mapping of str to float or None
        Per-state IAE (``Metrics.iae``).

    Returns
    -------
    float
        The task error; entries that are None are not part of it.
    """
    return float(
        sum(
            v
            for k, v in iae.items()
            if v is not None and (k in ("x", "y", "z") or (k[:1] == "q" and k[1:].isdigit()))
        )
    )


def _point(rec, cfg: Config, controller: str, horizon: int | None, iterations: int | None) -> FrontierPoint:
    from aeromanip.metrics import compute_metrics

    steps = np.asarray(rec["time.step"], dtype=float)
    steps = steps[np.isfinite(steps)] * 1e3
    med, p99 = (float(np.median(steps)), float(np.percentile(steps, 99))) if steps.size else (np.nan, np.nan)
    return FrontierPoint(
        controller=controller,
        horizon=horizon,
        iterations=iterations,
        step_median_ms=round(med, 4),
        step_p99_ms=round(p99, 4),
        task_error=round(task_error(compute_metrics(rec, cfg).iae), 4),
        status=str(rec.meta.status),
    )


def run_frontier(
    cfg: Config,
    *,
    scenario: str = SCENARIO,
    window_s: float = WINDOW_S,
    horizons: Sequence[int] = HORIZONS,
    iterations: Sequence[int] = ITERATIONS,
    cascades: Sequence[str] = CASCADES,
    log: Callable[[str], None] = lambda s: None,
) -> Frontier:
    """Run every point of the frontier (module docstring), seed 0.

    Parameters
    ----------
    cfg : Config
        The configuration; its ``sim.compute_delay`` is replaced by ``"measured"`` and nmpc's horizon and
        iterations by each point's.
    scenario : str, default SCENARIO
        Scenario of every run.
    window_s : float, default WINDOW_S
        Simulated time of each run, s.
    horizons : sequence of int
        nmpc's horizons N.
    iterations : sequence of int
        nmpc's iterations per step.
    cascades : sequence of str
        Cascades drawn as single points.
    log : callable, optional
        Called with one line per point.

    Returns
    -------
    Frontier
        The points.

    Raises
    ------
    ImportError
        The ``nmpc`` extra is not installed.
    """
    from aeromanip.controllers.registry import make_controller
    from aeromanip.experiment import run

    base = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, compute_delay="measured"))
    points = []
    for n in horizons:
        for it in iterations:
            table = dict(base.controller.nmpc) | {"horizon": int(n), "iterations": int(it)}
            c = dataclasses.replace(base, controller=dataclasses.replace(base.controller, nmpc=table))
            rec = run(scenario, make_controller("nmpc", c), c, duration=window_s, seed=0)
            points.append(_point(rec, c, "nmpc", int(n), int(it)))
            log(_describe(points[-1]))
    for name in cascades:
        rec = run(scenario, make_controller(name, base), base, duration=window_s, seed=0)
        points.append(_point(rec, base, name, None, None))
        log(_describe(points[-1]))
    return Frontier(scenario=scenario, window_s=float(window_s), points=tuple(points))


def _describe(p: FrontierPoint) -> str:
    return (
        f"frontier: {p.label}: step {p.step_median_ms:.3g} ms (p99 {p.step_p99_ms:.3g}), "
        f"task error {p.task_error:.3g}, {p.status}"
    )


def where_lpv_mpc_sits(frontier: Frontier) -> str:
    """One sentence, from the points, on where ``lpv-mpc`` sits against nmpc's points.

    A point dominates another when its median step is shorter and its task error smaller; only runs that
    completed the window are compared.

    Parameters
    ----------
    frontier : Frontier
        The runs.

    Returns
    -------
    str
        The sentence (it says so where lpv-mpc or every nmpc run is missing or incomplete).
    """
    lpv = next((p for p in frontier.points if p.controller == "lpv-mpc"), None)
    nmpc = [p for p in frontier.points if p.controller == "nmpc" and p.complete]
    if lpv is None or not lpv.complete:
        return "lpv-mpc has no completed run on the frontier, so its place on it is not known."
    if not nmpc:
        return "No nmpc run completed the window, so there is no frontier to place lpv-mpc on."
    cheaper = [p for p in nmpc if p.step_median_ms < lpv.step_median_ms]
    better = [p for p in nmpc if p.task_error < lpv.task_error]
    dominating = [p for p in cheaper if p in better]
    head = (
        f"lpv-mpc steps in {lpv.step_median_ms:.2f} ms (median) with task error {lpv.task_error:.3g}; "
        f"of the {len(nmpc)} completed nmpc runs, {len(cheaper)} {_verb(len(cheaper), 'step')} faster and "
        f"{len(better)} {_verb(len(better), 'track')} better"
    )
    if dominating:
        best = min(dominating, key=lambda p: p.task_error)
        return (
            f"{head}, and {len(dominating)} {_verb(len(dominating), 'do')} both (e.g. {best.label}: "
            f"{best.step_median_ms:.2f} ms, task error {best.task_error:.3g}), so lpv-mpc lies behind the "
            "NMPC's frontier."
        )
    if better:
        cheapest = min(better, key=lambda p: p.step_median_ms)
        return (
            f"{head}; none does both, so lpv-mpc is on the frontier, at its cheap end: the cheapest nmpc run "
            f"that tracks better ({cheapest.label}) takes "
            f"{cheapest.step_median_ms / lpv.step_median_ms:.1f}x its step time."
        )
    return f"{head}; no nmpc run tracks better, so lpv-mpc is on the frontier."


def _verb(count: int, verb: str) -> str:
    """``verb`` agreeing with ``count`` runs ("1 steps", "2 step"; "1 does", "2 do")."""
    if count != 1:
        return verb
    return verb + ("es" if verb == "do" else "s")


def draw(frontier: Frontier, path: Path) -> Path:
    """Draw the frontier (step time, log scale, against task error) to a PNG, written atomically.

    Parameters
    ----------
    frontier : Frontier
        The runs.
    path : Path
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    markers = {n: m for n, m in zip(sorted({p.horizon for p in frontier.points if p.horizon}), "os^Dv")}
    for horizon, mk in markers.items():
        pts = [p for p in frontier.points if p.controller == "nmpc" and p.horizon == horizon]
        x = np.array([p.step_median_ms for p in pts])
        err = np.array([[0.0] * len(pts), [p.step_p99_ms - p.step_median_ms for p in pts]])
        ax.errorbar(
            x, [p.task_error for p in pts], xerr=err, marker=mk, capsize=3, label=f"nmpc N = {horizon}"
        )
        for p in pts:
            if not p.complete:  # its integral covers less time: not comparable
                ax.plot([p.step_median_ms], [p.task_error], marker="x", color="k", markersize=10)
            ax.annotate(
                f"{p.iterations} it",
                (p.step_median_ms, p.task_error),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
    for p in frontier.points:
        if p.controller != "nmpc":
            ax.errorbar(
                [p.step_median_ms],
                [p.task_error],
                xerr=[[0.0], [p.step_p99_ms - p.step_median_ms]],
                marker="*",
                markersize=12,
                capsize=3,
                linestyle="",
                label=p.controller,
            )
    ax.set_xscale("log")
    ax.set_xlabel("controller step, ms (median; bar to the 99th percentile)")
    ax.set_ylabel("task error: IAE x + y + z (m s) + joints (rad s)")
    ax.set_title(f"{frontier.scenario}, first {frontier.window_s:g} s, compute delay = measured solve time")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, buf.getvalue())
    return path


def _table(frontier: Frontier) -> list[str]:
    rows = [
        "| run | step median (ms) | step p99 (ms) | task error | status |",
        "| --- | ---: | ---: | ---: | --- |",
    ]
    for p in frontier.points:
        rows.append(
            f"| {p.label} | {p.step_median_ms:.3f} | {p.step_p99_ms:.3f} | {p.task_error:.3f} | {p.status} |"
        )
    return rows


def study_section(
    cfg: Config,
    controllers: Sequence[str],
    unavailable: Mapping[str, str],
    out: Path,
    *,
    window_s: float = WINDOW_S,
    log: Callable[[str], None] = lambda s: None,
) -> tuple[str, list[Path]]:
    """The report's frontier section: runs and figure where the study includes ``nmpc``, else nothing.

    Parameters
    ----------
    cfg : Config
        The study's configuration.
    controllers : sequence of str
        The controllers the study ran.
    unavailable : mapping of str to str
        Controllers the study skipped as not installed -> why.
    out : Path
        The study's folder: the figure goes to ``out/figures/`` (:data:`FIGURE`), the points to
        ``out/frontier.json``.
    window_s : float, default WINDOW_S
        Simulated time of each run, s.
    log : callable, optional
        Called with one line per point.

    Returns
    -------
    markdown : str
        The section (empty where the study did not ask for nmpc; a note where nmpc is not installed).
    files : list of Path
        The files written (the figure), empty without a frontier.
    """
    if "nmpc" in unavailable:
        return (
            "\n## Compute against accuracy\n\nThe compute/accuracy frontier is not drawn: nmpc is "
            f"{unavailable['nmpc']}.\n",
            [],
        )
    if "nmpc" not in controllers:
        return "", []
    frontier = run_frontier(
        cfg, window_s=window_s, horizons=HORIZONS, iterations=ITERATIONS, cascades=CASCADES, log=log
    )
    fig = draw(frontier, out / "figures" / FIGURE)
    write_atomic(out / "frontier.json", (json.dumps(frontier.to_json(), indent=2) + "\n").encode())
    n_grid = f"N {'/'.join(map(str, HORIZONS))} x {'/'.join(map(str, ITERATIONS))} iterations"
    lines = [
        "",
        "## Compute against accuracy",
        "",
        f"![controller step time against task error](figures/{FIGURE})",
        "",
        f"`nmpc` at {n_grid} and the cascades on the first {frontier.window_s:g} s of {frontier.scenario} "
        "(a shorter window than the study's, to keep these runs short), each with `sim.compute_delay = "
        '"measured"`: every command acts only after its own solve time. Step time is the median controller '
        "call, the bar reaching its 99th percentile; task error is the sum of the IAE of x, y, z (m·s) and "
        "of the joints (rad·s); a cross marks a run that did not complete the window. Points: "
        "`frontier.json`.",
        "",
        where_lpv_mpc_sits(frontier),
        "",
        *_table(frontier),
        "",
    ]
    return "\n".join(lines), [fig]
