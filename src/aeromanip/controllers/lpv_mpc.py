"""The paper's controller (Algorithm 1) and its ablations, assembled as cascades.

- ``lpv-mpc``: LMPC (20 Hz) → f_z and attitude references (19)-(21) with the model's reaction-force terms
  M_f, f̄ → tube LPV-MPC attitude (40 Hz) and tube LPV-MPC arm (40 Hz), scheduled on the measured signals.
- ``lpv-mpc-notube``: no tightening by reachable sets (the terminal constraint x̃(N) ∈ X_f kept).
- ``lpv-mpc-noterminal``: the tubes without the terminal constraint.
- ``lpv-mpc-exact`` / the ``coupling`` argument: the model without the paper's base-acceleration
  approximation (``"exact"``) or with it (``"paper"``).
- ``lpv-mpc-nolag``: the attitude model without the rotor-lag state (``controller.actuator_lag``).

Scheduling signals in the order of Algorithm 1: f_z is the outer loop's output of this step (known before
the attitude and arm problems). The accelerations come from the partner controller's nominal plan: the
arm's terms use the ω̇ the attitude MPC just planned for this period (it runs first), and the attitude's
QP takes τ̄ at the q̈ the arm MPC planned one step earlier for this period. Once the arm has planned
this period, the attitude torque is settled on that plan (:meth:`AttitudeTubeMPC.settle`, step 5 of the
cascade): the same planned mean input, τ̄ at the arm's new q̈. Backward differences of the measured ω and
q̇ would feed a one-period-delayed inertial reaction back into each loop, which destabilises the arm
(docs/controllers.md). The reaction-force terms of the attitude reference are the quasi-static ones
(ω̇ = q̈ = 0), as for the ``geometric`` baseline: with the measured accelerations the reference closes a
loop through the arm's inertial reaction that oscillates (see ``ModelReactionForce``).
"""

from __future__ import annotations

from aeromanip.controllers.arm import ArmTubeMPC, arm_design
from aeromanip.controllers.attitude import AttitudeTubeMPC, attitude_design, attitude_lag
from aeromanip.controllers.cascade import Cascade
from aeromanip.controllers.outer import ModelReactionForce, OuterLoop
from aeromanip.modelling import UAMModel
from aeromanip.params import Config

__all__ = ["make_lpv_mpc"]


def make_lpv_mpc(
    cfg: Config,
    *,
    tube: bool = True,
    terminal: bool = True,
    coupling: str = "paper",
    actuator_lag: bool | None = None,
    settle: bool = True,
    name: str = "lpv-mpc",
) -> Cascade:
    """Build Algorithm 1: design both tube loops, then assemble the cascade from the designs.

    Parameters
    ----------
    cfg : configuration.
    tube : tube LPV-MPCs (True) or nominal LPV-MPCs.
    terminal : impose the terminal constraint x̃(N) ∈ X_f (⊖ R(N) with the tube).
    coupling : the model's base acceleration, "paper" or "exact".
    actuator_lag : the attitude model with the rotor-lag state; None: ``controller.actuator_lag``.
    settle : settle the attitude torque on the arm's plan of the period (step 5 of the cascade).
    name : the controller's name in records.

    Returns
    -------
    Cascade : the controller.
    """
    model = UAMModel(cfg.uam, coupling=coupling)
    outer = OuterLoop(cfg, ModelReactionForce(model, use_accelerations=False))
    attitude = AttitudeTubeMPC(
        cfg,
        model,
        attitude_design(cfg, model, lag=attitude_lag(cfg, actuator_lag)),
        tube=tube,
        terminal=terminal,
    )
    arm = ArmTubeMPC(cfg, model, arm_design(cfg, model), tube=tube, terminal=terminal)
    # Coupling accelerations from the partner's nominal plan, not from differentiated measurements.
    attitude.ddq_source = arm.planned_ddq
    arm.domega_source = attitude.planned_domega

    # Where both loops are compiled, the arm's call runs the settle step itself (the same numbers).
    if settle:
        arm.settle_in_call(attitude)

    def settled(s, sig):
        if arm.settled_attitude:
            return attitude.take_settled()
        return attitude.settle(s, sig, arm.current_ddq())

    return Cascade(outer, attitude, arm, model, cfg, name=name, settle=settled if settle else None)
