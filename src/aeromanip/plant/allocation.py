"""Control allocation: body wrench (f_z, tau) -> rotor thrusts, with a prioritised saturation policy.

The rotor model (see :mod:`aeromanip.plant.mjcf`) makes the body wrench linear in the thrusts,
``w = [f_z, tau_x, tau_y, tau_z] = A @ T`` with column i of the 4 x N allocation matrix
``A[:, i] = [1, y_i, -x_i, s_i k_m]`` (thrust along body z at hub (x_i, y_i, h), plus the drag torque
s_i k_m T_i about body z; the hub height h adds no torque because the force is parallel to z).

Saturation policy
-----------------
With ``P = pinv(A)`` (so ``A @ P = I_4``) the thrusts are searched in the family

    T = c * P[:, 0] + alpha * P[:, 1:3] @ tau_rp + beta * P[:, 3] * tau_z,

whose wrench is exactly ``(c, alpha * tau_rp, beta * tau_z)``. Priorities, highest first:

1. roll/pitch torque: ``alpha`` is the largest value in [0, 1] for which *some* collective ``c`` keeps
   every thrust within [thrust_min, thrust_max] (the torque direction is kept, its size is scaled);
2. thrust: ``c`` is the commanded f_z clipped to the interval of collectives that fit with ``alpha``;
3. yaw: ``beta`` is the largest value in [0, 1] that keeps every thrust within limits given ``c``, ``alpha``.

If the pseudo-inverse solution fits the limits, alpha = beta = 1 and c = f_z: the command is reproduced
exactly. The policy is optimal within this family (not over the whole N - 4 dimensional null space of
A); it needs no solver (pairwise interval intersections over the rotors, a few µs) and it is continuous
in the command.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from aeromanip.params import RotorParams

__all__ = ["AllocationReport", "Allocator", "allocation_matrix"]


def allocation_matrix(rotors: RotorParams) -> np.ndarray:
    """The 4 x N matrix mapping rotor thrusts (N) to the body wrench [f_z (N), tau (N·m)].

    Parameters
    ----------
    rotors : RotorParams
        Rotor positions (m), spin directions and yaw coefficient.

    Returns
    -------
    numpy.ndarray
        (4, N) allocation matrix.
    """
    p, s = rotors.positions, rotors.spins
    return np.vstack([np.ones(rotors.count), p[:, 1], -p[:, 0], s * rotors.yaw_coefficient])


@dataclass(frozen=True)
class AllocationReport:
    """What the allocation had to give up.

    Attributes
    ----------
    saturated : bool
        True if the pseudo-inverse solution violated a thrust limit.
    rollpitch_scale : float
        alpha in [0, 1], achieved / commanded roll-pitch torque (same direction).
    yaw_scale : float
        beta in [0, 1], achieved / commanded yaw torque.
    thrust_clip : float
        Commanded minus achieved f_z, N.
    wrench_error : numpy.ndarray
        (4,) commanded minus achieved [f_z, tau_x, tau_y, tau_z], N and N·m.
    """

    saturated: bool
    rollpitch_scale: float
    yaw_scale: float
    thrust_clip: float
    wrench_error: np.ndarray


_EXACT = AllocationReport(False, 1.0, 1.0, 0.0, np.zeros(4))
_EXACT.wrench_error.setflags(write=False)


class Allocator:
    """Maps a commanded body wrench to rotor thrusts within [thrust_min, thrust_max] (policy: module doc).

    Parameters
    ----------
    rotors : RotorParams
        Rotor layout, yaw coefficient and thrust limits.
    """

    #: The report of a command reproduced exactly (the pseudo-inverse thrusts fit the limits).
    EXACT: ClassVar[AllocationReport] = _EXACT

    def __init__(self, rotors: RotorParams):
        self.A = allocation_matrix(rotors)
        self.A.setflags(write=False)
        self.P = np.linalg.pinv(self.A)
        self.P.setflags(write=False)
        self.t_min = rotors.thrust_min
        self.t_max = rotors.thrust_max
        self._u = self.P[:, 0]  # collective direction: thrusts per newton of f_z
        if np.any(self._u <= 0.0):
            raise ValueError("allocation: every rotor must contribute positive thrust to f_z")
        self._w = np.empty(4)

    def exact_torques(self, f_z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The torques this allocation reproduces exactly at collective ``f_z``: ``lo <= E tau <= hi``.

        The pseudo-inverse solution ``f_z P[:, 0] + P[:, 1:] tau`` is what :meth:`allocate` returns
        whenever it fits the thrust limits, so the set is one pair of rows per rotor.

        Parameters
        ----------
        f_z : float
            Collective thrust, N.

        Returns
        -------
        E : numpy.ndarray
            (N, 3) rows, ``P[:, 1:]`` (read-only).
        lo : numpy.ndarray
            (N,) lower bounds of the rows, N (a new array).
        hi : numpy.ndarray
            (N,) upper bounds of the rows, N (a new array).
        """
        share = f_z * self._u
        return self.P[:, 1:], self.t_min - share, self.t_max - share

    def allocate(self, f_z: float, tau: np.ndarray) -> tuple[np.ndarray, AllocationReport]:
        """Rotor thrusts for a commanded wrench.

        Parameters
        ----------
        f_z : float
            Collective thrust along body z, N.
        tau : numpy.ndarray
            (3,) body torque, N·m.

        Returns
        -------
        thrusts : numpy.ndarray
            (N,) rotor thrusts within the limits, N (a new array).
        report : AllocationReport
            What was clipped.
        """
        thrusts = np.empty(self.P.shape[0])
        return thrusts, self.allocate_into(f_z, tau, thrusts)

    def allocate_into(self, f_z: float, tau: np.ndarray, out: np.ndarray) -> AllocationReport:
        """:meth:`allocate` writing the thrusts into ``out`` (the same numbers).

        Parameters
        ----------
        f_z : float
            Collective thrust along body z, N.
        tau : numpy.ndarray
            (3,) body torque, N·m.
        out : numpy.ndarray
            (N,) C-contiguous float64 array, overwritten with the rotor thrusts, N.

        Returns
        -------
        AllocationReport
            What was clipped.
        """
        w = self._w
        w[0] = f_z
        w[1:] = tau
        # ndarray.dot reaches the same BLAS matrix-vector kernel as ``P @ w`` (the same sums, bit for bit;
        # tested) with half of matmul's dispatch cost, and writes in place.
        self.P.dot(w, out=out)
        lo, hi = self.t_min, self.t_max
        # On Python floats: no NumPy reductions per call; a NaN fails the test (as NaN min/max would).
        if all(lo <= v <= hi for v in out.tolist()):
            return self.EXACT
        thrusts, report = self._saturate(w)
        out[:] = thrusts
        return report

    def _saturate(self, w: np.ndarray) -> tuple[np.ndarray, AllocationReport]:
        lo, hi, u = self.t_min, self.t_max, self._u
        r = self.P[:, 1:3] @ w[1:3]  # roll/pitch part
        y = self.P[:, 3] * w[3]  # yaw part
        # 1. largest alpha with a feasible collective: for all i, j
        #    (lo - alpha r_i) / u_i <= (hi - alpha r_j) / u_j
        #    <=>  alpha (r_j/u_j - r_i/u_i) <= hi/u_j - lo/u_i.
        ru = r / u
        coef = ru[None, :] - ru[:, None]  # [i, j]
        rhs = hi / u[None, :] - lo / u[:, None]
        pos = coef > 0.0
        alpha = float(min(1.0, np.min(rhs[pos] / coef[pos]))) if np.any(pos) else 1.0
        alpha = max(alpha, 0.0)
        base = alpha * r
        # 2. collective within the interval that keeps every rotor in range.
        c_lo = float(np.max((lo - base) / u))
        c_hi = float(np.min((hi - base) / u))
        c = min(max(w[0], c_lo), max(c_lo, c_hi))
        base = base + c * u
        # 3. largest yaw scale that keeps every rotor in range.
        beta = 1.0
        up, dn = y > 0.0, y < 0.0
        if np.any(up):
            beta = min(beta, float(np.min((hi - base[up]) / y[up])))
        if np.any(dn):
            beta = min(beta, float(np.min((lo - base[dn]) / y[dn])))
        beta = max(beta, 0.0)
        thrusts = np.clip(base + beta * y, lo, hi)  # clip only removes round-off
        err = w - self.A @ thrusts
        err.setflags(write=False)
        return thrusts, AllocationReport(True, alpha, beta, float(w[0] - c), err)
