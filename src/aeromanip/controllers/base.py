"""Former home of the cascade's contracts and outer loop, kept so that existing imports keep working.

New code imports from :mod:`aeromanip.controllers.contracts` and :mod:`aeromanip.controllers.outer`.
"""

from aeromanip.controllers.contracts import (  # noqa: F401
    ArmLoop,
    AttitudeLoop,
    AttitudeTarget,
    CouplingSignals,
    LoopInfo,
    OuterCommand,
    ReactionForceFn,
    ReactionForceTerms,
    Reference,
    ReferencePreview,
)
from aeromanip.controllers.outer import ModelReactionForce, OuterLoop  # noqa: F401
