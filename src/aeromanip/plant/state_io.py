"""Conversions between :class:`~aeromanip.types.State` and MuJoCo's generalized coordinates.

MuJoCo's free joint (the only place its conventions live): ``qpos = [pos (3), quat (w, x, y, z), q]``,
``qvel = [inertial linear velocity of the body origin (3), body-frame angular velocity (3), dq]``, and so
``qacc = [inertial acceleration ζ̈ of the body origin, body ω̇, q̈]``.
"""

from __future__ import annotations

import math

import numpy as np

from aeromanip.rotations import euler_to_matrix, matrix_to_quat
from aeromanip.types import Accelerations, State

__all__ = ["write_state", "read_state", "read_state_of", "read_accelerations"]


def write_state(qpos: np.ndarray, qvel: np.ndarray, state: State) -> None:
    """Write ``state`` into MuJoCo's ``qpos`` and ``qvel`` in place.

    Parameters
    ----------
    qpos : numpy.ndarray
        (7 + n,) generalized positions, overwritten.
    qvel : numpy.ndarray
        (6 + n,) generalized velocities, overwritten.
    state : State
        State with n joints.

    Raises
    ------
    ValueError
        Where ``qpos`` does not fit the state's number of joints.
    """
    n = state.n_joints
    if qpos.shape[0] != 7 + n:
        raise ValueError(f"state: expected {qpos.shape[0] - 7} joints, got {n}")
    qpos[0:3] = state.pos
    qpos[3:7] = matrix_to_quat(euler_to_matrix(state.euler))
    qpos[7:] = state.q
    qvel[0:3] = state.vel
    qvel[3:6] = state.omega
    qvel[6:] = state.dq


def read_state(qpos: np.ndarray, qvel: np.ndarray) -> State:
    """The :class:`State` of MuJoCo's ``qpos``, ``qvel`` (ZYX Euler angles from the quaternion).

    Parameters
    ----------
    qpos : numpy.ndarray
        (7 + n,) generalized positions.
    qvel : numpy.ndarray
        (6 + n,) generalized velocities.

    Returns
    -------
    State
        The state, over one private read-only copy.
    """
    nq, nv = qpos.shape[0], qvel.shape[0]
    if nq - 7 != nv - 6:
        raise ValueError(f"read_state: positions ({nq},) and rates ({nv},) do not fit")
    return read_state_of(qpos, qvel, qpos[3:7], nq, nv)


def read_state_of(qpos: np.ndarray, qvel: np.ndarray, quat: np.ndarray, nq: int, nv: int) -> State:
    """:func:`read_state` for a caller that keeps the quaternion's view and the sizes (nothing checked).

    Parameters
    ----------
    qpos : numpy.ndarray
        (nq,) generalized positions, nq = 7 + n.
    qvel : numpy.ndarray
        (nv,) generalized velocities, nv = 6 + n.
    quat : numpy.ndarray
        (4,) the view ``qpos[3:7]``.
    nq : int
        Length of ``qpos``.
    nv : int
        Length of ``qvel``.

    Returns
    -------
    State
        The state, over one private read-only copy.
    """
    # mj_step keeps the quaternion normalised; renormalise anyway so a hand-written qpos reads right.
    # The norm is NumPy's dot product (its summation order; ``dot`` dispatches in half the time of
    # ``@`` to the same BLAS kernel), the division on Python floats: the same correctly rounded quotients
    # as dividing the array, without two array temporaries.
    norm = math.sqrt(quat.dot(quat))
    w, x, y, z = quat.tolist()
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    # matrix_to_euler(quat_to_matrix(quat)) on Python floats, computing only the five matrix entries the
    # angles need: the same expressions as rotations.quat_to_matrix, so the same numbers, without two 3x3
    # arrays and NumPy scalar arithmetic.
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    euler = [math.atan2(r21, r22), -math.asin(max(-1.0, min(1.0, r20))), math.atan2(r10, r00)]
    # One buffer [qpos, qvel, euler], read-only, the State's arrays views of it: one allocation.
    buf = np.empty(nq + nv + 3)
    buf[:nq] = qpos
    buf[nq : nq + nv] = qvel
    buf[nq + nv :] = euler
    buf.setflags(write=False)
    return State._over_buffer(buf, nq)


def read_accelerations(qacc: np.ndarray) -> Accelerations:
    """Split MuJoCo's ``qacc`` into inertial ζ̈ (m/s²), body ω̇ (rad/s²) and q̈ (rad/s²).

    Parameters
    ----------
    qacc : numpy.ndarray
        (6 + n,) generalized accelerations.

    Returns
    -------
    Accelerations
        Copies of the three parts.
    """
    return Accelerations(acc=qacc[0:3].copy(), domega=qacc[3:6].copy(), ddq=qacc[6:].copy())
