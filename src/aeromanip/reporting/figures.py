"""Figures of the reproduction report, one function per figure of the paper's Figs. 4–15.

Each ``fig_*`` function takes the records of one scenario (``records[controller]``) and returns a
:class:`matplotlib.figure.Figure` built without pyplot: no global backend state, no display needed, and the
figures render with the Agg canvas whatever backend the user configured. :func:`save_figure` writes one
atomically (PNG, and SVG or PDF on request).

Every controller is drawn in its own style (:mod:`aeromanip.reporting.colors`); ``styles`` maps a record's
label to another style where one controller appears twice (``aeromanip plot`` of several runs). Legends sit
outside the axes, to the right of the figure, so that they never cover data. :func:`figure_set` lists the
figures of one scenario: every figure of :data:`FIGURES` for the main comparison, and the tracking figures
of :data:`ABLATION_FIGURES` again for ``lpv-mpc`` against its ablations.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from aeromanip.experiment.records import Record, write_atomic
from aeromanip.reporting.colors import (
    ControllerStyle,
    controller_color,
    controller_style,
    draw_order,
    is_main,
)

__all__ = [
    "FIGURES",
    "ABLATION_FIGURES",
    "FIGURE_FORMATS",
    "FigureSpec",
    "figure_set",
    "save_figure",
    "write_figures",
    "run_labels",
    "TUBE_WINDOW_S",
    "controller_color",
    "has_signal",
    "fig_path3d",
    "fig_position",
    "fig_attitude",
    "fig_joints",
    "fig_tube_attitude",
    "fig_tube_arm",
    "fig_force",
    "fig_torque",
    "save_png",
]

Records = Mapping[str, Record]

#: The paper shows the tubes over the first 15 s (Figs. 8–9).
TUBE_WINDOW_S = 15.0

_REF = {"color": "k", "linestyle": "--", "linewidth": 1.0, "zorder": 1.0}
Styles = Mapping[str, ControllerStyle] | None


def _style(name: str, styles: Styles) -> ControllerStyle:
    if styles is not None and name in styles:
        return styles[name]
    return controller_style(name)


def _line(name: str, styles: Styles, **over) -> dict:
    st = _style(name, styles)
    kw = {"color": st.color, "linestyle": st.linestyle, "linewidth": st.linewidth, "zorder": st.zorder}
    kw.update(over)
    return kw


def _figure(
    rows: int, cols: int = 1, *, height: float = 2.0, width: float = 7.0
) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(width * max(1, cols) ** 0.6, 0.6 + height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.asarray(fig.subplots(rows, cols, sharex=True, squeeze=False))
    return fig, axes


def _empty(fig_title: str, why: str) -> Figure:
    # A figure that says why there is nothing to show, instead of no file (the report links every figure).
    fig, axes = _figure(1, height=2.0)
    ax = axes[0, 0]
    ax.text(0.5, 0.5, why, ha="center", va="center", wrap=True, transform=ax.transAxes)
    ax.set_axis_off()
    fig.suptitle(fig_title)
    return fig


def has_signal(record: Record, name: str) -> bool:
    """True when ``record`` has signal ``name`` with at least one finite value.

    Parameters
    ----------
    record : Record
        The run.
    name : str
        Signal name (e.g. ``tube.attitude.nominal``).

    Returns
    -------
    bool
        Whether the signal is there with at least one finite value.
    """
    if name not in record.signals:
        return False
    a = record.signals[name]
    return a.dtype.kind in "fc" and bool(np.isfinite(a).any())


def _first(records: Records) -> Record:
    return next(iter(records.values()))


def _legend(fig: Figure) -> None:
    """One legend for the whole figure, outside the axes on the right (labels deduplicated)."""
    seen: dict[str, object] = {}
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if not lab.startswith("_"):
                seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside right upper", fontsize="small")


def _time_rows(
    records: Records,
    title: str,
    labels: list[str],
    actual: Callable[[Record], np.ndarray],
    reference: Callable[[Record], np.ndarray] | None,
    *,
    reference_per_controller: bool = False,
    ref_label: str = "reference",
    styles: Styles = None,
) -> Figure:
    """Rows of time plots: each controller's ``actual`` against ``reference`` (shared or per controller)."""
    if not records:
        return _empty(title, "no runs")
    fig, axes = _figure(len(labels))
    if reference is not None and not reference_per_controller:
        r0 = _first(records)
        ref = reference(r0)
        for i, ax in enumerate(axes[:, 0]):
            ax.plot(r0.t, ref[:, i], label=ref_label, **_REF)
    for name in draw_order(records):
        rec = records[name]
        y = actual(rec)
        for i, ax in enumerate(axes[:, 0]):
            ax.plot(rec.t, y[:, i], label=name, **_line(name, styles))
            if reference is not None and reference_per_controller:
                ax.plot(
                    rec.t,
                    reference(rec)[:, i],
                    label=f"{name} {ref_label}",
                    **_line(name, styles, linestyle=(0, (1, 1.5)), linewidth=0.9, alpha=0.8),
                )
    for ax, lab in zip(axes[:, 0], labels, strict=True):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t (s)")
    _legend(fig)
    fig.suptitle(title)
    return fig


