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
    wind : the wind options.
    sample_dt : the actual gust sample period, s (``wind.update_dt`` rounded to physics steps).
    """

    def __init__(self, wind: WindOptions, sample_dt: float):
        self.wind = wind
        self.a = math.exp(-sample_dt / wind.gust_time_constant)
        self.b = math.sqrt(1.0 - self.a * self.a)
        self.gusty = bool(np.any(wind.gust_std > 0.0))
        self.gust = np.zeros(3)
        self._rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Start the gusts in their stationary distribution (no start-up transient)."""
        self._rng = rng
        self.gust[:] = self.wind.gust_std * rng.standard_normal(3) if self.gusty else 0.0

    def advance(self) -> None:
        """One gust sample period: ``g <- a g + sqrt(1 - a^2) std n``."""
        self.gust *= self.a
        self.gust += self.b * self.wind.gust_std * self._rng.standard_normal(3)

    def force(self, out: np.ndarray) -> None:
        """Write the current wind force (3,), N, inertial frame, into ``out``."""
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

    Parameters
    ----------
    mass, com, iquat, inertia : the link's MuJoCo inertial (kg; (3,) m; (4,) principal-axes quaternion
        w, x, y, z; (3,) principal moments, kg·m²), all in the link frame.
    tip : (3,) end-effector point in the link frame, m.
    payload : the payload (a solid sphere of ``payload.radius`` at ``tip + payload.offset``).

    Returns
    -------
    mass, com, iquat, inertia : the combined inertial in the same form (the combined inertia tensor is
        diagonalised: MuJoCo stores principal moments and the rotation to the principal axes).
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
