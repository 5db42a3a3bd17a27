"""Metrics of closed-loop records: IAE, RMSE, max error, constraint violations, timing (Table III)."""

from aeromanip.metrics.tracking import (
    ConstraintViolations,
    Metrics,
    TimingStats,
    compute_metrics,
    constraint_violations,
    iae,
    max_abs,
    rmse,
    tracking_errors,
)

__all__ = [
    "iae",
    "rmse",
    "max_abs",
    "tracking_errors",
    "TimingStats",
    "ConstraintViolations",
    "constraint_violations",
    "Metrics",
    "compute_metrics",
]
