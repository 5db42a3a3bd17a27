"""References as pure functions of time, with analytic derivatives.

UAV: per axis ``p(t) = c + A sin(ω t + φ) + v·max(0, t − t_0)``, so ``ṗ = A ω cos(ω t + φ) + v·[t ≥ t_0]``
and ``p̈ = −A ω² sin(ω t + φ)`` (the ramp's kink at t_0 is a velocity step; its acceleration impulse is not
represented). Joints: square waves, piecewise constant, so q̇_r = q̈_r = 0 (the steps are what the arm
controller must follow).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from aeromanip.scenarios.spec import ScenarioSpec
from aeromanip.types import Reference

__all__ = ["ScenarioReference", "square_wave"]

_new = object.__new__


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
        # The joint reference takes three values (square_wave is 0, +1 or -1): each computed once, as
        # joints() computes it, and shared read-only.
        self._q_levels = {}
        for level in (0.0, 1.0, -1.0):
            q = self.signs * (self.q_amp * level)
            q.setflags(write=False)
            self._q_levels[level] = q
        #: Entries of one row of :meth:`evaluate`'s ``out``: [pos (3), vel (3), acc (3), yaw, q, dq].
        self.row_width = 10 + 2 * n_joints

    def _uav_row(self, t: float) -> list[float]:
        """[pos (3), vel (3), acc (3)] of the UAV at t, on Python floats (the module docstring's formulas)."""
        (A0, w0, f0, c0, s0, v0), (A1, w1, f1, c1, s1, v1), (A2, w2, f2, c2, s2, v2) = self._axes
        # The three axes written out (a loop with appends costs a third more); per axis the expressions of
        # translational().
        a0, a1, a2 = w0 * t + f0, w1 * t + f1, w2 * t + f2
        n0, n1, n2 = math.sin(a0), math.sin(a1), math.sin(a2)
        return [
            c0 + A0 * n0 + v0 * max(0.0, t - s0),
            c1 + A1 * n1 + v1 * max(0.0, t - s1),
            c2 + A2 * n2 + v2 * max(0.0, t - s2),
            A0 * w0 * math.cos(a0) + (v0 if t >= s0 else 0.0),
            A1 * w1 * math.cos(a1) + (v1 if t >= s1 else 0.0),
            A2 * w2 * math.cos(a2) + (v2 if t >= s2 else 0.0),
            -A0 * w0 * w0 * n0,
            -A1 * w1 * w1 * n1,
            -A2 * w2 * w2 * n2,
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
        row = np.array(self._uav_row(t))
        return row[0:3], row[3:6], row[6:9]

    def joints(self, t: float) -> np.ndarray:
        """The joint reference at t.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        numpy.ndarray
            (n_l,) joint angles, rad (read-only, shared between calls).
        """
        return self._q_levels[square_wave(t, self.q_start, self.q_period)]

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
        uav = np.array(self._uav_row(t))
        q, z = self.joints(t), self._zeros_q
        return Reference(pos=uav[0:3], vel=uav[3:6], acc=uav[6:9], yaw=self.yaw, q=q, dq=z, ddq=z)

    def evaluate(self, times: Sequence[float], out: np.ndarray | None = None) -> list[Reference]:
        """The reference at each of ``times``, as :meth:`__call__` gives it (the same numbers), in one pass.

        Parameters
        ----------
        times : sequence of float
            (k,) times, s.
        out : numpy.ndarray, optional
            (k, :attr:`row_width`) float array that receives each time's ``[pos, vel, acc, yaw, q, dq]``
            (m, m/s, m/s², rad, rad, rad/s), one row per time.

        Returns
        -------
        list of Reference
            The k references. Their ``pos``, ``vel`` and ``acc`` are views of one new (k, 9) array; ``q``,
            ``dq`` and ``ddq`` are read-only arrays shared between references.
        """
        rows = [self._uav_row(t) for t in times]
        uav = np.array(rows, dtype=float).reshape(len(rows), 9)
        start, period, levels = self.q_start, self.q_period, self._q_levels
        qs = [levels[square_wave(t, start, period)] for t in times]
        z, yaw = self._zeros_q, self.yaw
        refs = []
        rows3 = iter(uav.reshape(-1, 3))  # pos, vel, acc of each time in turn
        for q in qs:
            # Reference's fields set as its generated __init__ sets them (it has no __post_init__), in
            # half the time.
            ref = _new(Reference)
            d = ref.__dict__
            d["pos"], d["vel"], d["acc"] = next(rows3), next(rows3), next(rows3)
            d["yaw"], d["q"], d["dq"], d["ddq"] = yaw, q, z, z
            refs.append(ref)
        if out is not None:
            n = self.n_joints
            out[:, 0:9] = uav
            out[:, 9] = yaw
            out[:, 10 : 10 + n] = qs if qs else np.empty((0, n))
            out[:, 10 + n :] = 0.0
        return refs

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
