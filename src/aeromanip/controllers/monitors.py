"""Run-time monitors of the tube loops' assumptions, and the tube's cross-section at the current sample.

Each tube LPV-MPC is certified for bounded parameter rates and a bounded error of its input offset; these
monitors count the steps where the measured signals left those bounds, so that a record says how often the
certificate's assumptions held in closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from aeromanip.types import filled

__all__ = ["RateMonitor", "OffsetMonitor", "TubePlan", "TubeSample", "tube_sample"]


class RateMonitor:
    """Counts steps whose measured parameter change left the assumed bounds |Δθ| <= Δθ̄.

    Parameters
    ----------
    bound : numpy.ndarray
        (p,) per-step rate bounds Δθ̄, in the units of θ per step.

    Attributes
    ----------
    exceeded : int
        Steps since :meth:`reset` whose change left the bounds.
    steps : int
        Steps since :meth:`reset` that were checked (every call but the first).
    """

    def __init__(self, bound: np.ndarray):
        self.bound = bound
        self.reset()

    def reset(self) -> None:
        """Forget the previous θ and zero the counts."""
        self._prev: np.ndarray | None = None
        self._recorded = False  # a first verdict came through record()
        self.exceeded = 0
        self.steps = 0

    def __call__(self, theta: np.ndarray) -> bool:
        """Check this step's θ against the previous one.

        Parameters
        ----------
        theta : numpy.ndarray
            (p,) the measured parameters; kept (not copied) as the next call's previous value.

        Returns
        -------
        bool
            True when some |Δθ_j| exceeded its bound; False on the first call after :meth:`reset`.
        """
        out = False
        if self._prev is not None:
            self.steps += 1
            out = bool((np.abs(theta - self._prev) > self.bound).any())
            self.exceeded += out
        self._prev = theta
        return out

    def record(self, exceeded: bool) -> bool:
        """Count a check made elsewhere (the loops' compiled first halves compare θ themselves).

        Parameters
        ----------
        exceeded : bool
            That check's verdict; False on the first call after :meth:`reset`, which is not counted.

        Returns
        -------
        bool
            ``exceeded``.
        """
        if self._recorded:
            self.steps += 1
            self.exceeded += exceeded
        self._recorded = True
        return exceeded


class OffsetMonitor:
    """Counts periods whose actual mean acceleration was off the one the input offset assumed by more than
    ``bound``.

    :meth:`assume` records the acceleration this period's offset is evaluated at (again if it is
    re-evaluated, as the settle step does); calling the monitor with the next period's measured velocity
    checks the period that just ended against the velocities' difference over ``dt``.

    Parameters
    ----------
    bound : float
        The error bound of W's offset term (``ddq_error``, ``domega_error``), rad/s².
    dt : float
        The period, s.

    Attributes
    ----------
    exceeded : int
        Periods since :meth:`reset` whose error exceeded ``bound``.
    steps : int
        Periods since :meth:`reset` that were checked.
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
        """Forget the assumed acceleration and the last velocity, and zero the counts."""
        self._has_assumed = self._has_velocity = False
        self.exceeded = 0
        self.steps = 0

    def assume(self, acceleration: np.ndarray) -> None:
        """Record the acceleration this period's input offset is evaluated at.

        Parameters
        ----------
        acceleration : numpy.ndarray
            (k,) the assumed acceleration, rad/s² (copied).
        """
        if self._assumed is None:
            self._assumed = np.array(acceleration, dtype=float)
        else:
            np.copyto(self._assumed, acceleration)
        self._has_assumed = True

    def __call__(self, velocity: np.ndarray) -> bool:
        """Check the period that just ended, then start the next one at ``velocity``.

        Parameters
        ----------
        velocity : numpy.ndarray
            (k,) the measured velocity at the start of the next period, rad/s (copied).

        Returns
        -------
        bool
            True when some entry of |(v − v_prev)/dt − assumed| exceeded ``bound``; False when the period
            had no assumed acceleration or no previous velocity.
        """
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

    def record(self, checked: bool, exceeded: bool) -> bool:
        """Count a check made elsewhere (the loops' compiled steps run this monitor's arithmetic).

        Parameters
        ----------
        checked : bool
            A period was checked.
        exceeded : bool
            Its verdict.

        Returns
        -------
        bool
            ``exceeded``.
        """
        self.steps += checked
        self.exceeded += exceeded
        return exceeded


