"""One look per controller, shared by the figures, the videos and the HTML report.

The main comparison (:data:`MAIN_CONTROLLERS`) gets solid lines in distinct, colour-blind-safe hues (the
Okabe–Ito palette); ablations (``lpv-mpc-*``, ``ertf-*``, ``nmpc-converged``) get dashed or dotted lines, so
that a headline figure and an ablation figure can never be confused. A controller the project does not know
gets a hue from a fixed cycle chosen by its name, the same in every run."""

from __future__ import annotations

import zlib
from collections.abc import Iterable
from dataclasses import dataclass

from matplotlib.colors import to_rgb

__all__ = [
    "MAIN_CONTROLLERS",
    "CYCLE_COLORS",
    "ControllerStyle",
    "controller_style",
    "controller_color",
    "controller_rgba",
    "is_main",
    "split_main",
    "draw_order",
]

#: The headline comparison, in the order figures and tables list them: ours, the paper's baseline, the
#: practitioner's geometric controller and the whole-body NMPC peer (where registered).
MAIN_CONTROLLERS = ("lpv-mpc", "ertf", "geometric", "nmpc")

_MAIN = {
    "lpv-mpc": "#0072B2",  # blue
    "ertf": "#D55E00",  # vermillion
    "geometric": "#009E73",  # bluish green
    "nmpc": "#CC79A7",  # reddish purple
}
_ABLATION = {
    "lpv-mpc-notube": ("#E69F00", "--"),  # orange
    "lpv-mpc-exact": ("#56B4E9", "-."),  # sky blue
    "lpv-mpc-nolag": ("#6A3D9A", ":"),  # purple
    "lpv-mpc-noterminal": ("#F0E442", (0, (5, 1, 1, 1, 1, 1))),  # yellow
    "ertf-fd": ("#D55E00", "--"),  # ertf's vermillion, dashed
    "ertf-qs": ("#D55E00", ":"),
    "ertf-terminal": ("#8C564B", "-."),  # brown
    "ertf-noterminal": ("#8C564B", ":"),
    "nmpc-converged": ("#CC79A7", "--"),  # nmpc's reddish purple, dashed
}
#: Colours of labels without a fixed style (and of repeated runs of one controller in one figure).
CYCLE_COLORS = _CYCLE = ("#999999", "#8C564B", "#17BECF", "#BCBD22", "#F0E442")
_DASHES = ("--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))


@dataclass(frozen=True)
class ControllerStyle:
    """How one controller is drawn.

    Attributes
    ----------
    color : str
        Hex colour ``#RRGGBB``.
    linestyle : str or tuple
        Matplotlib line style (``"-"`` for the main comparison, dashes for ablations).
    linewidth : float
        Line width, points.
    zorder : float
        Drawing order (``lpv-mpc`` on top, so that the other lines never hide it).
    main : bool
        True for a controller of :data:`MAIN_CONTROLLERS`.
    """

    color: str
    linestyle: str | tuple
    linewidth: float
    zorder: float
    main: bool


def is_main(name: str) -> bool:
    """True when ``name`` belongs to the headline comparison (:data:`MAIN_CONTROLLERS`).

    Parameters
    ----------
    name : str
        Controller name.

    Returns
    -------
    bool
        Whether ``name`` is in :data:`MAIN_CONTROLLERS`.
    """
    return name in MAIN_CONTROLLERS


def _hashed(name: str, options: tuple) -> object:
    return options[zlib.crc32(name.encode()) % len(options)]


def controller_style(name: str) -> ControllerStyle:
    """The style of controller ``name`` (fixed for the project's controllers, derived from the name else).

    Parameters
    ----------
    name : str
        Controller name (or any run label).

    Returns
    -------
    ControllerStyle
        Colour, line style, width, z-order and whether it is a main controller; the same for the same
        name in every run.
    """
    if name in _MAIN:
        rank = MAIN_CONTROLLERS.index(name)
        return ControllerStyle(_MAIN[name], "-", 1.6 if rank == 0 else 1.2, 3.0 - 0.1 * rank, True)
    if name in _ABLATION:
        color, dash = _ABLATION[name]
        return ControllerStyle(color, dash, 1.3, 2.0, False)
    return ControllerStyle(str(_hashed(name, _CYCLE)), _hashed(name + "/", _DASHES), 1.2, 1.5, False)


def controller_color(name: str) -> str:
    """The hex colour ``#RRGGBB`` of controller ``name``.

    Parameters
    ----------
    name : str
        Controller name.

    Returns
    -------
    str
        Hex colour ``#RRGGBB``.
    """
    return controller_style(name).color


def controller_rgba(name: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """The colour of controller ``name`` as RGBA in [0, 1] (MuJoCo geoms).

    Parameters
    ----------
    name : str
        Controller name.
    alpha : float, optional
        Opacity in [0, 1].

    Returns
    -------
    tuple of float
        ``(r, g, b, a)``, each in [0, 1].
    """
    r, g, b = to_rgb(controller_color(name))
    return (r, g, b, float(alpha))


def split_main(names: Iterable[str]) -> tuple[list[str], list[str]]:
    """(main comparison, the others), each in the order given.

    Parameters
    ----------
    names : iterable of str
        Controller names.

    Returns
    -------
    main : list of str
        The names in :data:`MAIN_CONTROLLERS`.
    others : list of str
        The rest.
    """
    names = list(names)
    return [n for n in names if is_main(n)], [n for n in names if not is_main(n)]


def draw_order(names: Iterable[str]) -> list[str]:
    """``names`` sorted so the controller with the highest z-order is drawn last (ties keep their order).

    Parameters
    ----------
    names : iterable of str
        Controller names.

    Returns
    -------
    list of str
        The names in drawing order.
    """
    return sorted(names, key=lambda n: controller_style(n).zorder)
