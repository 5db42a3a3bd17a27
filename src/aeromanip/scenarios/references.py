"""References as pure functions of time, with analytic derivatives.

UAV: per axis ``p(t) = c + A sin(ω t + φ) + v·max(0, t − t_0)``, so ``ṗ = A ω cos(ω t + φ) + v·[t ≥ t_0]``
and ``p̈ = −A ω² sin(ω t + φ)`` (the ramp's kink at t_0 is a velocity step; its acceleration impulse is not
represented). Joints: square waves, piecewise constant, so q̇_r = q̈_r = 0 (the steps are what the arm
controller must follow).
"""

from __future__ import annotations

import math

import numpy as np

from aeromanip.scenarios.spec import ScenarioSpec
from aeromanip.types import Reference

__all__ = ["ScenarioReference", "square_wave"]


def square_wave(t: float, start: float, period: float) -> float:
    """0 before ``start``; then +1 for the first half of each period and −1 for the second half.

    Parameters
    ----------
    t : float
        Time, s.
    start : float
        Time of the first step, s.
    period : float
        Period of the wave, s (positive).

    Returns
    -------
    float
        0.0, +1.0 or −1.0.
    """
    if t < start:
        return 0.0
    phase = ((t - start) / period) % 1.0
    return 1.0 if phase < 0.5 else -1.0


class ScenarioReference:
    """The reference of a scenario: ``ref(t) -> Reference`` and a vectorised horizon preview.

    Parameters
    ----------
    spec : ScenarioSpec
        The scenario.
    n_joints : int
        Number of joints of the arm (joint signs must match it, or be empty: all zero).

    Raises
    ------
    ConfigError
        The scenario's joint signs do not match ``n_joints``.
    """

    def __init__(self, spec: ScenarioSpec, n_joints: int):
        spec.check_arm(n_joints)
        axes = (spec.x, spec.y, spec.z)
        self.A = np.array([a.amplitude for a in axes])
        self.w = np.array([a.frequency for a in axes])
        self.phi = np.array([a.phase for a in axes])
        self.c = np.array([a.offset for a in axes])
        self.t0 = np.array([a.ramp_start for a in axes])
        self.v = np.array([a.ramp_rate for a in axes])
        self.yaw = float(spec.yaw)
        j = spec.joints
        self.signs = np.array(j.signs if j.signs else [0.0] * n_joints, dtype=float)
        self.q_amp, self.q_period, self.q_start = float(j.amplitude), float(j.period), float(j.start)
        self.n_joints = n_joints
        self._zeros_q = np.zeros(n_joints)
        self._zeros_q.setflags(write=False)
        # Per axis (A, ω, φ, c, t0, v) as Python floats: the scalar path of uav() (3 values per call, where
        # a dozen NumPy operations on 3-vectors would cost ~1 µs of dispatch each).
        self._axes = [
            tuple(float(a[i]) for a in (self.A, self.w, self.phi, self.c, self.t0, self.v)) for i in range(3)
        ]

    def uav(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The UAV's reference at t.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        pos : numpy.ndarray
            (3,) position, m.
        vel : numpy.ndarray
            (3,) velocity, m/s.
        acc : numpy.ndarray
            (3,) acceleration, m/s².
        """
        pos, vel, acc = [], [], []
        for A, w, phi, c, t0, v in self._axes:
            arg = w * t + phi
            s = math.sin(arg)
            pos.append(c + A * s + v * max(0.0, t - t0))
            vel.append(A * w * math.cos(arg) + (v if t >= t0 else 0.0))
            acc.append(-A * w * w * s)
        return np.array(pos), np.array(vel), np.array(acc)

    def joints(self, t: float) -> np.ndarray:
        """The joint reference at t.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        numpy.ndarray
            (n_l,) joint angles, rad.
        """
        return self.signs * (self.q_amp * square_wave(t, self.q_start, self.q_period))

    def __call__(self, t: float) -> Reference:
        """The reference at t.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        Reference
            The UAV's position, velocity and acceleration, the yaw, the joint angles, and zero joint rates
            and accelerations.
        """
        pos, vel, acc = self.uav(t)
        z = self._zeros_q
        return Reference(pos=pos, vel=vel, acc=acc, yaw=self.yaw, q=self.joints(t), dq=z, ddq=z)

    def translational(self, times: np.ndarray) -> np.ndarray:
        """The translational reference at each of ``times``.

        Parameters
        ----------
        times : numpy.ndarray
            (k,) times, s.

        Returns
        -------
        numpy.ndarray
            (k, 6) ``[x, ẋ, y, ẏ, z, ż]``, m and m/s (the LMPC's state order).
        """
        rows = []
        for t in np.asarray(times, dtype=float).tolist():  # a horizon of a few points: scalar math
            row = []
            for A, w, phi, c, t0, v in self._axes:
                arg = w * t + phi
                row.append(c + A * math.sin(arg) + v * max(0.0, t - t0))
                row.append(A * w * math.cos(arg) + (v if t >= t0 else 0.0))
            rows.append(row)
        return np.array(rows).reshape(-1, 6)

    def __repr__(self) -> str:
        return f"ScenarioReference(n_joints={self.n_joints}, yaw={self.yaw}, joint_period={self.q_period})"
