"""Whole-body nonlinear MPC of the UAM on Crocoddyl (optional dependency: the ``nmpc`` extra)."""
