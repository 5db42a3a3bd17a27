"""The campaign report: ``report.md`` and its figures, every number and sentence computed from the table.

Statistics: medians over the COMPLETE runs with bootstrap 95 % intervals (:func:`scipy.stats.bootstrap`,
percentile method, 2000 resamples, a fixed seed); survival (the COMPLETE fraction) and paired win rates
with Wilson 95 % intervals (:meth:`scipy.stats.binomtest(...).proportion_ci`). A paired comparison matches
two controllers' runs on the same scenario, grid point and seed; a run that completed beats one that did
not, two that completed compare their metric, and pairs where neither completed are left out.
"""

from __future__ import annotations

import io
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aeromanip.campaigns.spec import CampaignSpec
from aeromanip.experiment.records import write_atomic
from aeromanip.reporting.html import report_page

__all__ = ["Interval", "median_ci", "rate_ci", "paired_wins", "write_report", "GROUPS"]

#: Summaries compared pairwise: name -> the IAE columns they add up.
GROUPS = {
    "position IAE (x+y+z, m·s)": ("x", "y", "z"),
    "attitude IAE (φ+θ+ψ, rad·s)": ("phi", "theta", "psi"),
}


@dataclass(frozen=True)
class Interval:
    """An estimate with a 95 % interval and the sample size it came from.

    Attributes
    ----------
    value : float
        The estimate (NaN where ``n`` is 0).
    low : float
        Lower end of the 95 % interval.
    high : float
        Upper end of the 95 % interval.
    n : int
        Sample size behind the estimate.
    """

    value: float
    low: float
    high: float
    n: int

    def text(self, fmt: str = ".3g") -> str:
        """The estimate as ``value [low, high] (n=N)``.

        Parameters
        ----------
        fmt : str, optional
            Format specification of the three numbers (e.g. ``".1%"`` for a rate).

        Returns
        -------
        str
            The text; ``"–"`` where ``n`` is 0 or the value is not finite.
        """
        if self.n == 0 or not math.isfinite(self.value):
            return "–"
        return f"{self.value:{fmt}} [{self.low:{fmt}}, {self.high:{fmt}}] (n={self.n})"


def median_ci(x: Sequence[float], seed: int = 0) -> Interval:
    """Median of ``x`` with a percentile-bootstrap 95 % interval (one value: the interval is that value).

    Parameters
    ----------
    x : sequence of float
        Sample; None and non-finite values are left out.
    seed : int, optional
        Seed of the bootstrap's resampling.

    Returns
    -------
    Interval
        Median, interval (2000 resamples, percentile method) and the count of values used; NaN with
        ``n = 0`` for an empty sample.
    """
    from scipy.stats import bootstrap

    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    med = float(np.median(a))
    if a.size == 1 or np.all(a == a[0]):
        return Interval(med, med, med, int(a.size))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = bootstrap(
            (a,),
            np.median,
            confidence_level=0.95,
            n_resamples=2000,
            method="percentile",
            rng=np.random.default_rng(seed),
        )
    ci = res.confidence_interval
    return Interval(med, float(ci.low), float(ci.high), int(a.size))


def rate_ci(k: int, n: int) -> Interval:
    """``k / n`` with its Wilson 95 % interval.

    Parameters
    ----------
    k : int
        Successes.
    n : int
        Trials.

    Returns
    -------
    Interval
        The rate and its interval; NaN with ``n = 0`` where there are no trials.
    """
    from scipy.stats import binomtest

    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return Interval(k / n, float(ci.low), float(ci.high), n)


def _complete(r: Mapping[str, Any]) -> bool:
    return r.get("status") == "COMPLETE"


def _group_value(r: Mapping[str, Any], states: Sequence[str]) -> float | None:
    vals = [r.get(f"iae.{s}") for s in states]
    if not _complete(r) or any(v is None for v in vals):
        return None
    return float(sum(vals))


def paired_wins(rows: Sequence[Mapping[str, Any]], a: str, b: str, metric: Callable) -> Interval:
    """Fraction of the paired runs where controller ``a`` beats ``b`` on ``metric`` (lower is better).

    Parameters
    ----------
    rows : sequence of Mapping
        Rows of the campaign table (``scenario``, ``point``, ``seed``, ``controller``, ``status`` and the
        metric's columns); REFUSED rows are left out.
    a : str
        Controller whose wins are counted.
    b : str
        Controller it is compared against, on the same scenario, grid point and seed.
    metric : callable
        Row -> value, or None where the run did not complete; a completed run beats one that did not,
        and pairs where neither completed are left out.

    Returns
    -------
    Interval
        The win rate with its Wilson 95 % interval over the counted pairs.
    """
    key = lambda r: (r["scenario"], r["point"], r["seed"])  # noqa: E731
    ra = {key(r): r for r in rows if r["controller"] == a and r["status"] != "REFUSED"}
    rb = {key(r): r for r in rows if r["controller"] == b and r["status"] != "REFUSED"}
    wins = n = 0
    for k in sorted(set(ra) & set(rb)):
        va, vb = metric(ra[k]), metric(rb[k])
        if va is None and vb is None:
            continue
        n += 1
        wins += int(vb is None or (va is not None and va < vb))
    return rate_ci(wins, n)


