"""The tuning rule: how every cascade's free feedback gains are chosen, on a scenario that is not evaluated.

The rule, the same for every controller:

1. Run the controller on the tuning scenario (``tune``: a figure eight, not the evaluation scenarios'
   circle, with a slow height oscillation, and joint steps of another amplitude, period and sign pattern
   than any evaluation scenario) for each candidate of its grid (:data:`GRIDS`), with the configuration's
   other settings unchanged, seed 0.
2. Score each run by its task cost J: the sum of the task IAE, x, y, z (m·s), ψ (rad·s) and every joint
   (rad·s), in SI units as they are. Roll and pitch, which are errors against each cascade's own target,
   are not part of it. A run that does not complete scores +∞.
3. Take the candidate of least J. A grid with several stages tunes stage by stage: each stage's grid is
   run with the best values of the stages before it.

Design settings (Table II weights, the tube designs' envelope, the ancillary weights) are documented
design choices, not tuned here. The chosen values go into ``configs/paper.toml`` with a comment naming
the command that chose them (``aeromanip tune NAME``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from aeromanip.config import load_config
from aeromanip.experiment import run
from aeromanip.metrics import compute_metrics
from aeromanip.metrics.tracking import task_cost, task_terms

__all__ = ["GRIDS", "TUNING_SCENARIO", "Trial", "TuningResult", "tune", "tunable"]

#: The scenario every cascade is tuned on.
TUNING_SCENARIO = "tune"

Stage = Sequence[Mapping[str, Any]]


def _grid(**axes: Sequence[Any]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, as {dotted setting: value}."""
    names = list(axes)
    return [dict(zip(names, values, strict=True)) for values in itertools.product(*axes.values())]


def _critically_damped(path: str, poles: Sequence[float]) -> list[dict[str, Any]]:
    """PD gains (kp = ω², kd = 2ω) for each pole ω (1/s) of a critically damped joint."""
    return [{f"{path}.arm_kp": w * w, f"{path}.arm_kd": 2.0 * w} for w in poles]


_GAINS = (4.0, 6.0, 8.0, 10.0, 12.0, 15.0)

#: Each controller's free gains: stages of candidates (dotted paths of ``[controller]`` settings).
GRIDS: dict[str, tuple[Stage, ...]] = {
    "lpv-mpc": (_grid(**{"controller.attitude_gain": _GAINS}),),
    "ertf": (
        _grid(
            **{
                "controller.ertf.attitude_gain": _GAINS,
                "controller.ertf.accelerations": ("measured", "quasi-static"),
                "controller.ertf.terminal": (True, False),
            }
        ),
    ),
    "geometric": (
        _grid(
            **{
                "controller.geometric.attitude_gain": (4.0, 6.0, 8.0, 10.0),
                "controller.geometric.k_R": (10.0, 20.0, 40.0),
                "controller.geometric.k_omega": (8.0, 12.0, 16.0),
                "controller.geometric.accelerations": ("measured", "quasi-static"),
            }
        ),
        _critically_damped("controller.geometric", (5.0, 8.0, 10.0, 12.0)),
    ),
    # The whole-body NMPC's free weights (its horizon, node spacing and iteration budget are settings of
    # the compute/accuracy trade-off, not tuned here); nmpc-converged shares them. First the joints' weight
    # against their torque's (what sets how hard the one-iteration plan swings the arm) and the tilt
    # weight, then the position against the terminal factor, then the rate weights.
    "nmpc": (
        _grid(
            **{
                "controller.nmpc.w_q": (200.0, 600.0, 1000.0),
                "controller.nmpc.w_tau_arm": (0.1, 0.3, 1.0),
                "controller.nmpc.w_rot": ([1.0, 1.0, 20.0], [3.0, 3.0, 20.0]),
            }
        ),
        _grid(
            **{
                "controller.nmpc.w_pos": (60.0, 150.0, 300.0),
                "controller.nmpc.terminal_weight": (1.0, 10.0, 30.0),
            }
        ),
        _grid(**{"controller.nmpc.w_dq": (0.25, 0.5, 1.0), "controller.nmpc.w_vel": (6.0, 20.0)}),
    ),
}


