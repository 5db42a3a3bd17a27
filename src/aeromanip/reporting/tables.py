"""Markdown tables of the reproduction report: IAE in the form of the paper's Table III, runs, timing.

Every function here is pure: it takes the parsed ``metrics.json`` documents
(``metrics[scenario][controller]``) and returns markdown text, so the report and the README render the same
tables from the same files.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "PAPER_IAE",
    "PAPER_IAE_SCENARIO",
    "state_names",
    "state_label",
    "fmt_number",
    "iae_table",
    "ranking_table",
    "runs_table",
    "timing_table",
]

#: The paper's Table III (scenario 1 only), in the units it prints (m for x, y, z; rad for the angles).
#: The paper's IAE values are integrals over its own, unpublished 40 s trajectories.
PAPER_IAE: dict[str, dict[str, float]] = {
    "lpv-mpc": {
        "x": 2.35,
        "y": 1.32,
        "z": 0.52,
        "phi": 0.041,
        "theta": 0.088,
        "psi": 0.0,
        "q1": 0.22,
        "q2": 0.21,
        "q3": 0.23,
    },
    "ertf": {
        "x": 3.39,
        "y": 2.83,
        "z": 0.79,
        "phi": 0.64,
        "theta": 1.67,
        "psi": 0.0,
        "q1": 0.32,
        "q2": 0.41,
        "q3": 0.29,
    },
}
#: The scenario Table III belongs to.
PAPER_IAE_SCENARIO = "paper-s1"
#: The paper's column headings for our controller names.
_PAPER_HEADINGS = {"lpv-mpc": "LPV+MPC", "ertf": "ERTF"}

_GREEK = {"phi": "φ", "theta": "θ", "psi": "ψ"}

Metrics = Mapping[str, Mapping[str, Mapping[str, Any]]]


def state_names(n_joints: int) -> list[str]:
    """The rows of Table III: x, y, z, phi, theta, psi, q1..qn (the keys of ``metrics.json["iae"]``).

    Parameters
    ----------
    n_joints : int
        Joints of the arm.

    Returns
    -------
    list of str
        State names, in row order.
    """
    return ["x", "y", "z", "phi", "theta", "psi", *(f"q{i + 1}" for i in range(n_joints))]


def state_label(name: str) -> str:
    """Row label with its IAE unit, e.g. ``x (m·s)``, ``φ (rad·s)``.

    Parameters
    ----------
    name : str
        State name (see :func:`state_names`); x, y and z are in m·s, the others in rad·s.

    Returns
    -------
    str
        The label (Greek letters for the angles).
    """
    unit = "m·s" if name in ("x", "y", "z") else "rad·s"
    return f"{_GREEK.get(name, name)} ({unit})"


def fmt_number(v: Any, digits: int = 3) -> str:
    """``digits`` significant digits; ``–`` for missing, ``nan`` for NaN; integers as they are.

    Parameters
    ----------
    v : object
        Number, None, bool (``yes`` / ``no``), or anything else (shown by ``str`` where it is no number).
    digits : int, optional
        Significant digits of a float.

    Returns
    -------
    str
        The cell text (``∞`` and ``−∞`` for infinities, ``0`` for zero).
    """
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x == 0.0:
        return "0"
    return f"{x:.{digits}g}"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _header(cells: Sequence[str], align: Sequence[str] | None = None) -> list[str]:
    align = align or ["---"] + ["---:"] * (len(cells) - 1)
    return [_row(cells), _row(align)]


def _n_joints(metrics: Metrics) -> int:
    # The number of joints is whatever the runs measured (q1..qn keys); 0 when nothing ran.
    n = 0
    for by_ctrl in metrics.values():
        for m in by_ctrl.values():
            n = max(n, sum(1 for k in m.get("iae", {}) if k.startswith("q") and k[1:].isdigit()))
    return n


def _status_mark(m: Mapping[str, Any]) -> str:
    # A run that stopped early integrates over less time: its IAE is not comparable, so it is marked.
    return "" if m.get("status") == "COMPLETE" else " †"


def iae_table(
    metrics: Metrics,
    scenarios: Sequence[str],
    controllers: Sequence[str],
    *,
    paper: Mapping[str, Mapping[str, float]] | None = None,
    paper_scenario: str = PAPER_IAE_SCENARIO,
) -> str:
    """Table III: one row per state, one column per (scenario, controller) that ran, the paper's beside.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]`` -> parsed ``metrics.json``; missing runs are left out.
    scenarios : sequence of str
        Scenarios, in column order.
    controllers : sequence of str
        Controllers, in column order within a scenario.
    paper : Mapping of str to Mapping of str to float, optional
        The paper's printed values per controller (default :data:`PAPER_IAE`); shown as extra columns
        right after ``paper_scenario``'s own columns, headed "(paper)".
    paper_scenario : str, optional
        The scenario the paper's values belong to.

    Returns
    -------
    str
        A markdown table (runs that stopped early are marked ``†``).
    """
    paper = PAPER_IAE if paper is None else paper
    cols: list[tuple[str, Any]] = []  # (heading, function state -> cell)
    for s in scenarios:
        for c in controllers:
            m = metrics.get(s, {}).get(c)
            if m is None:
                continue
            mark = _status_mark(m)
            cols.append((f"{s} {c}{mark}", lambda k, m=m: fmt_number(m["iae"].get(k))))
        if s == paper_scenario:
            for c, values in paper.items():
                heading = f"{s} {_PAPER_HEADINGS.get(c, c)} (paper)"
                cols.append((heading, lambda k, v=values: fmt_number(v.get(k))))
    n = max(_n_joints(metrics), 3 if paper else 0)
    lines = _header(["state", *(h for h, _ in cols)])
    for k in state_names(n):
        lines.append(_row([state_label(k), *(f(k) for _, f in cols)]))
    return "\n".join(lines)


def _ranking(values: Mapping[str, float]) -> str:
    finite = {c: v for c, v in values.items() if v is not None and math.isfinite(v)}
    order = sorted(finite, key=lambda c: finite[c])
    out = ""
    for i, c in enumerate(order):
        if i:
            # Equal values (ψ is 0 in the paper for both) are a tie, not an order.
            out += (
                " = " if math.isclose(finite[c], finite[order[i - 1]], rel_tol=1e-9, abs_tol=1e-12) else " < "
            )
        out += c
    return out or "–"


def ranking_table(
    metrics: Metrics,
    scenarios: Sequence[str],
    controllers: Sequence[str],
    *,
    paper: Mapping[str, Mapping[str, float]] | None = None,
    paper_scenario: str = PAPER_IAE_SCENARIO,
) -> str:
    """Per state, the controllers ordered by IAE (lowest first), ours per scenario and the paper's.

    Only complete runs take part: a run that stopped early has a smaller integral for the wrong reason.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]`` -> parsed ``metrics.json``.
    scenarios : sequence of str
        Scenarios, one column each.
    controllers : sequence of str
        Controllers ranked; a state a controller has no value for (a loop it lacks) leaves it out.
    paper : Mapping of str to Mapping of str to float, optional
        The paper's printed values per controller (default :data:`PAPER_IAE`), ranked in a last column;
        empty: no such column.
    paper_scenario : str, optional
        The scenario the paper's values belong to (its column heading).

    Returns
    -------
    str
        A markdown table; equal values are joined by ``=``, others by ``<``.
    """
    paper = PAPER_IAE if paper is None else paper
    heads = [f"{s} (ours)" for s in scenarios]
    if paper:
        heads.append(f"{paper_scenario} (paper)")
    lines = _header(["state", *heads], ["---"] * (len(heads) + 1))
    n = max(_n_joints(metrics), 3 if paper else 0)
    for k in state_names(n):
        cells = []
        for s in scenarios:
            by_ctrl = metrics.get(s, {})
            vals = {
                c: by_ctrl[c]["iae"].get(k, math.nan)  # None (a controller without that loop) is left out
                for c in controllers
                if c in by_ctrl and by_ctrl[c].get("status") == "COMPLETE"
            }
            cells.append(_ranking(vals))
        if paper:
            cells.append(_ranking({c: v.get(k, math.nan) for c, v in paper.items()}))
        lines.append(_row([state_label(k), *cells]))
    return "\n".join(lines)


def runs_table(
    metrics: Metrics,
    scenarios: Sequence[str],
    controllers: Sequence[str],
    links: Mapping[tuple[str, str], str] | None = None,
    messages: Mapping[tuple[str, str], str] | None = None,
) -> str:
    """One row per run: status, simulated time, why it stopped (if it did), links to its files.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]`` -> parsed ``metrics.json``; missing runs are left out.
    scenarios : sequence of str
        Scenarios, in row order.
    controllers : sequence of str
        Controllers, in row order within a scenario.
    links : Mapping of (str, str) to str, optional
        ``links[(scenario, controller)]``: the relative path of the run's metrics.json, beside which the
        record and meta.json are linked too.
    messages : Mapping of (str, str) to str, optional
        ``messages[(scenario, controller)]``: the run's exit message (``meta.json``).

    Returns
    -------
    str
        A markdown table.
    """
    links, messages = links or {}, messages or {}
    lines = _header(["scenario", "controller", "status", "simulated (s)", "message", "files"])
    lines[1] = _row(["---", "---", "---", "---:", "---", "---"])
    for s in scenarios:
        for c in controllers:
            m = metrics.get(s, {}).get(c)
            if m is None:
                continue
            link = links.get((s, c))
            lines.append(
                _row(
                    [
                        s,
                        c,
                        str(m.get("status", "?")),
                        fmt_number(m.get("duration_s"), 4),
                        str(messages.get((s, c), "") or "").replace("|", "\\|"),
                        _run_files(link) if link else "–",
                    ]
                )
            )
    return "\n".join(lines)


def _run_files(metrics_link: str) -> str:
    folder = metrics_link.rpartition("/")[0]
    pre = f"{folder}/" if folder else ""
    return " · ".join(f"[{f}]({pre}{f})" for f in ("record.npz", "meta.json", "metrics.json"))


def _get(d: Mapping[str, Any], *path: str) -> Any:
    for p in path:
        if not isinstance(d, Mapping) or p not in d:
            return None
        d = d[p]
    return d


def _fmt_tube_value(v: Any) -> str:
    # Containment is a fraction; rate-bound counters may be a number or a table per loop.
    if isinstance(v, Mapping):
        return ", ".join(f"{k} {fmt_number(x)}" for k, x in v.items()) or "–"
    return fmt_number(v)


def _containment(m: Mapping[str, Any], loop: str) -> Any:
    """The loop's containment, or "null (clamped N)" when it was clamped at more than half its steps."""
    tube = m.get("tube") or {}
    if f"{loop}_imposed" in tube and tube.get(f"{loop}_containment") is None:
        return f"null (clamped {tube.get(f'{loop}_clamped')})"
    return tube.get(f"{loop}_containment")


