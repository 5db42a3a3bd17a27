"""Forward kinematics of the UAM: the end effector's inertial position, vectorised over samples.

The chain is the one of the parameters (:class:`~aeromanip.params.LinkParams`): link i's frame is its
parent's translated to ``joint_pos`` and rotated by q_i about ``joint_axis`` (link 1's parent is the UAV
body, whose attitude is R(η) of eq. 1); the end effector is the last link's ``tip``.
"""

from __future__ import annotations

import numpy as np

from aeromanip.params import UAMParams

__all__ = ["end_effector_position"]


def _euler_matrices(euler: np.ndarray) -> np.ndarray:
    """(K, 3, 3) R = Rz(ψ) Ry(θ) Rx(φ) of (K, 3) ZYX Euler angles."""
    phi, th, psi = euler[:, 0], euler[:, 1], euler[:, 2]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    R = np.empty((euler.shape[0], 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = -st, ct * sf, ct * cf
    return R


def _axis_rotations(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotations by ``angle`` (K,) about the unit ``axis`` (3,) (Rodrigues)."""
    k = np.asarray(axis, float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def end_effector_position(uam: UAMParams, pos: np.ndarray, euler: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Inertial position of the end effector (the last link's tip).

    Parameters
    ----------
    uam : the UAM (arm geometry).
    pos : (K, 3) or (3,) position of the UAV body origin, m (inertial).
    euler : (K, 3) or (3,) ZYX Euler angles of the UAV body, rad.
    q : (K, n) or (n,) joint angles, rad.

    Returns
    -------
    numpy.ndarray : (K, 3) or (3,) end-effector position, m (inertial).
    """
    single = np.ndim(pos) == 1
    pos, euler, q = np.atleast_2d(pos), np.atleast_2d(euler), np.atleast_2d(q)
    R = _euler_matrices(euler)
    p = pos.astype(float).copy()
    for i, link in enumerate(uam.arm.links):
        p = p + np.einsum("kij,j->ki", R, link.joint_pos)
        R = R @ _axis_rotations(link.joint_axis, q[:, i])
    p = p + np.einsum("kij,j->ki", R, uam.arm.links[-1].tip)
    return p[0] if single else p