def tunable() -> list[str]:
    """The controllers with a tuning grid.

    Returns
    -------
    list of str
        Their names, sorted.
    """
    return sorted(GRIDS)


@dataclass(frozen=True)
class Trial:
    """One candidate's run on the tuning scenario.

    Parameters
    ----------
    settings : mapping of str to object
        The candidate, {dotted setting: value}, with the best values of the earlier stages.
    stage : int
        Index of the grid stage it belongs to (0 for the first).
    status : str
        The run's exit status.
    cost : float
        The task cost J, m·s and rad·s summed (+∞ for a run that did not complete).
    iae : mapping of str to float
        The task IAE it is the sum of, per state (m·s or rad·s).
    """

    settings: Mapping[str, Any]
    stage: int
    status: str
    cost: float
    iae: Mapping[str, float]


@dataclass(frozen=True)
class TuningResult:
    """The outcome of :func:`tune`.

    Parameters
    ----------
    controller : str
        The tuned controller.
    scenario : str
        The tuning scenario (name or path).
    best : mapping of str to object
        The chosen settings, {dotted setting: value}.
    trials : tuple of Trial
        Every run, in the order run.
    """

    controller: str
    scenario: str
    best: Mapping[str, Any]
    trials: tuple[Trial, ...]

    def toml(self) -> str:
        """The chosen values as TOML tables, to paste into a configuration.

        Returns
        -------
        str
            One table per ``[controller...]`` section, its header followed by a comment naming the command
            and scenario that chose the values.
        """
        tables: dict[str, list[str]] = {}
        for path, value in self.best.items():
            table, key = path.rsplit(".", 1)
            text = str(value).lower() if isinstance(value, bool) else repr(value)
            text = f'"{value}"' if isinstance(value, str) else text
            tables.setdefault(table, []).append(f"{key} = {text}")
        rule = f"# chosen by `aeromanip tune {self.controller}` on the scenario {self.scenario!r}"
        return "\n".join(f"[{t}]  {rule}\n" + "\n".join(lines) for t, lines in tables.items())


def _nested(settings: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for path, value in settings.items():
        node = out
        *tables, key = path.split(".")
        for t in tables:
            node = node.setdefault(t, {})
        node[key] = value
    return out


def tune(
    controller: str,
    config: str = "paper",
    scenario: str = TUNING_SCENARIO,
    *,
    duration: float | None = None,
    log: Callable[[str], None] | None = None,
) -> TuningResult:
    """Apply the tuning rule (module docstring) to ``controller``.

    Parameters
    ----------
    controller : str
        A controller of :data:`GRIDS`.
    config : str, default "paper"
        The configuration name or path the candidates modify.
    scenario : str, default TUNING_SCENARIO
        The tuning scenario (name or path).
    duration : float or None, optional
        Simulated time per run, s; None: the scenario's.
    log : callable or None, optional
        Called with one line per run; None: silent.

    Returns
    -------
    TuningResult
        The chosen settings and every trial.

    Raises
    ------
    KeyError
        ``controller`` has no tuning grid.
    """
    if controller not in GRIDS:
        raise KeyError(f"no tuning grid for {controller!r}; tunable: {', '.join(tunable())}")
    best: dict[str, Any] = {}
    trials: list[Trial] = []
    for stage, candidates in enumerate(GRIDS[controller]):
        scored = []
        for candidate in candidates:
            settings = best | dict(candidate)
            cfg = load_config(config, overrides=_nested(settings))
            record = run(scenario, controller, cfg, duration=duration, seed=0)
            metrics = compute_metrics(record, cfg)
            cost, terms = task_cost(metrics.iae), task_terms(metrics.iae)
            if not record.status.ok or not math.isfinite(cost):
                cost = math.inf
            trials.append(Trial(settings, stage, record.status.value, cost, terms))
            scored.append((cost, len(scored), settings))
            if log is not None:
                shown = ", ".join(f"{k.rsplit('.', 1)[1]}={v}" for k, v in candidate.items())
                log(f"{controller} stage {stage + 1}: {shown}: {record.status.value}, J = {cost:.4g}")
        best = min(scored)[2]
    return TuningResult(controller, str(scenario), best, tuple(trials))
