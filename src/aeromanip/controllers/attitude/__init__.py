"""The attitude loop: tube LPV-MPC of the UAV's rotational dynamics, eqs. (22)-(38).

* :mod:`~aeromanip.controllers.attitude.design` — offline: the LPV structure, its samples, the design;
* :mod:`~aeromanip.controllers.attitude.loop` — online: the loop of the cascade on a finished design.
"""

from aeromanip.controllers.attitude.design import (
    RIGID_UAV,
    ActuatorLag,
    AttitudeDesign,
    AttitudeParameters,
    attitude_design,
    attitude_design_key,
    attitude_entry_map,
    attitude_lag,
    attitude_structure,
    attitude_weights,
    lag_theta,
)
from aeromanip.controllers.attitude.loop import AttitudeTubeMPC

__all__ = [
    "RIGID_UAV",
    "ActuatorLag",
    "AttitudeDesign",
    "AttitudeParameters",
    "attitude_design",
    "attitude_design_key",
    "attitude_entry_map",
    "attitude_lag",
    "attitude_structure",
    "attitude_weights",
    "lag_theta",
    "AttitudeTubeMPC",
]