# ------------------------------------------------------------------------------------------------
# Figs. 4/10, 5/11, 6/12, 7/13: tracking
# ------------------------------------------------------------------------------------------------
def fig_path3d(records: Records, scenario: str, styles: Styles = None) -> Figure:
    """3-D path of every controller against the reference path (Figs. 4 and 10).

    ``lpv-mpc`` is drawn last and widest, and the other paths half transparent, so no line hides it.

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    title = f"{scenario}: 3-D path vs reference (cf. Figs. 4, 10)"
    if not records:
        return _empty(title, "no runs")
    fig = Figure(figsize=(8.2, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    r0 = _first(records)
    ref = r0["ref.pos"]
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], label="reference", **_REF)
    order = draw_order(records)
    for name in order:
        p = records[name]["state.pos"]
        top = name == order[-1]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], label=name, **_line(name, styles, alpha=1.0 if top else 0.75))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    _legend(fig)
    fig.suptitle(title)
    return fig


def fig_position(records: Records, scenario: str, styles: Styles = None) -> Figure:
    """x, y, z against the reference (Figs. 5 and 11).

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    return _time_rows(
        records,
        f"{scenario}: position vs reference (cf. Figs. 5, 11)",
        ["x (m)", "y (m)", "z (m)"],
        lambda r: r["state.pos"],
        lambda r: r["ref.pos"],
        styles=styles,
    )


def fig_attitude(records: Records, scenario: str, styles: Styles = None) -> Figure:
    """φ, θ, ψ against each controller's own outer-loop attitude target η_r (Figs. 6 and 12).

    The target differs per controller (it comes out of each one's LMPC), so each is drawn dotted in the
    controller's colour; this is also the error the attitude IAE integrates.

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    return _time_rows(
        records,
        f"{scenario}: attitude vs the outer loop's target (cf. Figs. 6, 12)",
        ["φ (rad)", "θ (rad)", "ψ (rad)"],
        lambda r: r["state.euler"],
        lambda r: r["target.euler"],
        reference_per_controller=True,
        ref_label="target",
        styles=styles,
    )


def fig_joints(records: Records, scenario: str, styles: Styles = None) -> Figure:
    """q1..qn against the joint reference (Figs. 7 and 13).

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    n = _first(records).n_joints if records else 0
    return _time_rows(
        records,
        f"{scenario}: joint angles vs reference (cf. Figs. 7, 13)",
        [f"q{i + 1} (rad)" for i in range(n)],
        lambda r: r["state.q"],
        lambda r: r["ref.q"],
        styles=styles,
    )


def _run_columns(
    records: Records,
    title: str,
    ylabels: Sequence[str],
    draw: Callable[[str, Record], Callable[[Axes, int], None]],
) -> Figure:
    """One column of time axes per run, one row per entry of ``ylabels``: ``draw(label, record)`` gives
    the function that draws row ``i`` of that run's column on ``ax``; grid, labels, titles and the one
    legend are added here."""
    fig, axes = _figure(len(ylabels), len(records), height=1.8)
    for j, (name, rec) in enumerate(records.items()):
        row = draw(name, rec)
        for i, ax in enumerate(axes[:, j]):
            row(ax, i)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_ylabel(ylabels[i])
        axes[0, j].set_title(name)
        axes[-1, j].set_xlabel("t (s)")
    _legend(fig)
    fig.suptitle(title)
    return fig


