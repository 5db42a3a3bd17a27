"""The per-step LPV model evaluations of the controllers, compiled: eqs. (24)-(25) along the attitude
horizon and eq. (41) (symplectic or explicit) for the arm.

:mod:`aeromanip.modelling.lpv` is the definition (:func:`~aeromanip.modelling.lpv.attitude_parts`,
:func:`~aeromanip.modelling.lpv.arm_lpv`); this module does the same arithmetic every control step in one
C call (a 3 x 3 inverse and a few small products: in NumPy, dozens of ~1 µs dispatches), with the NumPy
path kept as the reference and as the fallback without a compiler (``AEROMANIP_NATIVE=0``). The two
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

_C_SOURCE = r"""
/* LPV model evaluations of aeromanip (aeromanip/modelling/lpv_kernel.py). Row-major doubles. */
#include <math.h>
#include <string.h>

#define MAXN 16

/* inv = a^-1 (n x n) by Gauss-Jordan elimination with partial pivoting; -1 if a is singular. */
static int invert(int n, const double *a, double *inv)
{
    double w[MAXN * MAXN];
    memcpy(w, a, sizeof(double) * n * n);
    for (int i = 0; i < n * n; i++) inv[i] = 0.0;
    for (int i = 0; i < n; i++) inv[i * n + i] = 1.0;
    for (int c = 0; c < n; c++) {
        int p = c;
        double best = fabs(w[c * n + c]);
        for (int r = c + 1; r < n; r++)
            if (fabs(w[r * n + c]) > best) { best = fabs(w[r * n + c]); p = r; }
        if (!(best > 0.0) || !isfinite(best)) return -1;
        if (p != c)
            for (int k = 0; k < n; k++) {
                double t = w[c * n + k]; w[c * n + k] = w[p * n + k]; w[p * n + k] = t;
                t = inv[c * n + k]; inv[c * n + k] = inv[p * n + k]; inv[p * n + k] = t;
            }
        const double d = 1.0 / w[c * n + c];
        for (int k = 0; k < n; k++) { w[c * n + k] *= d; inv[c * n + k] *= d; }
        for (int r = 0; r < n; r++) {
            if (r == c) continue;
            const double f = w[r * n + c];
            if (f == 0.0) continue;
            for (int k = 0; k < n; k++) {
                w[r * n + k] -= f * w[c * n + k];
                inv[r * n + k] -= f * inv[c * n + k];
            }
        }
    }
    return 0;
}

static void matmul3(const double *a, const double *b, double *out)
{
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            double s = 0.0;
            for (int k = 0; k < 3; k++) s += a[r * 3 + k] * b[k * 3 + c];
            out[r * 3 + c] = s;
        }
}

/* Eqs. (24)-(25) along a horizon. terms: M_d, M_c, M_s, M_l (4 x 9) of the reaction; uav: the UAV's own
   M_c, M_s (2 x 9); inertia (3); omegas (N, 3) = w~(i) -> the first 3 rows of A (N, nx, nx) and
   B (N, nx, 3): A[:3, :3] = I + dt P1(w~(i)), B[:3] = (1 - c) dt P2 and, for nx = 6 (the rotor-lag
   state), A[:3, 3:] = c dt P2; the other rows are left alone. theta (18) = [P1(w~(0)), P2].
   P1(w) = Pc diag(q, r, p) + Ps diag(p, q, r) + Pl with P2 = (I_t - M_d)^-1, Pc = P2 (uav M_c + M_c),
   Ps = P2 (uav M_s + M_s), Pl = P2 M_l. */
int attitude_horizon(int N, int nx, double dt, double c_lag, const double *terms, const double *uav,
                     const double *inertia, const double *omegas, double *A, double *B, double *theta)
{
    double m[9], P2[9], Cc[9], Cs[9], Pc[9], Ps[9], Pl[9];
    for (int i = 0; i < 9; i++) m[i] = -terms[i];
    for (int i = 0; i < 3; i++) m[i * 3 + i] += inertia[i];
    if (invert(3, m, P2)) return -1;
    for (int i = 0; i < 9; i++) { Cc[i] = uav[i] + terms[9 + i]; Cs[i] = uav[9 + i] + terms[18 + i]; }
    matmul3(P2, Cc, Pc);
    matmul3(P2, Cs, Ps);
    matmul3(P2, terms + 27, Pl);
    for (int i = 0; i < N; i++) {
        const double *w = omegas + 3 * i;
        const double qrp[3] = {w[1], w[2], w[0]};
        double *Ai = A + nx * nx * i, *Bi = B + nx * 3 * i;
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                const int k = r * 3 + c;
                const double p1 = Pc[k] * qrp[c] + Ps[k] * w[c] + Pl[k], b = dt * P2[k];
                Ai[r * nx + c] = (r == c ? 1.0 : 0.0) + dt * p1;
                if (nx == 6) {
                    Ai[r * nx + 3 + c] = c_lag * b;
                    Bi[k] = (1.0 - c_lag) * b;
                } else {
                    Bi[k] = b;
                }
                if (i == 0) theta[k] = p1;
            }
    }
    for (int k = 0; k < 9; k++) theta[9 + k] = P2[k];
    return 0;
}

/* Eq. (41) with the row scales s_q (q rows: dt^2 symplectic, 0 explicit Euler) and dt (q-dot rows).
   M, C, Q (n, n) -> A (2n, 2n) = [[I, dt I], [0, I]] + [s_q; dt] x [P2 | P1], B (2n, n) = [s_q; dt] x P3,
   phi (3 n^2) = [P2, P1, P3], with P3 = M^-1, P2 = -P3 Q, P1 = -P3 C. */
int arm_lpv(int n, double dt, double s_q, const double *M, const double *C, const double *Q, double *A,
            double *B, double *phi)
{
    double P3[MAXN * MAXN];
    if (n > MAXN || invert(n, M, P3)) return -1;
    const int n2 = 2 * n;
    for (int r = 0; r < n; r++)
        for (int c = 0; c < n; c++) {
            double p2 = 0.0, p1 = 0.0;
            for (int k = 0; k < n; k++) {
                p2 -= P3[r * n + k] * Q[k * n + c];
                p1 -= P3[r * n + k] * C[k * n + c];
            }
            const double eye = r == c ? 1.0 : 0.0, p3 = P3[r * n + c];
            A[r * n2 + c] = eye + s_q * p2;
            A[r * n2 + n + c] = dt * eye + s_q * p1;
            A[(n + r) * n2 + c] = dt * p2;
            A[(n + r) * n2 + n + c] = eye + dt * p1;
            B[r * n + c] = s_q * p3;
            B[(n + r) * n + c] = dt * p3;
            phi[r * n + c] = p2;
            phi[n * n + r * n + c] = p1;
            phi[2 * n * n + r * n + c] = p3;
        }
    return 0;
}
"""

_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double


@functools.cache
def _library() -> ctypes.CDLL | None:
    """The compiled kernels, once per process; None (and a warning) when they do not compile."""
    return native.load_or_warn(_load, "the controllers' LPV evaluations")


def _load() -> ctypes.CDLL:
    lib = native.library_for(_C_SOURCE, "lpv_kernel")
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
