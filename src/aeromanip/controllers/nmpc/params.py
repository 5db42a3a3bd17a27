"""Settings of the whole-body NMPC: the ``[controller.nmpc]`` table of a configuration.

Weights are diagonal entries of the quadratic costs ``0.5 Σ w_i r_i²`` that Crocoddyl integrates over each
node (times the node spacing); a scalar weight applies to every entry of its group. The defaults were chosen
on the tuning scenario ``tune-steps`` (hover with position, yaw and joint steps), never on the evaluation
scenarios, by ``benchmarks/tune_nmpc.py`` (its docstring states the rule; ``docs/nmpc.md`` has the numbers).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aeromanip.params import ConfigError, _diag, _integer, _number, _reject_unknown, _ro, _table

__all__ = ["NMPCParams", "INTEGRATORS"]

#: Discretisations of the continuous dynamics between nodes (Crocoddyl's integrated action models).
INTEGRATORS = ("euler", "rk4")


@dataclass(frozen=True)
class NMPCParams:
    """Whole-body NMPC settings.

    Attributes
    ----------
    horizon : number of shooting intervals N.  node_dt : their spacing, s.
    period : how often the NMPC solves, s (a whole multiple of the cascades' base control period; the
        command is held in between).
    iterations : Box-FDDP iterations per step of ``nmpc`` (real-time iteration style: warm-started from the
        shifted previous solution).
    max_iterations, tolerance : ``nmpc-converged`` iterates until Crocoddyl's stopping criterion is below
        ``tolerance`` or ``max_iterations`` are spent.
    integrator : ``"euler"`` (symplectic Euler) or ``"rk4"``.
    w_pos : (3,) position, 1/m².  w_vel : (3,) velocity (body frame), s²/m².
    w_rot : (3,) attitude residual (log of R_refᵀ R: roll, pitch, yaw about body axes), 1/rad²; the
        reference is level at the scenario's yaw.  w_omega : (3,) body rates, s²/rad².
    w_q : (n,) joint angles, 1/rad².  w_dq : (n,) joint rates, s²/rad².
    w_thrust : rotor thrust deviation from the hover share, 1/N².  w_tau_arm : joint torque, 1/(N·m)².
    w_limits : quadratic barrier on the joint angle and rate limits of the UAM.
    terminal_weight : factor on the state weights at the last node.
    """

    horizon: int = 20
    node_dt: float = 0.025
    period: float = 0.025
    iterations: int = 1
    max_iterations: int = 50
    tolerance: float = 1e-8
    integrator: str = "euler"
    w_pos: np.ndarray = field(default_factory=lambda: _ro([60.0, 60.0, 60.0]))
    w_vel: np.ndarray = field(default_factory=lambda: _ro([6.0, 6.0, 6.0]))
    w_rot: np.ndarray = field(default_factory=lambda: _ro([10.0, 10.0, 20.0]))
    w_omega: np.ndarray = field(default_factory=lambda: _ro([2.0, 2.0, 2.0]))
    w_q: np.ndarray = field(default_factory=lambda: _ro([200.0, 200.0, 200.0]))
    w_dq: np.ndarray = field(default_factory=lambda: _ro([0.5, 0.5, 0.5]))
    w_thrust: float = 0.01
    w_tau_arm: float = 0.1
    w_limits: float = 100.0
    terminal_weight: float = 10.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str, n_joints: int) -> NMPCParams:
        """Parse ``[controller.nmpc]`` (``d``) for an arm of ``n_joints`` joints.

        Raises
        ------
        ConfigError : a wrong field (the message names it and what is expected).
        """
        d = _table(d, path)
        names = {f for f in cls.__dataclass_fields__}
        _reject_unknown(d, names, path)
        dflt = cls()

        def vec(name: str, n: int) -> np.ndarray:
            raw = d.get(name, float(getattr(dflt, name)[0]) if n != 3 else list(getattr(dflt, name)))
            return _diag(raw, f"{path}.{name}", n, positive=False)

        integrator = d.get("integrator", dflt.integrator)
        if integrator not in INTEGRATORS:
            raise ConfigError(f"{path}.integrator", f"one of {list(INTEGRATORS)}", integrator)
        return cls(
            horizon=_integer(d.get("horizon", dflt.horizon), f"{path}.horizon"),
            node_dt=_number(d.get("node_dt", dflt.node_dt), f"{path}.node_dt", positive=True, unit="s"),
            period=_number(d.get("period", dflt.period), f"{path}.period", positive=True, unit="s"),
            iterations=_integer(d.get("iterations", dflt.iterations), f"{path}.iterations"),
            max_iterations=_integer(d.get("max_iterations", dflt.max_iterations), f"{path}.max_iterations"),
            tolerance=_number(d.get("tolerance", dflt.tolerance), f"{path}.tolerance", positive=True),
            integrator=str(integrator),
            w_pos=vec("w_pos", 3),
            w_vel=vec("w_vel", 3),
            w_rot=vec("w_rot", 3),
            w_omega=vec("w_omega", 3),
            w_q=vec("w_q", n_joints),
            w_dq=vec("w_dq", n_joints),
            w_thrust=_number(d.get("w_thrust", dflt.w_thrust), f"{path}.w_thrust", nonneg=True),
            w_tau_arm=_number(d.get("w_tau_arm", dflt.w_tau_arm), f"{path}.w_tau_arm", nonneg=True),
            w_limits=_number(d.get("w_limits", dflt.w_limits), f"{path}.w_limits", nonneg=True),
            terminal_weight=_number(
                d.get("terminal_weight", dflt.terminal_weight), f"{path}.terminal_weight", nonneg=True
            ),
        )
