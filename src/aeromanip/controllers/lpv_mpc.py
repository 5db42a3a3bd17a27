"""The paper's controller (Algorithm 1) and its ablations, assembled as cascades.

- ``lpv-mpc``: LMPC (20 Hz) → f_z and attitude references (19)-(21) with the model's reaction-force terms
  M_f, f̄ → tube LPV-MPC attitude (40 Hz) and tube LPV-MPC arm (40 Hz), scheduled on the measured signals.
- ``lpv-mpc-notube``: the same with nominal LPV-MPCs (no tightening by reachable sets).
- ``lpv-mpc-exact`` / the ``coupling`` argument: the model without the paper's base-acceleration
  approximation (``"exact"``) or with it (``"paper"``).
- ``lpv-mpc-nolag``: the attitude model without the rotor-lag state (``controller.actuator_lag``).

Scheduling signals in the order of Algorithm 1: f_z is the outer loop's output of this step (known before
the attitude and arm problems). The accelerations come from the partner controller's nominal plan: the
arm's terms use the ω̇ the attitude MPC just planned for this period (it runs first), and the attitude's
QP takes τ̄ at the q̈ the arm MPC planned one step earlier for this period. Once the arm has planned
this period, the attitude torque is settled on that plan (:meth:`AttitudeTubeMPC.settle`, step 5 of the
cascade): the same planned mean input, τ̄ at the arm's new q̈. Measured on ``paper-s1`` (15 s), the
attitude tube's containment goes from 86.1 % to 91.7 % with that step alone, and to 99.5 % with the
rotor-lag model as well (``benchmarks/tube_diagnostics.py --only ablation``). Backward differences of the
measured ω and q̇ (what the ERTF baseline uses, as its definition says) feed a one-period-delayed
inertial reaction back into each loop: measured on ``paper-s1``, the arm then saturates at ±5 N·m from
the first second and the run diverges within 4 s (the ``geometric`` baseline meets the same loop and uses
ω̇ = 0 in its computed torque). The reaction-force terms of the attitude reference are the quasi-static ones
(ω̇ = q̈ = 0), as for the ``geometric`` baseline: with the measured accelerations the reference closes a
loop through the arm's inertial reaction that oscillates (see ``ModelReactionForce``).
"""

from __future__ import annotations

from aeromanip.controllers.arm import ArmTubeMPC
from aeromanip.controllers.attitude import AttitudeTubeMPC
from aeromanip.controllers.base import ModelReactionForce, OuterLoop
from aeromanip.controllers.baselines.geometric import ReactionWrenchMemo
from aeromanip.controllers.cascade import Cascade
from aeromanip.modelling import UAMModel
from aeromanip.params import Config

__all__ = ["make_lpv_mpc"]


def make_lpv_mpc(
    cfg: Config,
    *,
    tube: bool = True,
    coupling: str = "paper",
    actuator_lag: bool | None = None,
    settle: bool = True,
    name: str = "lpv-mpc",
) -> Cascade:
    """Build Algorithm 1 with tube (``tube=True``) or nominal LPV-MPCs on the ``coupling`` model, the
    attitude model with the rotor lag or without (``actuator_lag``; None: ``controller.actuator_lag``),
    and the attitude torque settled on the arm's plan of the period or not (``settle``)."""
    model = ReactionWrenchMemo(UAMModel(cfg.uam, coupling=coupling))
    outer = OuterLoop(cfg, ModelReactionForce(model, use_accelerations=False))
    attitude = AttitudeTubeMPC(cfg, model, tube=tube, actuator_lag=actuator_lag)
    arm = ArmTubeMPC(cfg, model, tube=tube)
    # Coupling accelerations from the partner's nominal plan, not from differentiated measurements.
    attitude.ddq_source = arm.planned_ddq
    arm.domega_source = attitude.planned_domega

    def settled(s, sig):
        return attitude.settle(s, sig, arm.current_ddq())

    return Cascade(outer, attitude, arm, model, cfg, name=name, settle=settled if settle else None)
