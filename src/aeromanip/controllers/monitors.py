"""Run-time monitors of the tube loops' assumptions, and the tube's cross-section at the current sample.

Each tube LPV-MPC is certified for bounded parameter rates and a bounded error of its input offset; these
monitors count the steps where the measured signals left those bounds, so that a record says how often the
certificate's assumptions held in closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["RateMonitor", "OffsetMonitor", "TubePlan", "TubeSample", "tube_sample"]


class RateMonitor:
    """Counts steps whose measured parameter change left the assumed bounds |Δθ| <= Δθ̄."""

    def __init__(self, bound: np.ndarray):
        self.bound = bound
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self.exceeded = 0
        self.steps = 0

    def __call__(self, theta: np.ndarray) -> bool:
        out = False
        if self._prev is not None:
            self.steps += 1
            out = bool((np.abs(theta - self._prev) > self.bound).any())
            self.exceeded += out
        self._prev = theta
        return out


class OffsetMonitor:
    """Counts periods whose actual mean acceleration was off the one the input offset assumed by more than
    ``bound``: the error bound of W's offset term (``ddq_error``, ``domega_error``), rad/s².

    :meth:`assume` records the acceleration this period's offset is evaluated at (again if it is
    re-evaluated, as the settle step does); calling the monitor with the next period's measured velocity
    checks the period that just ended against the velocities' difference over ``dt``.
    """

    def __init__(self, bound: float, dt: float):
        self.bound, self.dt = bound, dt
        # Buffers of the assumed acceleration, the last velocity and their check, made at the first use
        # (their size is the caller's) and reused after.
        self._assumed: np.ndarray | None = None
        self._velocity: np.ndarray | None = None
        self._work: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        self._has_assumed = self._has_velocity = False
        self.exceeded = 0
        self.steps = 0

    def assume(self, acceleration: np.ndarray) -> None:
        if self._assumed is None:
            self._assumed = np.array(acceleration, dtype=float)
        else:
            np.copyto(self._assumed, acceleration)
        self._has_assumed = True

    def __call__(self, velocity: np.ndarray) -> bool:
        out = False
        if self._has_assumed and self._has_velocity:
            self.steps += 1
            d = self._work  # |(v − v_prev)/dt − assumed|
            np.subtract(velocity, self._velocity, out=d)
            d /= self.dt
            d -= self._assumed
            np.abs(d, out=d)
            out = bool(d.max() > self.bound)
            self.exceeded += out
        if self._velocity is None:
            self._velocity = np.array(velocity, dtype=float)
            self._work = np.empty_like(self._velocity)
        else:
            np.copyto(self._velocity, velocity)
        self._has_velocity, self._has_assumed = True, False
        return out


@dataclass(frozen=True)
class TubeSample:
    """The tube's cross-section for the current sample, predicted one step earlier.

    nominal, lo, hi : (n,) x̃(1|k−1) and the interval hull of x̃(1|k−1) ⊕ R(1|k−1).
    inside : the measured state lies in [lo, hi].
    """

    nominal: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    inside: bool


class TubePlan(Protocol):
    """What :func:`tube_sample` reads of a step's plan (a :class:`~aeromanip.controllers.tube.TubeStep`)."""

    nominal_x: np.ndarray
    tube_lo: np.ndarray
    tube_hi: np.ndarray


def tube_sample(prev: TubePlan | None, x: np.ndarray, tol: float = 1e-9) -> TubeSample | None:
    """Containment of ``x`` in the previous step's one-step tube.

    Parameters
    ----------
    prev : the previous step's plan, None before the first step.
    x : (n,) the measured state; it may be the leading part of the MPC's state (the measured ω of the
        lag-augmented attitude state).
    tol : slack on the tube's bounds, in the units of ``x``.

    Returns
    -------
    TubeSample or None : the cross-section and whether ``x`` lies in it; None before the first step.
    """
    if prev is None:
        return None
    n = x.shape[0]
    lo, hi = prev.tube_lo[1, :n], prev.tube_hi[1, :n]
    return TubeSample(prev.nominal_x[1, :n], lo, hi, bool((x >= lo - tol).all() and (x <= hi + tol).all()))