def _fig(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, buf.getvalue())


def _label(v: Any) -> str:
    return v if isinstance(v, str) else f"{v:g}" if isinstance(v, float) else str(v)


def write_report(out: Path, spec: CampaignSpec) -> Path:
    """Write ``out/report.md`` and ``out/figures/*.png`` from ``out/results.parquet``.

    Parameters
    ----------
    out : Path
        The campaign's output folder, holding ``results.parquet``.
    spec : CampaignSpec
        The campaign (its name, axes and controllers order the report).

    Returns
    -------
    Path
        The path of ``report.md``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "results.parquet").to_pylist()
    controllers = [c for c in spec.controllers if any(r["controller"] == c for r in rows)]
    scenarios = sorted({r["scenario"] for r in rows})
    grid_keys = [f"axis:{a.key}" for a in spec.grid_axes if len(a.values) > 1]
    lines = [f"# Campaign `{spec.name}`", ""]
    statuses = sorted({r["status"] for r in rows})
    lines += [
        f"{len(rows)} runs: "
        + ", ".join(f"{sum(r['status'] == s for r in rows)} {s}" for s in statuses)
        + ".",
        f"Axes: {', '.join(f'`{a.key}`' for a in spec.axes) or 'none'}; "
        f"controllers: {', '.join(controllers)}; scenarios: {', '.join(scenarios)}.",
        "Medians are over COMPLETE runs with bootstrap 95 % intervals; rates carry Wilson 95 % intervals; "
        "n is the number of runs behind each figure.",
        "",
        "## Survival (COMPLETE fraction; REFUSED runs left out)",
        "",
        "| controller | survival |",
        "|---|---|",
    ]
    flying = [r for r in rows if r["status"] != "REFUSED"]
    surv = {}
    for c in controllers:
        rc = [r for r in flying if r["controller"] == c]
        surv[c] = rate_ci(sum(_complete(r) for r in rc), len(rc))
        lines.append(f"| {c} | {surv[c].text('.1%')} |")
    if surv:
        best = max(surv, key=lambda c: surv[c].value if surv[c].n else -1.0)
        lines += ["", f"Highest survival: {best}, {surv[best].text('.1%')}."]
    refused = [r for r in rows if r["status"] == "REFUSED"]
    if refused:
        reasons = sorted({r["message"] for r in refused})
        lines += ["", f"{len(refused)} runs were refused before running: " + "; ".join(reasons) + "."]
    for key in grid_keys:
        values = sorted({r.get(key) for r in rows if r.get(key) is not None}, key=lambda v: (str(type(v)), v))
        lines += ["", f"### Survival against `{key[5:]}`", ""]
        lines += ["| value | " + " | ".join(controllers) + " |", "|---" * (len(controllers) + 1) + "|"]
        fig, ax = plt.subplots(figsize=(5, 3))
        for c in controllers:
            ys = []
            for v in values:
                rc = [r for r in flying if r["controller"] == c and r.get(key) == v]
                ys.append(rate_ci(sum(_complete(r) for r in rc), len(rc)))
            ax.errorbar(
                range(len(values)),
                [y.value for y in ys],
                yerr=[[y.value - y.low for y in ys], [y.high - y.value for y in ys]],
                marker="o",
                capsize=3,
                label=c,
            )
        for v in values:
            cells = []
            for c in controllers:
                rc = [r for r in flying if r["controller"] == c and r.get(key) == v]
                cells.append(rate_ci(sum(_complete(r) for r in rc), len(rc)).text(".0%"))
            lines.append(f"| {_label(v)} | " + " | ".join(cells) + " |")
        ax.set_xticks(range(len(values)), [_label(v) for v in values], fontsize=7)
        ax.set(xlabel=key[5:], ylabel="COMPLETE fraction", ylim=(-0.05, 1.05))
        ax.legend(fontsize=7)
        name = f"figures/survival_{_slug(key)}.png"
        _fig(fig, out / name)
        lines += ["", f"![survival against {key[5:]}]({name})"]
    states = sorted({k[4:] for r in rows for k in r if k.startswith("iae.")}, key=_state_order)
    for scn in scenarios:
        lines += ["", f"## Median IAE on {scn}", ""]
        lines += ["| state | " + " | ".join(controllers) + " |", "|---" * (len(controllers) + 1) + "|"]
        best_sentences = []
        for s in states:
            cells, meds = [], {}
            for c in controllers:
                iv = median_ci(
                    [
                        r.get(f"iae.{s}")
                        for r in rows
                        if r["controller"] == c and r["scenario"] == scn and _complete(r)
                    ]
                )
                cells.append(iv.text())
                if iv.n:
                    meds[c] = iv
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
            if meds:
                b = min(meds, key=lambda c: meds[c].value)
                best_sentences.append(f"{s}: {b} ({meds[b].value:.3g})")
        if best_sentences:
            lines += ["", "Lowest median IAE per state: " + "; ".join(best_sentences) + "."]
        fig, ax = plt.subplots(figsize=(5, 3))
        data = [
            [
                _group_value(r, GROUPS["position IAE (x+y+z, m·s)"])
                for r in rows
                if r["controller"] == c and r["scenario"] == scn
            ]
            for c in controllers
        ]
        data = [[v for v in d if v is not None] for d in data]
        if any(data):
            ax.boxplot([d if d else [math.nan] for d in data], tick_labels=controllers)
            ax.set(ylabel="position IAE, m·s", title=scn)
            ax.tick_params(axis="x", labelsize=7)
            name = f"figures/box_position_{_slug(scn)}.png"
            _fig(fig, out / name)
            lines += ["", f"![position IAE distribution on {scn}]({name})"]
        else:
            plt.close(fig)
    if len(controllers) > 1:
        lines += ["", "## Paired comparisons (same scenario, grid point and seed)", ""]
        for gname, gstates in GROUPS.items():
            lines += [f"### Win rate on {gname}: row beats column", ""]
            lines += ["| | " + " | ".join(controllers) + " |", "|---" * (len(controllers) + 1) + "|"]
            for a in controllers:
                cells = []
                for b in controllers:
                    if a == b:
                        cells.append("")
                        continue
                    cells.append(paired_wins(rows, a, b, lambda r, g=gstates: _group_value(r, g)).text(".0%"))
                lines.append(f"| {a} | " + " | ".join(cells) + " |")
            lines.append("")
    for key in grid_keys:
        values = sorted({r.get(key) for r in rows if r.get(key) is not None}, key=lambda v: (str(type(v)), v))
        fig, ax = plt.subplots(figsize=(5, 3))
        drawn = False
        for c in controllers:
            ivs = [
                median_ci(
                    [
                        _group_value(r, GROUPS["position IAE (x+y+z, m·s)"])
                        for r in rows
                        if r["controller"] == c and r.get(key) == v
                    ]
                )
                for v in values
            ]
            xs = [i for i, iv in enumerate(ivs) if iv.n]
            if not xs:
                continue
            drawn = True
            ax.errorbar(
                xs,
                [ivs[i].value for i in xs],
                yerr=[[ivs[i].value - ivs[i].low for i in xs], [ivs[i].high - ivs[i].value for i in xs]],
                marker="o",
                capsize=3,
                label=c,
            )
        if drawn:
            ax.set_xticks(range(len(values)), [_label(v) for v in values], fontsize=7)
            ax.set(xlabel=key[5:], ylabel="median position IAE, m·s")
            ax.legend(fontsize=7)
            name = f"figures/iae_vs_{_slug(key)}.png"
            _fig(fig, out / name)
            lines += ["", f"![median position IAE against {key[5:]}]({name})"]
        else:
            plt.close(fig)
    lines += ["", "Each run's folder `runs/<run-id>/run.json` holds the command that reruns it alone.", ""]
    path = out / "report.md"
    text = "\n".join(lines)
    write_atomic(path, text.encode())
    # The same content as a web page, figures by relative links (the study's report.html does the same).
    page = report_page(text, f"Campaign {spec.name}", controllers)
    write_atomic(out / "report.html", page.encode())
    write_atomic(out / "summary.md", "\n".join(summary_lines(rows, controllers, spec.name)).encode())
    return path


def summary_lines(rows: Sequence[Mapping[str, Any]], controllers: Sequence[str], name: str) -> list[str]:
    """A short Markdown block for a README: per controller, survival and the median position IAE, and
    the first controller's paired win rate against each of the others."""
    pos = GROUPS["position IAE (x+y+z, m·s)"]
    flying = [r for r in rows if r["status"] != "REFUSED"]
    lines = [
        f"Campaign `{name}`: {len(rows)} runs ({len(rows) - len(flying)} refused). Survival is the COMPLETE "
        "fraction (Wilson 95 % interval); the median position IAE (x+y+z, m·s) is over COMPLETE runs "
        "(bootstrap 95 % interval).",
        "",
        "| controller | survival | median position IAE |",
        "|---|---|---|",
    ]
    for c in controllers:
        rc = [r for r in flying if r["controller"] == c]
        sv = rate_ci(sum(_complete(r) for r in rc), len(rc))
        med = median_ci([_group_value(r, pos) for r in rc if _complete(r)])
        lines.append(f"| {c} | {sv.text('.1%')} | {med.text()} |")
    if len(controllers) > 1:
        a = controllers[0]
        wins = []
        for b in controllers[1:]:
            iv = paired_wins(rows, a, b, lambda r: _group_value(r, pos))
            wins.append(f"{iv.text('.0%')} against {b}")
        lines += ["", f"{a} has the lower position IAE in paired runs " + "; ".join(wins) + "."]
    return lines + [""]


_ORDER = ("x", "y", "z", "phi", "theta", "psi")


def _state_order(s: str) -> tuple[int, str]:
    return (_ORDER.index(s), s) if s in _ORDER else (len(_ORDER), s)


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in s).strip("_")
