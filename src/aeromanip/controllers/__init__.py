"""Controllers of the cascade (DESIGN.md §4): translational LMPC, attitude reference, QP wrapper."""

from aeromanip.controllers.attitude_reference import (
    AttitudeReference,
    AttitudeReferenceResult,
    NoThrustSolution,
    angles_from_force,
    attitude_from_force,
    force_from_attitude,
    reaction_force,
    thrust_from_force,
)
from aeromanip.controllers.base import (
    ArmLoop,
    AttitudeLoop,
    AttitudeTarget,
    CouplingSignals,
    LoopInfo,
    ModelReactionForce,
    OuterCommand,
    OuterLoop,
    ReactionForceTerms,
    Reference,
    ReferencePreview,
)
from aeromanip.controllers.cascade import Cascade, CascadeInfo, LoopRates, loop_rates
from aeromanip.controllers.lmpc import LMPCInfo, TranslationalLMPC, augment, translational_model
from aeromanip.controllers.qp import DenseQP, QPResult, QPStatus

__all__ = [
    "DenseQP",
    "QPResult",
    "QPStatus",
    "TranslationalLMPC",
    "LMPCInfo",
    "translational_model",
    "augment",
    "AttitudeReference",
    "AttitudeReferenceResult",
    "NoThrustSolution",
    "attitude_from_force",
    "thrust_from_force",
    "angles_from_force",
    "reaction_force",
    "force_from_attitude",
    "Reference",
    "ReferencePreview",
    "CouplingSignals",
    "AttitudeTarget",
    "LoopInfo",
    "OuterCommand",
    "AttitudeLoop",
    "ArmLoop",
    "ReactionForceTerms",
    "ModelReactionForce",
    "OuterLoop",
    "Cascade",
    "CascadeInfo",
    "LoopRates",
    "loop_rates",
]