# ------------------------------------------------------------------------------------------------
# Figs. 8–9: nominal and actual trajectories inside the tube
# ------------------------------------------------------------------------------------------------
def _tube_fig(
    records: Records,
    title: str,
    prefix: str,
    columns: Callable[[Record], slice],
    actual: Callable[[Record], np.ndarray],
    labels: Callable[[Record], list[str]],
    window: float,
    styles: Styles = None,
) -> Figure:
    names = [f"{prefix}.{k}" for k in ("nominal", "lo", "hi")]
    with_tube = {c: r for c, r in records.items() if all(has_signal(r, s) for s in names)}
    if not with_tube:
        why = (
            f"no tube data: {', '.join(records) or 'no run'} "
            f"{'has' if len(records) == 1 else 'have'} no finite {prefix}.* signals (not a tube controller)"
        )
        return _empty(f"{title} — no tube data", why)

    def draw(name: str, rec: Record) -> Callable[[Axes, int], None]:
        keep = rec.t <= window + 1e-9
        t = rec.t[keep]
        cols = columns(rec)
        nom, lo, hi = (rec[s][keep][:, cols] for s in names)
        act = actual(rec)[keep]

        def row(ax: Axes, i: int) -> None:
            # The paper's styling: tube filled, green lower and brown upper edge, nominal black, actual blue.
            ax.fill_between(t, lo[:, i], hi[:, i], color="tab:blue", alpha=0.18, linewidth=0, label="tube")
            ax.plot(t, lo[:, i], color="tab:green", linewidth=0.8)
            ax.plot(t, hi[:, i], color="tab:brown", linewidth=0.8)
            ax.plot(t, nom[:, i], color="k", linewidth=1.0, label="nominal")
            ax.plot(t, act[:, i], color=_style(name, styles).color, linewidth=1.0, label="actual")

        return row

    return _run_columns(with_tube, title, labels(_first(with_tube)), draw)


def fig_tube_attitude(
    records: Records, scenario: str, styles: Styles = None, window: float = TUBE_WINDOW_S
) -> Figure:
    """Nominal and actual p, q inside the attitude tube over 0–``window`` s (Fig. 8).

    Uses ``tube.attitude.{nominal,lo,hi}`` (the nominal prediction made one step earlier and the interval
    hull of its reachable set); controllers without them are left out, and a figure without any says so.

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).
    window : float, optional
        End of the time window shown, s.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    return _tube_fig(
        records,
        f"{scenario}: p, q in the attitude tube, 0–{window:g} s (cf. Fig. 8)",
        "tube.attitude",
        lambda r: slice(0, 2),
        lambda r: r["state.omega"][:, :2],
        lambda r: ["p (rad/s)", "q (rad/s)"],
        window,
        styles,
    )


def fig_tube_arm(
    records: Records, scenario: str, styles: Styles = None, window: float = TUBE_WINDOW_S
) -> Figure:
    """Nominal and actual q̇1..q̇n inside the arm tube over 0–``window`` s (Fig. 9).

    ``tube.arm.*`` are over [q, q̇]; the figure shows the q̇ half, as the paper does.

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).
    window : float, optional
        End of the time window shown, s.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    return _tube_fig(
        records,
        f"{scenario}: joint rates in the arm tube, 0–{window:g} s (cf. Fig. 9)",
        "tube.arm",
        lambda r: slice(r.n_joints, 2 * r.n_joints),
        lambda r: r["state.dq"],
        lambda r: [f"q̇{i + 1} (rad/s)" for i in range(r.n_joints)],
        window,
        styles,
    )


# ------------------------------------------------------------------------------------------------
# Figs. 14–15: UAV wrench against the estimated reaction wrench
# ------------------------------------------------------------------------------------------------
def _wrench_fig(
    records: Records,
    title: str,
    uav: Callable[[Record], np.ndarray],
    reaction: str,
    uav_label: str,
    unit: str,
    styles: Styles = None,
) -> Figure:
    if not records:
        return _empty(title, "no runs")

    def draw(name: str, rec: Record) -> Callable[[Axes, int], None]:
        u, r = uav(rec), rec[reaction]

        def row(ax: Axes, i: int) -> None:
            ax.plot(rec.t, u[:, i], color=_style(name, styles).color, linewidth=1.1, label=uav_label)
            ax.plot(rec.t, r[:, i], color="k", linewidth=0.9, linestyle="--", label="reaction (RNE estimate)")

        return row

    return _run_columns(records, title, [f"{a} ({unit})" for a in "xyz"], draw)


def _uav_force(rec: Record) -> np.ndarray:
    # The UAV's own force is [0, 0, f_z] in the body frame, the frame of the reaction force estimate.
    f = np.zeros((rec.t.size, 3))
    f[:, 2] = rec["applied.f_z"]
    return f


