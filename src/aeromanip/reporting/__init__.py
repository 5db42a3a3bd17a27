"""Figures, tables and the paper reproduction report (``aeromanip reproduce``) built from run records."""

from aeromanip.reporting.figures import FIGURES, save_png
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
    "save_png",
    "PAPER_IAE",
    "iae_table",
    "ranking_table",
    "timing_table",
]
