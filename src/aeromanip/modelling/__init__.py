"""Decoupled dynamic model of the UAM (paper sec. II) and its LPV forms (sec. III)."""

from aeromanip.modelling.lpv import ArmLPV, AttitudeLPV, AttitudeParts, arm_lpv, attitude_lpv, attitude_parts
from aeromanip.modelling.model import ArmTerms, ReactionTerms, UAMModel

__all__ = [
    "UAMModel",
    "ReactionTerms",
    "ArmTerms",
    "AttitudeLPV",
    "ArmLPV",
    "attitude_lpv",
    "arm_lpv",
    "AttitudeParts",
    "attitude_parts",
]