def fig_force(records: Records, scenario: str, styles: Styles = None) -> Figure:
    """UAV force (body frame, [0, 0, f_z] acting) against the estimated arm reaction force (Fig. 14).

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    return _wrench_fig(
        records,
        f"{scenario}: UAV force vs estimated reaction force, body frame (cf. Fig. 14)",
        _uav_force,
        "reaction.force",
        "UAV force [0, 0, f_z] (acting)",
        "N",
        styles,
    )


def fig_torque(records: Records, scenario: str, styles: Styles = None) -> Figure:
    """UAV torque (body frame, acting) against the estimated arm reaction torque (Fig. 15).

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name (the figure's title).
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state).
    """
    return _wrench_fig(
        records,
        f"{scenario}: UAV torque vs estimated reaction torque, body frame (cf. Fig. 15)",
        lambda r: r["applied.tau"],
        "reaction.torque",
        "UAV torque (acting)",
        "N·m",
        styles,
    )


#: file stem -> (figure function, caption, the paper's figures for scenario 1 / scenario 2).
FIGURES: dict[str, tuple[Callable[[Records, str], Figure], str, str]] = {
    "path3d": (fig_path3d, "3-D path vs reference", "Figs. 4 / 10"),
    "position": (fig_position, "position x, y, z vs reference", "Figs. 5 / 11"),
    "attitude": (fig_attitude, "attitude φ, θ, ψ vs the outer loop's target η_r", "Figs. 6 / 12"),
    "joints": (fig_joints, "joint angles vs reference", "Figs. 7 / 13"),
    "tube-attitude": (fig_tube_attitude, "nominal and actual p, q in the attitude tube (0–15 s)", "Fig. 8"),
    "tube-arm": (fig_tube_arm, "nominal and actual q̇ in the arm tube (0–15 s)", "Fig. 9"),
    "force": (fig_force, "UAV force vs estimated reaction force", "Fig. 14"),
    "torque": (fig_torque, "UAV torque vs estimated reaction torque", "Fig. 15"),
}


#: The figures drawn a second time for ``lpv-mpc`` against its ablations (the tracking figures).
ABLATION_FIGURES = ("path3d", "position", "attitude", "joints")
#: The file formats :func:`save_figure` writes (PNG always; SVG and PDF on request).
FIGURE_FORMATS = ("png", "svg", "pdf")


@dataclass(frozen=True)
class FigureSpec:
    """One figure of a scenario.

    Attributes
    ----------
    scenario : str
        The scenario's name (the figure's title).
    stem : str
        Key of :data:`FIGURES`.
    group : str
        ``"main"`` (the headline comparison) or ``"ablations"``.
    controllers : tuple of str
        The records it draws, in order.
    caption : str
        The caption, from :data:`FIGURES`.
    paper : str
        The paper's figures it corresponds to, from :data:`FIGURES`.
    """

    scenario: str
    stem: str
    group: str
    controllers: tuple[str, ...]
    caption: str
    paper: str

    @property
    def file_stem(self) -> str:
        """``<scenario>-<stem>`` for the main figures, ``<scenario>-<stem>-ablations`` for the others."""
        return f"{self.scenario}-{self.stem}" + ("" if self.group == "main" else "-ablations")

    def draw(self, records: Records, styles: Styles = None) -> Figure:
        """The figure from ``records`` (those of :attr:`controllers` that are present).

        Parameters
        ----------
        records : Mapping of str to Record
            ``records[label]``: the runs of the scenario; labels not in :attr:`controllers` are ignored.
        styles : Mapping of str to ControllerStyle or None, optional
            Label -> style where a label's own controller style is not wanted (None: each label's own).

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        fn = FIGURES[self.stem][0]
        return fn({c: records[c] for c in self.controllers if c in records}, self.scenario, styles)


