"""Baseline controllers for the cascade: ``geometric`` (here); the ERTF baseline joins them (DESIGN.md §5)."""

from aeromanip.controllers.baselines.geometric import (
    ComputedTorqueArm,
    GeometricAttitude,
    make_geometric,
    torque_limits,
)

__all__ = ["GeometricAttitude", "ComputedTorqueArm", "make_geometric", "torque_limits"]
