"""Baselines the paper's controller is compared against: the paper's ERTF and a geometric controller."""

from aeromanip.controllers.baselines.geometric import ComputedTorqueArm, GeometricAttitude, make_geometric

__all__ = ["GeometricAttitude", "ComputedTorqueArm", "make_geometric"]
