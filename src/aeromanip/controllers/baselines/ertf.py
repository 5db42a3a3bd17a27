"""The ERTF baseline: estimate the reaction, treat it as a measured disturbance.

Same cascade, rates, horizons, weights and constraints as ``lpv-mpc``; only the model differs:

- the reaction force and torque are estimated each step by recursive Newton-Euler from the measured
  q, q̇, ω, the backward-difference q̈ and ω̇, and the thrust f_z, and held constant over the horizon;
- the attitude MPC uses the rigid UAV model alone (u = τ + τ_rea with τ_rea the held estimate), nominal
  (no tube);
- the arm MPC uses the fixed-base arm model (base at rest under gravity), nominal;
- the attitude reference uses the estimated reaction force as f̄ with M_f = 0 (no dependence on f_z is
  modelled; the estimate is evaluated at the last applied thrust).
"""

from __future__ import annotations

import numpy as np

from aeromanip.controllers.arm import ArmTubeMPC, arm_design
from aeromanip.controllers.attitude import AttitudeTubeMPC, attitude_design
from aeromanip.controllers.cascade import Cascade
from aeromanip.controllers.contracts import AttitudeTarget, CouplingSignals, LoopInfo, ReactionForceTerms
from aeromanip.controllers.outer import OuterLoop
from aeromanip.controllers.reaction import ReactionWrenchMemo
from aeromanip.modelling import UAMModel
from aeromanip.params import Config
from aeromanip.types import State

__all__ = ["make_ertf", "RNEReactionForce"]


class RNEReactionForce:
    """Reaction-force terms for the attitude reference: M_f = 0, f̄ = RNE estimate at the last thrust."""

    def __init__(self, model, f_hover: float):
        self.model, self.f_hover = model, f_hover
        self.f_z = f_hover

    def reset(self) -> None:
        self.f_z = self.f_hover

    def __call__(self, state: State, ddq: np.ndarray, domega: np.ndarray) -> ReactionForceTerms:
        f_rea, _ = self.model.reaction_wrench(state, ddq, domega, self.f_z)
        return ReactionForceTerms(M_f=np.zeros(3), f_bar=f_rea)


class _ThrustTap:
    """The attitude loop, telling the reaction-force estimate which thrust was applied."""

    def __init__(self, loop: AttitudeTubeMPC, force: RNEReactionForce):
        self.loop, self.force, self.dt = loop, force, loop.dt

    def reset(self) -> None:
        self.loop.reset()
        self.force.reset()

    def __call__(
        self, t: float, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        self.force.f_z = sig.f_z
        return self.loop(t, state, target, sig)


def make_ertf(cfg: Config) -> Cascade:
    """Build the ERTF baseline cascade."""
    model = ReactionWrenchMemo(UAMModel(cfg.uam, coupling="exact"))
    force = RNEReactionForce(model, cfg.uam.m_total * cfg.uam.gravity)
    outer = OuterLoop(cfg, force)
    # Without the rotor-lag model: with it (controller.actuator_lag) this baseline diverges on both
    # paper scenarios (docs/controllers.md).
    attitude = _ThrustTap(
        AttitudeTubeMPC(cfg, model, attitude_design(cfg, model, rigid=True, lag=None), tube=False), force
    )
    arm = ArmTubeMPC(cfg, model, arm_design(cfg, model, fixed_base=True), tube=False)
    return Cascade(outer, attitude, arm, model, cfg, name="ertf")