def figure_set(
    controllers: Sequence[str], scenario: str, main: Callable[[str], bool] = is_main
) -> list[FigureSpec]:
    """The figures of ``scenario`` for runs labelled ``controllers``.

    Every figure of :data:`FIGURES` shows the main comparison (the controllers of
    :data:`~aeromanip.reporting.colors.MAIN_CONTROLLERS`; all of them when none is); where other
    controllers ran, the :data:`ABLATION_FIGURES` show them again beside ``lpv-mpc`` (when it ran).
    ``main`` says which labels belong to the headline comparison.

    Parameters
    ----------
    controllers : sequence of str
        Labels of the runs, in drawing order.
    scenario : str
        The scenario's name.
    main : callable, optional
        Label -> whether it belongs to the headline comparison.

    Returns
    -------
    list of FigureSpec
        The main figures in the order of :data:`FIGURES`, then the ablation figures.
    """
    head = [c for c in controllers if main(c)]
    rest = [c for c in controllers if not main(c)]
    if not head:
        head, rest = list(controllers), []
    specs = [FigureSpec(scenario, k, "main", tuple(head), cap, ppr) for k, (_, cap, ppr) in FIGURES.items()]
    if rest:
        abl = tuple((["lpv-mpc"] if "lpv-mpc" in controllers else []) + rest)
        for k in ABLATION_FIGURES:
            _, cap, ppr = FIGURES[k]
            specs.append(FigureSpec(scenario, k, "ablations", abl, f"{cap} (ablations)", ppr))
    return specs


def save_figure(
    fig: Figure, path: str | Path, formats: Sequence[str] = ("png",), dpi: int = 110
) -> list[Path]:
    """Write ``fig`` once per format, atomically, beside ``path`` with the format's suffix.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (rendered with Agg, or matplotlib's SVG/PDF backends).
    path : str or Path
        The file; its suffix is replaced by each format's.
    formats : sequence of str, optional
        Some of :data:`FIGURE_FORMATS`.
    dpi : int, optional
        Resolution of the PNG, dots per inch.

    Returns
    -------
    list of Path
        The written files, in the order of ``formats``.

    Raises
    ------
    ValueError
        A format not in :data:`FIGURE_FORMATS`.
    """
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad:
        raise ValueError(f"figure format {bad[0]!r}: expected one of {', '.join(FIGURE_FORMATS)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)  # whatever canvas the figure had, render with Agg (savefig switches for svg/pdf)
    out = []
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=_METADATA[fmt])
        target = path.with_suffix(f".{fmt}")
        write_atomic(target, buf.getvalue())
        out.append(target)
    return out


# Fixed metadata: the files of equal figures are equal (no creation date, no software version stamp).
_METADATA = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None}, "pdf": {"CreationDate": None}}


def save_png(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Render ``fig`` with Agg and write it to ``path`` atomically as PNG (:func:`save_figure`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        The file; its suffix is replaced by ``.png``.
    dpi : int, optional
        Resolution, dots per inch.

    Returns
    -------
    Path
        The written file.
    """
    return save_figure(fig, path, ("png",), dpi)[0]


def run_labels(records: Sequence[Record]) -> list[str]:
    """Labels of runs to overlay: the controller, with the scenario and seed where that is not unique.

    Parameters
    ----------
    records : sequence of Record
        The runs, in order.

    Returns
    -------
    list of str
        One distinct label per run, in order (a ``'`` appended while a label repeats).
    """
    base = [r.meta.controller or "run" for r in records]
    labels = []
    for r, b in zip(records, base):
        label = b if base.count(b) == 1 else f"{b} ({r.meta.scenario}, seed {r.meta.seed})"
        while label in labels:
            label += "'"
        labels.append(label)
    return labels


def write_figures(
    records: Records,
    scenario: str,
    out_dir: str | Path,
    formats: Sequence[str] = ("png",),
    styles: Styles = None,
    main: Callable[[str], bool] = is_main,
) -> list[tuple[FigureSpec, list[Path]]]:
    """Draw :func:`figure_set` of ``records`` and write each figure as ``out_dir/<file_stem>.<format>``.

    Parameters
    ----------
    records : Mapping of str to Record
        ``records[label]``: the runs of one scenario.
    scenario : str
        The scenario's name.
    out_dir : str or Path
        Folder of the figure files (created).
    formats : sequence of str, optional
        Some of :data:`FIGURE_FORMATS`.
    styles : Mapping of str to ControllerStyle or None, optional
        Label -> style where a label's own controller style is not wanted (None: each label's own).
    main : callable, optional
        Label -> whether it belongs to the headline comparison.

    Returns
    -------
    list of (FigureSpec, list of Path)
        (figure, written files) in the order of :func:`figure_set`.
    """
    out = []
    for spec in figure_set(list(records), scenario, main):
        fig = spec.draw(records, styles)
        out.append((spec, save_figure(fig, Path(out_dir) / f"{spec.file_stem}.png", formats)))
    return out