@dataclass(frozen=True)
class TubeSample:
    """The tube's cross-section for the current sample, predicted one step earlier, held as one read-only
    row ``[nominal, lo, hi, inside]``: a record stores it with one write, and a compiled loop hands over
    the row its call wrote. :meth:`of` builds one from its parts.

    Parameters
    ----------
    row : numpy.ndarray
        (3 n + 1,) :attr:`nominal`, :attr:`lo`, :attr:`hi`, then 1.0 where :attr:`inside` holds, else 0.0.
    """

    row: np.ndarray

    @classmethod
    def of(cls, nominal: np.ndarray, lo: np.ndarray, hi: np.ndarray, inside: bool) -> TubeSample:
        """The sample of these parts (copied into a new row).

        Parameters
        ----------
        nominal : numpy.ndarray
            (n,) as :attr:`nominal`.
        lo : numpy.ndarray
            (n,) as :attr:`lo`.
        hi : numpy.ndarray
            (n,) as :attr:`hi`.
        inside : bool
            As :attr:`inside`.

        Returns
        -------
        TubeSample
            Over a new read-only row.
        """
        return cls.copy_of(np.concatenate((nominal, lo, hi, (1.0 if inside else 0.0,))))

    @classmethod
    def copy_of(cls, row: np.ndarray) -> TubeSample:
        """The sample over a read-only copy of ``row`` (a compiled loop's buffer, rewritten by its next call).

        Parameters
        ----------
        row : numpy.ndarray
            (3 n + 1,) as :attr:`row`.

        Returns
        -------
        TubeSample
            Over the copy.
        """
        row = row.copy()
        row.setflags(write=False)
        return filled(cls, row=row)

    def _part(self, i: int) -> np.ndarray:
        n = (self.row.shape[0] - 1) // 3
        return self.row[i * n : (i + 1) * n]

    @property
    def nominal(self) -> np.ndarray:
        """(n,) x̃(1|k−1) (a view of :attr:`row`)."""
        return self._part(0)

    @property
    def lo(self) -> np.ndarray:
        """(n,) lower corner of the interval hull of x̃(1|k−1) ⊕ R(1|k−1) (a view of :attr:`row`)."""
        return self._part(1)

    @property
    def hi(self) -> np.ndarray:
        """(n,) upper corner of that interval hull (a view of :attr:`row`)."""
        return self._part(2)

    @property
    def inside(self) -> bool:
        """The measured state lies in [:attr:`lo`, :attr:`hi`]."""
        return bool(self.row[-1])


class TubePlan(Protocol):
    """What :func:`tube_sample` reads of a step's plan (a :class:`~aeromanip.controllers.tube.TubeStep`)."""

    nominal_x: np.ndarray
    tube_lo: np.ndarray
    tube_hi: np.ndarray


def tube_sample(prev: TubePlan | None, x: np.ndarray, tol: float = 1e-9) -> TubeSample | None:
    """Containment of ``x`` in the previous step's one-step tube.

    Parameters
    ----------
    prev : TubePlan or None
        The previous step's plan, None before the first step.
    x : numpy.ndarray
        (n,) the measured state; it may be the leading part of the MPC's state (the measured ω of the
        lag-augmented attitude state).
    tol : float, default 1e-9
        Slack on the tube's bounds, in the units of ``x``.

    Returns
    -------
    TubeSample or None
        The cross-section and whether ``x`` lies in it; None before the first step.
    """
    if prev is None:
        return None
    n = x.shape[0]
    lo, hi = prev.tube_lo[1, :n], prev.tube_hi[1, :n]
    return TubeSample.of(prev.nominal_x[1, :n], lo, hi, bool((x >= lo - tol).all() and (x <= hi + tol).all()))
