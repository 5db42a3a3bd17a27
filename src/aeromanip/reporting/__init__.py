"""Figures, tables, videos and the paper reproduction report (``aeromanip reproduce``) built from run records.

Videos (:mod:`aeromanip.reporting.video`) import MuJoCo's renderer: import that module yourself.
"""

from aeromanip.reporting.colors import MAIN_CONTROLLERS, controller_style
from aeromanip.reporting.figures import FIGURES, figure_set, save_figure, save_png, write_figures
from aeromanip.reporting.report import (
    PAPER_CONTROLLERS,
    PAPER_SCENARIOS,
    QUICK_DURATION_S,
    ReproduceOptions,
    ReproduceResult,
    RunOutcome,
    render_report,
    reproduce,
)
from aeromanip.reporting.tables import PAPER_IAE, iae_table, ranking_table, timing_table

__all__ = [
    "reproduce",
    "ReproduceOptions",
    "ReproduceResult",
    "RunOutcome",
    "render_report",
    "PAPER_SCENARIOS",
    "PAPER_CONTROLLERS",
    "QUICK_DURATION_S",
    "FIGURES",
    "figure_set",
    "write_figures",
    "save_figure",
    "save_png",
    "MAIN_CONTROLLERS",
    "controller_style",
    "PAPER_IAE",
    "iae_table",
    "ranking_table",
    "timing_table",
]
