"""MuJoCo plant of a UAM: MJCF from the parameters, rotors, allocation, motor lag, disturbances, sensors.

See docs/plant.md. Entry point: :class:`Plant`.
"""

from aeromanip.plant.allocation import AllocationReport, Allocator, allocation_matrix
from aeromanip.plant.mjcf import build_mjcf
from aeromanip.plant.options import PayloadOptions, PlantOptions, RotorFailure, WindOptions
from aeromanip.plant.plant import Plant, RotorCommand
from aeromanip.plant.render import RenderingUnavailable

__all__ = [
    "Plant",
    "RotorCommand",
    "PlantOptions",
    "WindOptions",
    "PayloadOptions",
    "RotorFailure",
    "Allocator",
    "AllocationReport",
    "allocation_matrix",
    "build_mjcf",
    "RenderingUnavailable",
]
