"""Attitude conventions (docs/conventions.md): ZYX Euler angles, eqs. (1) and (2) of the paper.

``R = Rz(psi) Ry(theta) Rx(phi)`` maps body coordinates to inertial ones; body rates
``omega = T(eta) eta_dot``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "euler_to_matrix",
    "matrix_to_euler",
    "euler_rates_to_body",
    "body_to_euler_rates",
    "quat_to_matrix",
    "matrix_to_quat",
    "axis_angle_matrix",
    "skew",
]


def euler_to_matrix(euler: np.ndarray) -> np.ndarray:
    """Rotation body -> inertial of ZYX Euler angles, eq. (1).

    Parameters
    ----------
    euler : numpy.ndarray
        (3,) ZYX Euler angles (phi, theta, psi), rad.

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.
    """
    phi, th, psi = euler
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def matrix_to_euler(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`euler_to_matrix` for |theta| < pi/2.

    Parameters
    ----------
    R : numpy.ndarray
        (3, 3) rotation matrix, body -> inertial.

    Returns
    -------
    numpy.ndarray
        (3,) ZYX Euler angles (phi, theta, psi), rad.
    """
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    return np.array([math.atan2(R[2, 1], R[2, 2]), theta, math.atan2(R[1, 0], R[0, 0])])


def euler_rates_to_body(euler: np.ndarray) -> np.ndarray:
    """T(eta) of eq. (2): omega = T(eta) @ eta_dot.

    Parameters
    ----------
    euler : numpy.ndarray
        (3,) ZYX Euler angles eta = (phi, theta, psi), rad; psi is not read.

    Returns
    -------
    numpy.ndarray
        (3, 3) matrix T(eta).
    """
    phi, th = euler[0], euler[1]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(th), math.sin(th)
    return np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])


def body_to_euler_rates(euler: np.ndarray) -> np.ndarray:
    """T(eta)^-1: eta_dot = T^-1 @ omega (singular at theta = ±pi/2).

    Parameters
    ----------
    euler : numpy.ndarray
        (3,) ZYX Euler angles eta = (phi, theta, psi), rad; psi is not read.

    Returns
    -------
    numpy.ndarray
        (3, 3) matrix T(eta)^-1.
    """
    phi, th = euler[0], euler[1]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(th), math.tan(th)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation of a unit quaternion in MuJoCo's order (w, x, y, z).

    Parameters
    ----------
    q : numpy.ndarray
        (4,) unit quaternion (w, x, y, z).

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.
    """
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation matrix (Shepperd's method).

    Parameters
    ----------
    R : numpy.ndarray
        (3, 3) rotation matrix.

    Returns
    -------
    numpy.ndarray
        (4,) unit quaternion (w, x, y, z), w >= 0.
    """
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    return q if q[0] >= 0 else -q


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues).

    Parameters
    ----------
    axis : numpy.ndarray
        (3,) unit axis.
    angle : float
        Rotation angle, rad.

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.
    """
    K = skew(axis)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: skew(a) @ b = a x b.

    Parameters
    ----------
    v : numpy.ndarray
        (3,) vector a.

    Returns
    -------
    numpy.ndarray
        (3, 3) skew-symmetric matrix.
    """
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
