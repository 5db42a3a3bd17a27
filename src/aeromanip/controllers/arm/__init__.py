"""The arm loop: tube LPV-MPC of the arm on the moving UAV, eqs. (39)-(48).

* :mod:`~aeromanip.controllers.arm.design` — offline: the LPV structure, its samples, the design;
* :mod:`~aeromanip.controllers.arm.loop` — online: the loop of the cascade on a finished design.
"""

from aeromanip.controllers.arm.design import (
    ArmDesign,
    ArmParameters,
    arm_design,
    arm_design_key,
    arm_entry_map,
    computed_torque_loop,
    symplectic_parameters,
)
from aeromanip.controllers.arm.loop import ArmTubeMPC

__all__ = [
    "ArmDesign",
    "ArmParameters",
    "arm_design",
    "arm_design_key",
    "arm_entry_map",
    "computed_torque_loop",
    "symplectic_parameters",
    "ArmTubeMPC",
]
