"""The per-step LPV model evaluations of the controllers, compiled: eqs. (24)-(25) along the attitude
horizon and eq. (41) (symplectic or explicit) for the arm.

:mod:`aeromanip.modelling.lpv` is the definition (:func:`~aeromanip.modelling.lpv.attitude_parts`,
:func:`~aeromanip.modelling.lpv.arm_lpv`); this module does the same arithmetic every control step in one
C call of ``aeromanip/kernels/lpv.c`` (a 3 x 3 inverse and a few small products: in NumPy, dozens of ~1 µs
dispatches), with the NumPy path kept as the reference and as the fallback without a compiler
(``AEROMANIP_NATIVE=0``). The two
agree to round-off (tests/unit/test_lpv_kernel.py).
"""

from __future__ import annotations

import ctypes
import functools

import numpy as np

from aeromanip import native
from aeromanip.modelling.lpv import ArmLPV, arm_lpv, attitude_parts
from aeromanip.modelling.model import ArmTerms, ReactionTerms

__all__ = ["ArmLPVKernel", "AttitudeHorizon"]

#: Largest arm the compiled path takes (its work arrays are on the stack).
MAX_JOINTS = 16


_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double


@functools.cache
def _library() -> ctypes.CDLL | None:
    """The compiled kernels, once per process; None (and a warning) when they do not compile."""
    return native.load_or_warn(_load, "the controllers' LPV evaluations")


def _load() -> ctypes.CDLL:
    lib = native.library_for(native.kernel_source("lpv.c"), "lpv_kernel")
    lib.attitude_horizon.argtypes = (_I, _I, _D, _D) + (_P,) * 7
    lib.attitude_horizon.restype = _I
    lib.arm_lpv.argtypes = (_I, _D, _D) + (_P,) * 6
    lib.arm_lpv.restype = _I
    return lib


class AttitudeHorizon:
    """A(i) = I + dt P1(ω̃(i)), B(i) = dt P2 (eqs. 24-25) along a horizon of body rates ω̃(i).

    ``horizon(r, omegas)`` writes A, B for the reaction terms ``r`` and the rates ``omegas`` and returns
    θ = [vec P1(ω̃(0)), vec P2] (see :meth:`__call__`).

    Parameters
    ----------
    inertia : numpy.ndarray
        (3,) UAV principal inertia, kg m².
    uav_M_c : numpy.ndarray
        (3, 3) the UAV's own coefficient of the rate products [pq, qr, pr] in (5b), kg m².
    uav_M_s : numpy.ndarray
        (3, 3) the UAV's own coefficient of the squared rates [p², q², r²] in (5b), kg m².
    dt : float
        Sampling time, s.
    A : numpy.ndarray
        (N, n_x, n_x) array the state matrices are written into (e.g. the MPC's input buffer); n_x = 3,
        or 6 for the rotor-lag state of :mod:`aeromanip.controllers.attitude`. Writable, C-contiguous
        float64.
    B : numpy.ndarray
        (N, n_x, 3) array the input matrices are written into, like ``A``.
    lag_c : float, optional
        With n_x = 6, the share c of the period's mean torque carried by the actual torque: the ω rows
        get A[:3, 3:] = c dt P2 and B[:3] = (1 − c) dt P2; rows 3..5 are the caller's (constant). None
        for n_x = 3.
    compiled : bool, optional
        The C implementation (default: when :func:`aeromanip.native.native_enabled`); NumPy (and a
        warning) when it does not compile.
    """

    def __init__(
        self,
        inertia: np.ndarray,
        uav_M_c: np.ndarray,
        uav_M_s: np.ndarray,
        dt: float,
        A: np.ndarray,
        B: np.ndarray,
        *,
        lag_c: float | None = None,
        compiled: bool | None = None,
    ):
        N, nx = A.shape[0], 3 if lag_c is None else 6
        native.check_buffer("A", A, (N, nx, nx))
        native.check_buffer("B", B, (N, nx, 3))
        self.inertia = np.asarray(inertia, dtype=float)
        self.uav_M_c, self.uav_M_s = np.asarray(uav_M_c, float), np.asarray(uav_M_s, float)
        self.dt, self.A, self.B, self.N = float(dt), A, B, N
        self.lag_c = lag_c
        lib = _library() if native.wanted(compiled) else None
        self.compiled = lib is not None
        self._theta = np.zeros(18)
        self._omegas = np.zeros((N, 3))
        self._terms = np.zeros((4, 3, 3))
        if self.compiled:
            self._fn = lib.attitude_horizon
            self._uav = np.ascontiguousarray(np.stack([self.uav_M_c, self.uav_M_s]))
            arrays = (self._terms, self._uav, self.inertia, self._omegas, A, B, self._theta)
            self._args = (N, nx, self.dt, 0.0 if lag_c is None else float(lag_c))
            self._args += tuple(a.ctypes.data for a in arrays)
        else:
            self._qrp = np.array([1, 2, 0])
            self._qrp_buf, self._P1, self._tmp = np.zeros((N, 3)), np.zeros((N, 3, 3)), np.zeros((N, 3, 3))
            self._eye = np.eye(3)

    def __call__(self, r: ReactionTerms, omegas: np.ndarray) -> np.ndarray:
        """Write A(i), B(i) along the horizon into the buffers given at construction.

        Parameters
        ----------
        r : ReactionTerms
            The arm's decomposed reaction (M_d, M_c, M_s, M_l read).
        omegas : numpy.ndarray
            (N, 3) body rates ω̃(i) along the horizon, rad/s.

        Returns
        -------
        numpy.ndarray
            (18,) θ = [vec P1(ω̃(0)), vec P2], a new array.

        Raises
        ------
        numpy.linalg.LinAlgError
            Where I_t - M_d is singular.
        """
        if self.compiled:
            t = self._terms
            t[0], t[1], t[2], t[3] = r.M_d, r.M_c, r.M_s, r.M_l
            self._omegas[:] = omegas
            if self._fn(*self._args):
                raise np.linalg.LinAlgError("attitude LPV: I_t - M_d is singular")
            return self._theta.copy()
        return self._numpy(r, np.asarray(omegas, dtype=float))

    def _numpy(self, r: ReactionTerms, omegas: np.ndarray) -> np.ndarray:
        parts = attitude_parts(r, self.inertia, self.uav_M_c, self.uav_M_s)
        # P1(ω) of every step at once: the same products and sums, entry by entry, as AttitudeParts.P1.
        P1 = self._P1
        qrp = np.take(omegas, self._qrp, axis=1, out=self._qrp_buf)  # (q, r, p) of each ω
        np.multiply(parts.Pc, qrp[:, None, :], out=P1)
        P1 += np.multiply(parts.Ps, omegas[:, None, :], out=self._tmp)
        P1 += parts.Pl
        A_w = self.A[:, :3, :3]  # the ω rows and columns (all of A without the lag state)
        np.multiply(self.dt, P1, out=A_w)
        A_w += self._eye
        b = self.dt * parts.P2
        if self.lag_c is None:
            self.B[:] = b
        else:
            np.multiply(self.lag_c, b, out=self.A[:, :3, 3:])
            np.multiply(1.0 - self.lag_c, b, out=self.B[:, :3])
        return np.concatenate([P1[0].ravel(), parts.P2.ravel()])