def timing_table(
    metrics: Metrics,
    scenarios: Sequence[str],
    controllers: Sequence[str],
    links: Mapping[tuple[str, str], str] | None = None,
) -> str:
    """Solver timing (ms per loop step: median / p99 / max), real-time factor, fallbacks, infeasible solves.

    Tube columns (containment rates from ``metrics["tube"]``, ``metrics["rate_bound_exceeded"]``,
    ``metrics["offset_bound_exceeded"]``) appear only when some run reports them.

    Parameters
    ----------
    metrics : Mapping
        ``metrics[scenario][controller]`` -> parsed ``metrics.json``; missing runs are left out.
    scenarios : sequence of str
        Scenarios, in row order.
    controllers : sequence of str
        Controllers, in row order within a scenario.
    links : Mapping of (str, str) to str, optional
        ``links[(scenario, controller)]``: the relative path of the run's metrics.json.

    Returns
    -------
    str
        A markdown table.
    """
    links = links or {}
    runs = [(s, c, metrics[s][c]) for s in scenarios for c in controllers if c in metrics.get(s, {})]
    has_tube = any(m.get("tube") or m.get("rate_bound_exceeded") for _, _, m in runs)
    heads = [
        "scenario",
        "controller",
        "control step ms (median / p99 / max)",
        "outer ms (median / p99)",
        "attitude ms (median / p99)",
        "arm ms (median / p99)",
        "real-time factor",
        "fallbacks",
        "infeasible",
    ]
    if has_tube:
        heads += [
            "attitude tube containment",
            "arm tube containment",
            "rate bound exceeded",
            "offset bound exceeded",
        ]
    heads.append("metrics")
    lines = _header(heads, ["---", "---"] + ["---:"] * (len(heads) - 3) + ["---"])
    for s, c, m in runs:
        step = _get(m, "timing", "control_step_ms") or {}
        cells = [s, c, " / ".join(fmt_number(step.get(k)) for k in ("median", "p99", "max"))]
        for lp in ("outer", "attitude", "arm"):
            lt = _get(m, "timing", "loops_ms", lp) or {}
            cells.append(" / ".join(fmt_number(lt.get(k)) for k in ("median", "p99")))
        cells += [
            fmt_number(_get(m, "timing", "real_time_factor")),
            fmt_number(m.get("fallbacks")),
            fmt_number(m.get("infeasible")),
        ]
        if has_tube:
            cells += [
                _fmt_tube_value(_containment(m, "attitude")),
                _fmt_tube_value(_containment(m, "arm")),
                _fmt_tube_value(m.get("rate_bound_exceeded")),
                _fmt_tube_value(m.get("offset_bound_exceeded")),
            ]
        link = links.get((s, c))
        cells.append(f"[metrics.json]({link})" if link else "–")
        lines.append(_row(cells))
    return "\n".join(lines)
