"""Settings of the whole-body NMPC: the ``[controller.nmpc]`` table of a configuration.

Weights are diagonal entries of the quadratic costs ``0.5 Σ w_i r_i²`` that Crocoddyl integrates over each
node (times the node spacing); a scalar weight applies to every entry of its group. The weights of the
``paper`` configuration are chosen by the project's tuning rule on the tuning scenario, never on the
evaluation scenarios (``aeromanip tune nmpc``, :mod:`aeromanip.tuning`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeromanip.params import Context, choice, diagonal, integer, number, parse, section, setting

__all__ = ["NMPCParams", "INTEGRATORS"]

#: Discretisations of the continuous dynamics between nodes (Crocoddyl's integrated action models).
INTEGRATORS = ("euler", "rk4")


def _joints(ctx: Context) -> int:
    return ctx.n_joints


@section
@dataclass(frozen=True)
class NMPCParams:
    """Whole-body NMPC settings (``[controller.nmpc]``).

    The attitude residual is the log of R_refᵀ R (roll, pitch, yaw about body axes), the reference level at
    the scenario's yaw; velocities are in the body frame.
    """

    horizon: int = setting(20, integer(), "number of shooting intervals N")
    node_dt: float = setting(0.025, number(positive=True, unit="s"), "spacing of the nodes", unit="s")
    period: float = setting(
        0.025,
        number(positive=True, unit="s"),
        "how often the NMPC solves (a whole multiple of the base control period; held in between)",
        unit="s",
    )
    iterations: int = setting(
        1, integer(), "Box-FDDP iterations per step of nmpc (warm-started from the shifted solution)"
    )
    max_iterations: int = setting(50, integer(), "iteration cap of nmpc-converged")
    tolerance: float = setting(
        1e-8,
        number(positive=True),
        "tolerance of nmpc-converged: it stops when Crocoddyl's stopping criterion is below this",
    )
    line_search_steps: int = setting(
        5,
        integer(),
        "step lengths nmpc's line search tries: 1, 1/2, ..., 2^-(n-1) (nmpc-converged: Crocoddyl's 10)",
    )
    integrator: str = setting("euler", choice(*INTEGRATORS), "discretisation: symplectic Euler or RK4")
    w_pos: np.ndarray = setting(
        [60.0, 60.0, 60.0], diagonal(3, positive=False), "position weight", unit="1/m^2"
    )
    w_vel: np.ndarray = setting(
        [6.0, 6.0, 6.0], diagonal(3, positive=False), "velocity weight", unit="s^2/m^2"
    )
    w_rot: np.ndarray = setting(
        [10.0, 10.0, 20.0], diagonal(3, positive=False), "attitude residual weight", unit="1/rad^2"
    )
    w_omega: np.ndarray = setting(
        [2.0, 2.0, 2.0], diagonal(3, positive=False), "body rate weight", unit="s^2/rad^2"
    )
    w_q: np.ndarray = setting(200.0, diagonal(_joints, positive=False), "joint angle weight", unit="1/rad^2")
    w_dq: np.ndarray = setting(0.5, diagonal(_joints, positive=False), "joint rate weight", unit="s^2/rad^2")
    w_thrust: float = setting(
        0.01, number(nonneg=True), "rotor thrust deviation from the hover share", unit="1/N^2"
    )
    w_tau_arm: float = setting(0.1, number(nonneg=True), "joint torque weight", unit="1/(N m)^2")
    w_limits: float = setting(
        100.0, number(nonneg=True), "quadratic barrier on the joint angle and rate limits of the UAM"
    )
    terminal_weight: float = setting(
        10.0, number(nonneg=True), "factor on the state weights at the last node"
    )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str, n_joints: int) -> NMPCParams:
        """Parse ``[controller.nmpc]`` (``d``) for an arm of ``n_joints`` joints.

        Parameters
        ----------
        d : mapping of str to object
            The table.
        path : str
            Its dotted path, for error messages (e.g. ``"controller.nmpc"``).
        n_joints : int
            Number of arm joints (the size of ``w_q`` and ``w_dq``).

        Returns
        -------
        NMPCParams
            The settings.

        Raises
        ------
        ConfigError
            A wrong field (the message names it and what is expected).
        """
        return parse(cls, d, path, Context(n_joints))
