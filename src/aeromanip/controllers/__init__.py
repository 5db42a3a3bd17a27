"""Controllers of the UAM.

Contracts (:mod:`~aeromanip.controllers.contracts`), the outer loop shared by every cascade
(:mod:`~aeromanip.controllers.outer`: LMPC and attitude reference), the tube LPV-MPC
(:mod:`~aeromanip.controllers.tube`) and its two loops, each an offline design and an online loop
(:mod:`~aeromanip.controllers.attitude`, :mod:`~aeromanip.controllers.arm`), the multi-rate cascade of
Algorithm 1 (:mod:`~aeromanip.controllers.cascade`), the paper's controller
(:mod:`~aeromanip.controllers.lpv_mpc`), the baselines and the registry of named controllers.
"""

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
from aeromanip.controllers.cascade import Cascade, CascadeInfo, LoopRates, loop_rates
from aeromanip.controllers.contracts import (
    ArmLoop,
    AttitudeLoop,
    AttitudeTarget,
    CouplingSignals,
    LoopInfo,
    OuterCommand,
    ReactionForceTerms,
    Reference,
    ReferencePreview,
)
from aeromanip.controllers.lmpc import LMPCInfo, TranslationalLMPC, augment, translational_model
from aeromanip.controllers.outer import ModelReactionForce, OuterLoop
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
