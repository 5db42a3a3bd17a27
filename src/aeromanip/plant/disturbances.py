"""Disturbance models of the plant: wind gusts and the inertia of a grasped payload."""

from __future__ import annotations

import math

import numpy as np

from aeromanip.plant.options import PayloadOptions, WindOptions
from aeromanip.rotations import matrix_to_quat, quat_to_matrix

__all__ = ["GustModel", "combine_payload"]


class GustModel:
    """Wind force: constant mean plus per-axis first-order Gauss-Markov gusts, sampled exactly.

    Parameters
    ----------
    wind : WindOptions
        The wind options.
    sample_dt : float
        The actual gust sample period, s (``wind.update_dt`` rounded to physics steps).
    """

    def __init__(self, wind: WindOptions, sample_dt: float):
        self.wind = wind
        self.a = math.exp(-sample_dt / wind.gust_time_constant)
        self.b = math.sqrt(1.0 - self.a * self.a)
        self.gusty = bool(np.any(wind.gust_std > 0.0))
        self.gust = np.zeros(3)
        self._rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Start the gusts in their stationary distribution (no start-up transient).

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the gust samples, kept for :meth:`advance`.
        """
        self._rng = rng
        self.gust[:] = self.wind.gust_std * rng.standard_normal(3) if self.gusty else 0.0

    def advance(self) -> None:
        """One gust sample period: ``g <- a g + sqrt(1 - a^2) std n``."""
        self.gust *= self.a
        self.gust += self.b * self.wind.gust_std * self._rng.standard_normal(3)

    def force(self, out: np.ndarray) -> None:
        """Write the current wind force into ``out``.

        Parameters
        ----------
        out : numpy.ndarray
            (3,) receives the wind force, N, inertial frame.
        """
        np.add(self.wind.mean, self.gust, out=out)


def combine_payload(
    mass: float,
    com: np.ndarray,
    iquat: np.ndarray,
    inertia: np.ndarray,
    tip: np.ndarray,
    payload: PayloadOptions,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Mass properties of a link with a payload rigidly attached.

    The link's MuJoCo inertial is given in the link frame.

    Parameters
    ----------
    mass : float
        The link's mass, kg.
    com : numpy.ndarray
        (3,) the link's centre of mass, m.
    iquat : numpy.ndarray
        (4,) quaternion (w, x, y, z) of the link's principal axes.
    inertia : numpy.ndarray
        (3,) the link's principal moments, kg·m².
    tip : numpy.ndarray
        (3,) end-effector point in the link frame, m.
    payload : PayloadOptions
        The payload (a solid sphere of ``payload.radius`` at ``tip + payload.offset``).

    Returns
    -------
    mass : float
        Combined mass, kg.
    com : numpy.ndarray
        (3,) combined centre of mass, m.
    iquat : numpy.ndarray
        (4,) quaternion of the combined principal axes (the combined inertia tensor is diagonalised:
        MuJoCo stores principal moments and the rotation to the principal axes).
    inertia : numpy.ndarray
        (3,) combined principal moments, kg·m².
    """
    p = np.asarray(tip, float) + payload.offset
    m_tot = mass + payload.mass
    c = (mass * com + payload.mass * p) / m_tot
    R = quat_to_matrix(iquat)
    i_link = R @ np.diag(inertia) @ R.T
    i_pay = 0.4 * payload.mass * payload.radius**2 * np.eye(3)

    def steiner(m: float, d: np.ndarray) -> np.ndarray:  # parallel-axis term
        return m * (float(d @ d) * np.eye(3) - np.outer(d, d))

    full = i_link + steiner(mass, com - c) + i_pay + steiner(payload.mass, p - c)
    vals, vecs = np.linalg.eigh(0.5 * (full + full.T))
    if np.linalg.det(vecs) < 0.0:  # a rotation, not a reflection
        vecs[:, 2] = -vecs[:, 2]
    return m_tot, c, matrix_to_quat(vecs), vals
