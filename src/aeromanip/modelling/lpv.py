"""LPV forms of the UAV's rotational dynamics (eqs. 22-25) and of the arm (eqs. 39-42).

Both are discrete (explicit Euler with the controller's dt, as eqs. 24 and 41 print them) and affine
in their parameters, each parameter scaling a single matrix entry:

- attitude: x = ω, u = τ + τ̄, A = I + dt P1(ρ), B = dt P2(ρ), with P1 of eq. (25) built from the total
  gyroscopic/reaction coefficients and P2 = (I_t - M_d)^-1; ϑ = [vec(P1), vec(P2)] (18 entries).
- arm: x = [q, dq], u = τ_arm - T, A = [[I, dt I], [dt P2, I + dt P1]], B = [[0], [dt P3]] with
  P1 = -M⁻¹C (multiplies dq), P2 = -M⁻¹Q (multiplies q), P3 = M⁻¹; φ = [vec(P2), vec(P1), vec(P3)].
  The printed text assigns -M⁻¹C and -M⁻¹Q the other way round; the block that
  multiplies q must be -M⁻¹Q. The input is τ - T since G = Q q + T sits on the left of eq. (8).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from aeromanip.modelling.model import ArmTerms, ReactionTerms

__all__ = [
    "AttitudeLPV",
    "AttitudeParts",
    "ArmLPV",
    "arm_base_matrix",
    "arm_lpv",
    "attitude_lpv",
    "attitude_parts",
    "inverse",
]


@dataclass(frozen=True)
class AttitudeLPV:
    """Discrete attitude LPV model (24): ω⁺ = A ω + B (τ + τ̄).

    Parameters
    ----------
    A : numpy.ndarray
        (3, 3) state matrix I + dt P1.
    B : numpy.ndarray
        (3, 3) input matrix dt P2, rad/s per N·m.
    theta : numpy.ndarray
        (18,) scheduling parameters [vec P1, vec P2].
    tau_bar : numpy.ndarray
        (3,) reaction torque τ̄ added to the input, N·m.
    """

    A: np.ndarray
    B: np.ndarray
    theta: np.ndarray
    tau_bar: np.ndarray


@dataclass(frozen=True)
class ArmLPV:
    """Discrete arm LPV model (41): x⁺ = A x + B (τ_arm - T), x = [q, dq].

    Parameters
    ----------
    A : numpy.ndarray
        (2n, 2n) state matrix.
    B : numpy.ndarray
        (2n, n) input matrix.
    phi : numpy.ndarray
        (3 n²,) scheduling parameters [vec P2, vec P1, vec P3].
    T : numpy.ndarray
        (n,) the part T of G = Q q + T, subtracted from the input, N·m.
    """

    A: np.ndarray
    B: np.ndarray
    phi: np.ndarray
    T: np.ndarray


@dataclass(frozen=True)
class AttitudeParts:
    """The ω-free factors of eq. (25): P2 = (I_t − M_d)⁻¹ and P2 times the total coefficient matrices.

    P1(ω) = Pc·diag(q, r, p) + Ps·diag(p, q, r) + Pl (columns scaled), so a whole horizon of ω̃(i)
    shares one model evaluation.

    Parameters
    ----------
    P2 : numpy.ndarray
        (3, 3) (I_t − M_d)⁻¹.
    Pc : numpy.ndarray
        (3, 3) P2 times the total coefficient of the rate products [pq, qr, pr].
    Ps : numpy.ndarray
        (3, 3) P2 times the total coefficient of the squared rates [p², q², r²].
    Pl : numpy.ndarray
        (3, 3) P2 times the coefficient M_l of the rates.
    """

    P2: np.ndarray
    Pc: np.ndarray
    Ps: np.ndarray
    Pl: np.ndarray

    def P1(self, omega: np.ndarray) -> np.ndarray:
        """P1(ω) of eq. (25).

        Parameters
        ----------
        omega : numpy.ndarray
            (3,) body rates (p, q, r), rad/s.

        Returns
        -------
        numpy.ndarray
            (3, 3) P1(ω).
        """
        p, q, r = omega
        return self.Pc * np.array([q, r, p]) + self.Ps * np.array([p, q, r]) + self.Pl


def inverse(M: np.ndarray) -> np.ndarray:
    """M⁻¹ of a small non-singular matrix.

    The adjugate formula for 3 x 3 (on Python floats, ~2 µs), else ``np.linalg.inv`` (whose ~10 µs are
    LAPACK dispatch at this size). Agrees with LAPACK to round-off.

    Parameters
    ----------
    M : numpy.ndarray
        (k, k) matrix.

    Returns
    -------
    numpy.ndarray
        (k, k) inverse, a new array.

    Raises
    ------
    numpy.linalg.LinAlgError
        M is singular (as ``np.linalg.inv``).
    """
    if M.shape != (3, 3):
        return np.linalg.inv(M)
    (a, b, c), (d, e, f), (g, h, i) = M.tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g  # cofactors of the first row
    det = a * A + b * B + c * C
    if det == 0.0 or not math.isfinite(det):
        raise np.linalg.LinAlgError("Singular matrix")
    r = 1.0 / det
    return np.array(
        [
            [A * r, (c * h - b * i) * r, (b * f - c * e) * r],
            [B * r, (a * i - c * g) * r, (c * d - a * f) * r],
            [C * r, (b * g - a * h) * r, (a * e - b * d) * r],
        ]
    )


def attitude_parts(
    r: ReactionTerms, inertia: np.ndarray, uav_M_c: np.ndarray, uav_M_s: np.ndarray
) -> AttitudeParts:
    """The factors of eq. (25) from the reaction terms ``r`` and the UAV's own terms of (5b).

    Parameters
    ----------
    r : ReactionTerms
        The arm's decomposed reaction (M_d, M_c, M_s, M_l read).
    inertia : numpy.ndarray
        (3,) the UAV's principal moments I_t, kg·m².
    uav_M_c : numpy.ndarray
        (3, 3) the UAV's own coefficient of the rate products [pq, qr, pr], kg·m².
    uav_M_s : numpy.ndarray
        (3, 3) the UAV's own coefficient of the squared rates [p², q², r²], kg·m².

    Returns
    -------
    AttitudeParts
        The ω-free factors.
    """
    P2 = inverse(np.diag(inertia) - r.M_d)
    return AttitudeParts(P2=P2, Pc=P2 @ (uav_M_c + r.M_c), Ps=P2 @ (uav_M_s + r.M_s), Pl=P2 @ r.M_l)


def attitude_lpv(
    omega: np.ndarray,
    r: ReactionTerms,
    inertia: np.ndarray,
    uav_M_c: np.ndarray,
    uav_M_s: np.ndarray,
    dt: float,
) -> AttitudeLPV:
    """Eqs. (24)-(25) at the scheduling point (ω = ρ1..3 and the arm terms in ``r``).

    Parameters
    ----------
    omega : numpy.ndarray
        (3,) body rates ρ1..3, rad/s.
    r : ReactionTerms
        The arm's decomposed reaction.
    inertia : numpy.ndarray
        (3,) the UAV's principal moments I_t, kg·m².
    uav_M_c : numpy.ndarray
        (3, 3) the UAV's own coefficient of the rate products [pq, qr, pr], kg·m².
    uav_M_s : numpy.ndarray
        (3, 3) the UAV's own coefficient of the squared rates [p², q², r²], kg·m².
    dt : float
        Sampling time, s.

    Returns
    -------
    AttitudeLPV
        The discrete model.
    """
    parts = attitude_parts(r, inertia, uav_M_c, uav_M_s)
    P1 = parts.P1(omega)
    return AttitudeLPV(
        A=np.eye(3) + dt * P1,
        B=dt * parts.P2,
        theta=np.concatenate([P1.ravel(), parts.P2.ravel()]),
        tau_bar=r.tau_bar,
    )


@functools.lru_cache(maxsize=16)
def _arm_constants(n: int, dt: float, scheme: str) -> tuple[np.ndarray, np.ndarray]:
    """The parameter-free part A0 = [[I, dt I], [0, I]] of the arm model and the row scales (2, 1, 1) of
    its parameter blocks (read-only, shared): s_q = dt² (symplectic, q⁺ = q + dt q̇⁺) or 0 (explicit
    Euler, eq. 41) on the q rows, dt on the q̇ rows."""
    I = np.eye(n)
    A0 = np.block([[I, dt * I], [np.zeros((n, n)), I]])
    scale = np.array([[[dt * dt if scheme == "symplectic" else 0.0]], [[dt]]])
    for a in (A0, scale):
        a.setflags(write=False)
    return A0, scale


def arm_base_matrix(n: int, dt: float) -> np.ndarray:
    """The parameter-free part of the arm model (41), [[I, dt I], [0, I]].

    Parameters
    ----------
    n : int
        Number of joints.
    dt : float
        Sampling time, s.

    Returns
    -------
    numpy.ndarray
        (2n, 2n) matrix, read-only and shared.
    """
    return _arm_constants(n, float(dt), "euler")[0]


def arm_lpv(a: ArmTerms, dt: float, scheme: str = "euler") -> ArmLPV:
    """Eqs. (41)-(42) from the arm terms at the scheduling point.

    ``scheme="euler"`` is eq. (41) as printed (explicit Euler). ``"symplectic"`` updates q with the new
    rate, q⁺ = q + dt q̇⁺: then the input reaches q within the step (dt² P3), as it does in the
    zero-order-held plant; with the explicit form a high-gain MPC believes q cannot move in one step and
    chatters (measured: ±τ_max every 25 ms on ``paper-s1``). Each parameter then scales two entries
    (by dt² and by dt).

    Parameters
    ----------
    a : ArmTerms
        The arm terms at the scheduling point (M, C, Q, T read).
    dt : float
        Sampling time, s.
    scheme : {"euler", "symplectic"}
        The discretisation.

    Returns
    -------
    ArmLPV
        The discrete model.

    Raises
    ------
    ValueError
        Where ``scheme`` is neither ``"euler"`` nor ``"symplectic"``.
    """
    if scheme not in ("euler", "symplectic"):
        raise ValueError(f"scheme: expected 'euler' or 'symplectic', got {scheme!r}")
    n = a.M.shape[0]
    P3 = inverse(a.M)
    # [P2 | P1] = -M⁻¹ [Q | C]: the q and q̇ columns of the accelerations, in one product.
    D = np.matmul(P3, np.concatenate([a.Q, a.C], axis=1))
    np.negative(D, out=D)
    # x⁺ = A x + B u with A = A0 + s ⊗ [P2 | P1], B = s ⊗ P3 stacked over the q rows and the q̇ rows
    # (scales s of _arm_constants). Written in whole blocks: np.block / np.vstack of the pieces cost ~10 µs
    # of Python per call.
    A0, scale = _arm_constants(n, float(dt), scheme)
    A = (scale * D).reshape(2 * n, 2 * n)
    A += A0
    B = (scale * P3).reshape(2 * n, n)
    phi = np.concatenate([D[:, :n].ravel(), D[:, n:].ravel(), P3.ravel()])
    return ArmLPV(A=A, B=B, phi=phi, T=a.T)
