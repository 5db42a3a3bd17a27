"""End-effector tracking errors of a record, from the arm's forward kinematics.

The end effector is the tip of the last link: with ``R_0 = R(η)`` (ZYX Euler) and ``p_0 = ζ``, link ``i``
sits at ``p_i = p_{i-1} + R_{i-1} · joint_pos_i`` with ``R_i = R_{i-1} · Rot(joint_axis_i, q_i)``, and the
tip at ``p_n + R_n · tip_n``. The error at a sample compares the end effector of the true state with the
one the position and joint references give at the same (true) attitude:
``e = |EE(ζ, η, q) − EE(ζ_r, η, q_r)|`` (m), so it counts how far the tool is from where the translation
and arm references put it, not the attitude the position loop needs to fly the trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aeromanip.experiment.records import Record
from aeromanip.metrics import iae, max_abs, rmse
from aeromanip.params import UAMParams
from aeromanip.rotations import axis_angle_matrix, euler_to_matrix

__all__ = ["EndEffectorErrors", "ee_position", "end_effector_errors"]


def ee_position(uam: UAMParams, pos: np.ndarray, euler: np.ndarray, q: np.ndarray) -> np.ndarray:
    """End-effector position in the inertial frame, m, shape (3,), for one state."""
    R = euler_to_matrix(euler)
    p = np.asarray(pos, dtype=float).copy()
    for link, qi in zip(uam.arm.links, q):
        p = p + R @ link.joint_pos
        axis = np.asarray(link.joint_axis, dtype=float)
        R = R @ axis_angle_matrix(axis / np.linalg.norm(axis), float(qi))
    return p + R @ uam.arm.links[-1].tip


@dataclass(frozen=True)
class EndEffectorErrors:
    """iae : ∫ e dt, m·s.  rmse : m.  max : m (``e`` as in the module docstring)."""

    iae: float
    rmse: float
    max: float


def end_effector_errors(record: Record, uam: UAMParams) -> EndEffectorErrors:
    """End-effector errors over the record's samples (the state metrics' trapezoidal IAE and RMSE)."""
    t = record.t
    pos, eul, q = record["state.pos"], record["state.euler"], record["state.q"]
    pos_r, q_r = record["ref.pos"], record["ref.q"]
    e = np.array(
        [
            float(
                np.linalg.norm(
                    ee_position(uam, pos[k], eul[k], q[k]) - ee_position(uam, pos_r[k], eul[k], q_r[k])
                )
            )
            for k in range(t.size)
        ]
    )
    return EndEffectorErrors(iae=float(iae(t, e)), rmse=float(rmse(t, e)), max=float(max_abs(e)))