class ArmLPVKernel:
    """:func:`~aeromanip.modelling.lpv.arm_lpv` for one arm size and step: ``kernel(a) -> ArmLPV``.

    Compiled when :func:`aeromanip.native.native_enabled` (or as ``compiled`` says).

    Parameters
    ----------
    n : int
        Number of joints; the compiled path takes up to ``MAX_JOINTS``, more use NumPy.
    dt : float
        Sampling time, s.
    scheme : {"euler", "symplectic"}
        The discretisation, as :func:`~aeromanip.modelling.lpv.arm_lpv` takes it.
    compiled : bool, optional
        The C implementation (default: when :func:`aeromanip.native.native_enabled`); NumPy (and a
        warning) when it does not compile.

    Raises
    ------
    ValueError
        Where ``scheme`` is neither ``"euler"`` nor ``"symplectic"``.
    """

    def __init__(self, n: int, dt: float, scheme: str = "euler", *, compiled: bool | None = None):
        if scheme not in ("euler", "symplectic"):
            raise ValueError(f"scheme: expected 'euler' or 'symplectic', got {scheme!r}")
        self.n, self.dt, self.scheme = n, float(dt), scheme
        lib = _library() if native.wanted(compiled) and n <= MAX_JOINTS else None
        self.compiled = lib is not None
        if self.compiled:
            self._fn = lib.arm_lpv
            self._in = np.zeros((3, n, n))
            self._A, self._B, self._phi = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, n)), np.zeros(3 * n * n)
            s_q = self.dt * self.dt if scheme == "symplectic" else 0.0
            m = self._in
            self._args = (n, self.dt, s_q, m[0].ctypes.data, m[1].ctypes.data, m[2].ctypes.data) + tuple(
                a.ctypes.data for a in (self._A, self._B, self._phi)
            )

    def __call__(self, a: ArmTerms) -> ArmLPV:
        """Eqs. (41)-(42) from the arm terms at the scheduling point.

        Parameters
        ----------
        a : ArmTerms
            The arm terms (M, C, Q, T read) of ``n`` joints.

        Returns
        -------
        ArmLPV
            The discrete model, in fresh arrays.

        Raises
        ------
        numpy.linalg.LinAlgError
            Where the arm's mass matrix is singular.
        """
        if not self.compiled:
            return arm_lpv(a, self.dt, self.scheme)
        m = self._in
        m[0], m[1], m[2] = a.M, a.C, a.Q
        if self._fn(*self._args):
            raise np.linalg.LinAlgError("arm LPV: the arm's mass matrix is singular")
        return ArmLPV(A=self._A.copy(), B=self._B.copy(), phi=self._phi.copy(), T=a.T)
