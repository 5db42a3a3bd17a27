"""Whole-body nonlinear MPC of the UAM on Crocoddyl (optional dependency: the ``nmpc`` extra).

Importing this package needs ``crocoddyl`` and ``pin``; :mod:`aeromanip.controllers.registry` lists the
controllers as unavailable where they are missing.
"""

from aeromanip.controllers.nmpc.controller import STATUSES, WholeBodyInfo, WholeBodyNMPC, make_nmpc
from aeromanip.controllers.nmpc.params import NMPCParams

__all__ = ["NMPCParams", "WholeBodyNMPC", "WholeBodyInfo", "make_nmpc", "STATUSES"]
