"""Tube-based LPV-MPC, one implementation for the attitude and the arm.

* :mod:`~aeromanip.controllers.tube.design` — offline: gain, terminal weight, rate bounds, terminal set;
* :mod:`~aeromanip.controllers.tube.mpc` — online: one MPC step on a finished design;
* :mod:`~aeromanip.controllers.tube.kernel` — the per-step arithmetic (compiled C with a NumPy reference).
"""

from aeromanip.controllers.tube.design import (
    TubeDesign,
    TubeDesignError,
    design_tube,
    lqr_gain,
    matched_gain,
    rate_bound,
    terminal_constraints,
)
from aeromanip.controllers.tube.mpc import TERMINAL_CHECK_TOL, TubeLPVMPC, TubeStep

__all__ = [
    "TubeDesign",
    "TubeDesignError",
    "design_tube",
    "lqr_gain",
    "matched_gain",
    "rate_bound",
    "terminal_constraints",
    "TERMINAL_CHECK_TOL",
    "TubeLPVMPC",
    "TubeStep",
]
