"""The comparison of controllers: task-metric tables, generated comparative sentences, certificates,
ablation effects and actuator authority.

Every function is pure: it takes the parsed ``metrics.json`` documents (``metrics[scenario][controller]``)
or the runs' ``meta.json`` documents and returns markdown, so the report and the README say the same
thing from the same files, and every comparative sentence is computed from them.

The headline compares the *task* metrics every controller shares: position x, y, z, yaw ψ, the joint
angles and the end-effector error (IAE). Roll and pitch are errors against each cascade's own outer-loop
target, diagnostics of its inner loop, shown apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from aeromanip.metrics.tracking import task_cost
from aeromanip.reporting.colors import MAIN_CONTROLLERS
from aeromanip.reporting.tables import fmt_number, state_label

__all__ = [
    "MAIN_CONTROLLERS",
    "ABLATIONS",
    "task_names",
    "task_value",
    "task_table",
    "diagnostic_table",
    "comparison_sentences",
    "winner_sentences",
    "certificate_table",
    "ablation_table",
    "ablation_sentences",
    "authority_table",
    "NEGLIGIBLE",
]

#: Each ablation: the controller it modifies and what it removes or changes.
ABLATIONS: dict[str, tuple[str, str]] = {
    "lpv-mpc-notube": ("lpv-mpc", "the tightening by the tubes (terminal set kept)"),
    "lpv-mpc-noterminal": ("lpv-mpc", "the terminal constraint (tubes kept)"),
    "lpv-mpc-nolag": ("lpv-mpc", "the rotor-lag state of the attitude model"),
    "lpv-mpc-exact": ("lpv-mpc", "the paper's base-acceleration approximation (exact coupling instead)"),
    "ertf-fd": ("ertf", "its acceleration choice (backward differences instead)"),
    "ertf-qs": ("ertf", "its acceleration choice (ω̇ = q̈ = 0 instead)"),
    "ertf-terminal": ("ertf", "its terminal choice (with the terminal constraint)"),
    "ertf-noterminal": ("ertf", "its terminal choice (without the terminal constraint)"),
    "nmpc-converged": ("nmpc", "the iteration budget (iterated to convergence)"),
}
#: Relative change of a task cost below which an ablation "does not change the result".
NEGLIGIBLE = 0.01

Metrics = Mapping[str, Mapping[str, Mapping[str, Any]]]


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _complete(m: Mapping[str, Any] | None) -> bool:
    return m is not None and m.get("status") == "COMPLETE"


def task_names(n_joints: int) -> list[str]:
    """The task metrics: x, y, z, psi, q1..qn and ``ee`` (the end-effector error).

    Parameters
    ----------
    n_joints : int
        Joints of the arm.

    Returns
    -------
    list of str
        ``["x", "y", "z", "psi", "q1", ..., "qn", "ee"]``.
    """
    return ["x", "y", "z", "psi", *(f"q{i + 1}" for i in range(n_joints)), "ee"]


def _label(name: str) -> str:
    return "end effector (m·s)" if name == "ee" else state_label(name)


def task_value(m: Mapping[str, Any], name: str) -> float:
    """The IAE of task metric ``name`` in the metrics document ``m`` (NaN if absent).

    Parameters
    ----------
    m : Mapping of str to object
        A parsed ``metrics.json`` document.
    name : str
        Task metric, one of :func:`task_names` (``"ee"``: the end-effector error's IAE, m·s).

    Returns
    -------
    float
        The IAE in the state's unit times seconds; NaN if absent.
    """
    if name == "ee":
        v = (m.get("end_effector") or {}).get("iae")
    else:
        v = (m.get("iae") or {}).get(name)
    return math.nan if v is None else float(v)


def _n_joints(metrics: Metrics) -> int:
    return max(
        (
            sum(1 for k in m.get("iae", {}) if k[:1] == "q" and k[1:].isdigit())
            for by in metrics.values()
            for m in by.values()
        ),
        default=0,
    )


def _columns(metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str]) -> list[tuple[str, str]]:
    return [(s, c) for s in scenarios for c in controllers if c in metrics.get(s, {})]


def _iae(m: Mapping[str, Any], name: str) -> Any:
    return (m.get("iae") or {}).get(name)


def _run_table(
    metrics: Metrics,
    scenarios: Sequence[str],
    controllers: Sequence[str],
    corner: str,
    rows: Sequence[tuple[str, str]],
    value: Callable[[Mapping[str, Any], str], Any],
    *,
    mark: bool,
) -> str:
    """A markdown table of one column per (scenario, controller) run and one row per (label, key) of
    ``rows``, the cells ``value(document, key)``; ``mark``: † on the runs that stopped early."""
    cols = _columns(metrics, scenarios, controllers)
    heads = [f"{s} {c}" + (" †" if mark and not _complete(metrics[s][c]) else "") for s, c in cols]
    lines = [_row([corner, *heads]), _row(["---", *["---:"] * len(cols)])]
    for label, key in rows:
        lines.append(_row([label, *(fmt_number(value(metrics[s][c], key)) for s, c in cols)]))
    return "\n".join(lines)


def task_table(metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str]) -> str:
    """Task IAE, one row per task metric, one column per (scenario, controller) run; † marks a run that
    stopped early (its integral covers less time).

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        Scenarios, in column order.
    controllers : sequence of str
        Controllers, in column order within a scenario; runs ``metrics`` lacks are left out.

    Returns
    -------
    str
        A markdown table.
    """
    rows = [(_label(k), k) for k in task_names(_n_joints(metrics))]
    return _run_table(metrics, scenarios, controllers, "task metric (IAE)", rows, task_value, mark=True)


def diagnostic_table(metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str]) -> str:
    """Roll and pitch IAE against each cascade's own outer-loop target (– where a controller has none).

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        Scenarios, in column order.
    controllers : sequence of str
        Controllers, in column order within a scenario; runs ``metrics`` lacks are left out.

    Returns
    -------
    str
        A markdown table, rows roll and pitch.
    """
    rows = [(state_label(k), k) for k in ("phi", "theta")]
    return _run_table(metrics, scenarios, controllers, "inner-loop diagnostic (IAE)", rows, _iae, mark=False)


def _names(items: Sequence[str]) -> str:
    shown = [("end effector" if k == "ee" else {"psi": "ψ"}.get(k, k)) for k in items]
    return ", ".join(shown) if shown else "none"


def comparison_sentences(
    metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str], main: str = "lpv-mpc"
) -> list[str]:
    """Sentences comparing ``main`` with each other controller on the task metrics, computed from data.

    For each scenario and other controller with complete runs: on how many of the task metrics ``main``'s
    IAE is lower, naming them, and the total task cost of each (the sum of the state IAE; the
    end-effector error is not added to it, as it is made of the same errors).

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        Scenarios, in sentence order.
    controllers : sequence of str
        Controllers ``main`` is compared with (``main`` itself is skipped).
    main : str, optional
        The controller the sentences are about.

    Returns
    -------
    list of str
        One sentence per (scenario, other controller); one sentence for a scenario where ``main`` did not
        complete.
    """
    out = []
    for s in scenarios:
        by = metrics.get(s, {})
        if not _complete(by.get(main)):
            if main in by:
                out.append(f"On {s}, `{main}` did not complete ({by[main].get('status')}).")
            continue
        names = [k for k in task_names(_n_joints(metrics)) if math.isfinite(task_value(by[main], k))]
        for c in controllers:
            if c == main or c not in by:
                continue
            if not _complete(by[c]):
                out.append(f"On {s}, `{c}` did not complete ({by[c].get('status')}); `{main}` did.")
                continue
            lower = [k for k in names if task_value(by[main], k) < task_value(by[c], k)]
            higher = [k for k in names if task_value(by[main], k) > task_value(by[c], k)]
            cost_m, cost_c = _task_cost(by[main], names), _task_cost(by[c], names)
            out.append(
                f"On {s}, `{main}` is lower than `{c}` on {len(lower)} of the {len(names)} task metrics "
                f"({_names(lower)}) and higher on {len(higher)} ({_names(higher)}); "
                f"task cost {fmt_number(cost_m)} against {fmt_number(cost_c)}."
            )
    return out


def _violations(m: Mapping[str, Any]) -> int:
    cv = m.get("constraint_violations") or {}
    return sum(int(v) for k, v in cv.items() if not k.endswith("_excess") and v is not None)


def _step_ms(m: Mapping[str, Any], stat: str) -> float | None:
    return ((m.get("timing") or {}).get("control_step_ms") or {}).get(stat)


def winner_sentences(metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str]) -> list[str]:
    """Where each controller wins, per scenario, computed from data: the least task cost, the fewest
    samples with a violated constraint (velocity, tilt, joint angle, rate and torque limits), and the
    least compute per control step (this machine's wall time) by median and by p99, which name
    different controllers where one is faster in most periods and slower in its rare ones.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        Scenarios, in sentence order.
    controllers : sequence of str
        Controllers compared; only their complete runs count.

    Returns
    -------
    list of str
        One sentence per scenario with at least two complete runs.
    """
    out = []
    names = task_names(_n_joints(metrics))
    for s in scenarios:
        by = {c: metrics[s][c] for c in controllers if _complete(metrics.get(s, {}).get(c))}
        if len(by) < 2:
            continue
        cost = {c: _task_cost(m, names) for c, m in by.items()}
        viol = {c: _violations(m) for c, m in by.items()}
        step, tail = ({c: _step_ms(m, stat) for c, m in by.items()} for stat in ("median", "p99"))
        step, tail = ({c: v for c, v in d.items() if v is not None} for d in (step, tail))
        best = min(cost, key=cost.get)
        fewest = min(viol.values())
        clean = [c for c, v in viol.items() if v == fewest]
        parts = [f"tracking: `{best}` (task cost {fmt_number(cost[best])})"]
        parts.append("constraints: " + ", ".join(f"`{c}`" for c in clean) + f" ({fewest} violating samples)")
        if step:
            fast = min(step, key=step.get)
            steady = min(tail, key=tail.get) if tail else fast
            if steady == fast:
                p99 = f", {fmt_number(tail[fast])} ms p99" if fast in tail else ""
                parts.append(f"compute: `{fast}` ({fmt_number(step[fast])} ms median{p99} per control step)")
            else:  # the median hides the tail a real-time budget must hold: name both leaders
                parts.append(
                    f"compute: `{fast}` by median ({fmt_number(step[fast])} ms per control step), "
                    f"`{steady}` by p99 ({fmt_number(tail[steady])} ms)"
                )
        out.append(f"On {s}, among the complete runs, the best " + "; ".join(parts) + ".")
    return out


def _containment_cell(tube: Mapping[str, Any] | None, loop: str) -> str:
    if not tube or f"{loop}_imposed" not in tube:
        return "–"
    share = tube.get(f"{loop}_containment")
    clamped, imposed = tube.get(f"{loop}_clamped", 0), tube.get(f"{loop}_imposed", 0)
    if share is None:
        return f"null (clamped at {clamped} steps)"
    return f"{100 * share:.1f} % of {imposed} (clamped {clamped})"


def certificate_table(metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str]) -> str:
    """Per run and tube loop: containment where the tube was imposed, steps outside the certified
    envelope, parameter-rate and input-offset bounds exceeded, and QP failures (infeasible).

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        Scenarios, in row order.
    controllers : sequence of str
        Controllers, in row order within a scenario; runs ``metrics`` lacks are left out.

    Returns
    -------
    str
        A markdown table, one row per run (– where a run has no tube).
    """
    heads = [
        "scenario",
        "controller",
        "attitude containment",
        "arm containment",
        "envelope exceeded (attitude / arm)",
        "rate bound exceeded (attitude / arm)",
        "offset bound exceeded (attitude / arm)",
        "infeasible QPs",
    ]
    lines = [_row(heads), _row(["---", "---", *["---:"] * (len(heads) - 2)])]
    for s, c in _columns(metrics, scenarios, controllers):
        m = metrics[s][c]

        def pair(key: str, m: Mapping[str, Any] = m) -> str:
            v = m.get(key) or {}
            return " / ".join(fmt_number(v.get(lp)) for lp in ("attitude", "arm")) if v else "–"

        tube = m.get("tube")
        lines.append(
            _row(
                [
                    s,
                    c,
                    _containment_cell(tube, "attitude"),
                    _containment_cell(tube, "arm"),
                    pair("envelope_exceeded"),
                    pair("rate_bound_exceeded"),
                    pair("offset_bound_exceeded"),
                    fmt_number(m.get("infeasible")),
                ]
            )
        )
    return "\n".join(lines)


def _task_cost(m: Mapping[str, Any], names: Sequence[str]) -> float:
    """:func:`~aeromanip.metrics.tracking.task_cost` over ``names`` of the metrics document ``m``."""
    return task_cost(m.get("iae") or {}, names)


@dataclass(frozen=True)
class _Change:
    """An ablation's task cost on one scenario and its change against the controller it modifies."""

    cost: float  # the ablation's task cost, m·s and rad·s summed
    relative: float  # (cost − the base's) / the base's


def _ablation_change(
    by: Mapping[str, Mapping[str, Any]], ablation: str, names: Sequence[str]
) -> _Change | None:
    """The change ``ablation`` makes on a scenario's runs ``by``; None unless it and its base completed."""
    base = ABLATIONS[ablation][0]
    if not (_complete(by.get(ablation)) and _complete(by.get(base))):
        return None
    ca, cb = _task_cost(by[ablation], names), _task_cost(by[base], names)
    return _Change(cost=ca, relative=(ca - cb) / cb)


def ablation_table(metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str]) -> str:
    """Each ablation that ran against the controller it modifies: task cost and its relative change, per
    scenario.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        Scenarios, in column order.
    controllers : sequence of str
        Controllers that ran; those in :data:`ABLATIONS` get a row.

    Returns
    -------
    str
        A markdown table; a cell is – where the ablation did not run, or its status where it or its base
        did not complete.
    """
    names = task_names(_n_joints(metrics))
    lines = [_row(["ablation", "what it changes", *(f"{s} task cost (change)" for s in scenarios)])]
    lines.append(_row(["---", "---", *["---:"] * len(scenarios)]))
    for a in (a for a in controllers if a in ABLATIONS):
        base, what = ABLATIONS[a]
        cells = []
        for s in scenarios:
            change = _ablation_change(metrics.get(s, {}), a, names)
            if change is None:
                by = metrics.get(s, {})
                cells.append("–" if a not in by else str(by[a].get("status")))
                continue
            cells.append(f"{fmt_number(change.cost)} ({100 * change.relative:+.1f} % vs `{base}`)")
        lines.append(_row([f"`{a}`", what, *cells]))
    return "\n".join(lines)


def ablation_sentences(metrics: Metrics, scenarios: Sequence[str], controllers: Sequence[str]) -> list[str]:
    """What each ablation changes, in words computed from the task costs (below :data:`NEGLIGIBLE` of
    relative change: "does not change the result").

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]``: parsed ``metrics.json`` documents.
    scenarios : sequence of str
        Scenarios compared.
    controllers : sequence of str
        Controllers that ran; those in :data:`ABLATIONS` get a sentence.

    Returns
    -------
    list of str
        One sentence per ablation with a complete run and a complete base run on some scenario.
    """
    names = task_names(_n_joints(metrics))
    out = []
    for a in (a for a in controllers if a in ABLATIONS):
        base, what = ABLATIONS[a]
        parts = []
        for s in scenarios:
            change = _ablation_change(metrics.get(s, {}), a, names)
            if change is None:
                continue
            rel = change.relative
            if abs(rel) < NEGLIGIBLE:
                parts.append(f"does not change the result on {s} ({100 * rel:+.1f} %)")
            else:
                word = "raises" if rel > 0 else "lowers"
                parts.append(f"{word} the task cost on {s} by {100 * abs(rel):.1f} %")
        if parts:
            out.append(f"Without {what}, `{base}` (`{a}`) " + "; ".join(parts) + ".")
    return out


def authority_table(limits: Mapping[str, Mapping[str, Any]]) -> str:
    """Each controller's imposed actuator limits against the rotors' full torque authority.

    Parameters
    ----------
    limits : Mapping of str to Mapping
        ``actuator_limits`` of each controller's ``meta.json``, by controller.

    Returns
    -------
    str
        A markdown table (roll, pitch, yaw torque box with its share of the authority; thrust range;
        joint torque box).
    """
    lines = [
        _row(["controller", "roll (N·m)", "pitch (N·m)", "yaw (N·m)", "thrust (N)", "joint torque (N·m)"]),
        _row(["---", "---:", "---:", "---:", "---:", "---:"]),
    ]
    for c, lim in limits.items():
        if not lim:
            lines.append(_row([c, "–", "–", "–", "–", "–"]))
            continue
        tau, full = lim["tau"][1], lim["tau_authority"][1]
        if lim.get("inputs") == "rotor thrusts":  # each rotor within its range: the whole authority
            lo, hi = lim["rotor_thrust"][0][0], lim["rotor_thrust"][1][0]
            cells = [
                f"up to {fmt_number(a)} (rotor thrusts {fmt_number(lo)}–{fmt_number(hi)} N)" for a in full
            ]
        else:
            cells = [
                f"{fmt_number(t)} of {fmt_number(a)} ({100 * t / a:.0f} %)"
                for t, a in zip(tau, full, strict=True)
            ]
        f_lo, f_hi = lim["f_z"][0][0], lim["f_z"][1][0]
        arm = ", ".join(fmt_number(v) for v in lim["tau_arm"][1])
        lines.append(_row([c, *cells, f"{fmt_number(f_lo)} – {fmt_number(f_hi)}", arm]))
    return "\n".join(lines)
