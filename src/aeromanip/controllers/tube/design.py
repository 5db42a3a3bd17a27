"""Offline design of a tube-based LPV-MPC (paper sec. III-B/III-C and IV), shared by the attitude and the arm.

The system is the discrete LPV model ``x+ = A(θ) x + B(θ) u`` whose parameters each scale one matrix
entry (:class:`~aeromanip.sets.EntryMap`). :func:`design_tube` computes, once per configuration, the
ancillary gain K (LQR at a nominal parameter, with a prescribed degree of stability where needed), a Schur
check of A_K(θ) on samples of the parameter box, a terminal weight P that satisfies Definition 1 (49) on
those samples, the one-step disturbance box w̄₁ of (34), and the terminal set X_f (a maximal robust
positively invariant set). The result is a frozen :class:`TubeDesign` that the online MPC
(:mod:`aeromanip.controllers.tube.mpc`) takes as it is.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

from aeromanip.sets import (
    EntryMap,
    HPolytope,
    SetError,
    ZonotopeHull,
    disturbance_box,
    maximal_rpi,
)

__all__ = [
    "TubeDesign",
    "terminal_constraints",
    "design_tube",
    "lqr_gain",
    "matched_gain",
    "rate_bound",
    "TubeDesignError",
]


class TubeDesignError(ValueError):
    """The offline design failed; the message carries the numbers that caused it."""


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: ``K`` with ``u = K x`` (A_K = A + B K) and the DARE solution ``P``.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) state matrix.
    B : numpy.ndarray
        (n, m) input matrix.
    Q : numpy.ndarray
        (n, n) state weight.
    R : numpy.ndarray
        (m, m) input weight.

    Returns
    -------
    K : numpy.ndarray
        (m, n) gain.
    P : numpy.ndarray
        (n, n) solution of the discrete algebraic Riccati equation.
    """
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


@dataclass(frozen=True)
class TubeDesign:
    """Offline ingredients of one tube LPV-MPC.

    Attributes
    ----------
    entry_map : EntryMap
        Parameter structure.
    A0 : numpy.ndarray
        (n, n) parameter-free part of A.
    B0 : numpy.ndarray
        (n, m) parameter-free part of B.
    theta_nominal : numpy.ndarray
        (p,) the design point of K.
    theta_lo : numpy.ndarray
        (p,) lower corner of the sampled parameter box.
    theta_hi : numpy.ndarray
        (p,) upper corner of the sampled parameter box.
    rate_bound : numpy.ndarray
        (p,) Δθ̄, bound on one step's parameter change.
    K : numpy.ndarray
        (m, n) ancillary gain (u = K x).
    P : numpy.ndarray
        (n, n) terminal weight.
    P_source : str
        Where ``P`` came from: "config"; "lyapunov": the nominal cost-to-go of K; "lyapunov-scaled": it
        scaled to hold at every sample; "lmi": the LMI over the samples; "lmi-scaled": it scaled the same
        way.
    lyapunov_margin : float
        The largest eigenvalue of A_Kᵀ P A_K − P + Q + Kᵀ R K over the samples (<= 0: eq. 49 holds), for
        K and, with a matched terminal law, for K_f(θ) too.
    schur_radius : float
        Largest spectral radius of A_K(θ) over the samples and check samples (< 1 required).
    w1 : numpy.ndarray
        (n,) half-widths of one step's W over the whole envelope (online: until a previous plan exists).
    w_offset : numpy.ndarray
        (n,) the input-offset error's share of every W(i|k) (see :func:`design_tube`).
    x_env : numpy.ndarray
        (n,) half-widths of the envelope box bounding x in W.
    u_env : numpy.ndarray
        (m,) half-widths of the envelope box bounding u in W.
    X_f : HPolytope
        Terminal set: maximal RPI set of the LQR closed loop, for every A_K in the convex hull of
        ``vertices`` and every w in ``W_terminal`` (the input-offset error).
    vertices : numpy.ndarray
        (V, n, n) those closed-loop matrices (the nominal and the extreme samples, and the samples that
        :func:`_grown_envelope_set` added); with a matched terminal law, A_cl alone.
    W_terminal : ZonotopeHull
        The input-offset error set (hull of zonotopes; its box is ``w_offset``).
    terminal_robust : bool
        False when the robust terminal set was empty and the disturbance-free (positively invariant) set
        was taken instead.
    terminal_envelope : bool
        True when X_f is moreover invariant under the closed loop at every design and check sample
        (:func:`_envelope_terminal_set`); False: only on the hull of ``vertices``
        (``report['terminal_envelope_note']`` says why).
    terminal_loop : numpy.ndarray or None
        (n, n) A_cl of the matched terminal law (:func:`matched_gain`), or None: the terminal law is K.
        X_f, P and (49) are for this law (:meth:`terminal_gain`, :meth:`terminal_closed_loop`); the tube
        and the fallback use K.
    design_time_s : float
        Wall time of :func:`design_tube`, s.
    report : dict
        Human-readable design numbers (one entry per check).
    """

    entry_map: EntryMap
    A0: np.ndarray
    B0: np.ndarray
    theta_nominal: np.ndarray
    theta_lo: np.ndarray
    theta_hi: np.ndarray
    rate_bound: np.ndarray
    K: np.ndarray
    P: np.ndarray
    P_source: str
    lyapunov_margin: float
    schur_radius: float
    w1: np.ndarray
    w_offset: np.ndarray
    x_env: np.ndarray
    u_env: np.ndarray
    X_f: HPolytope
    vertices: np.ndarray
    W_terminal: ZonotopeHull
    terminal_robust: bool
    terminal_envelope: bool
    terminal_loop: np.ndarray | None
    design_time_s: float
    report: dict = field(default_factory=dict)

    def matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A(θ), B(θ) of the LPV model.

        Parameters
        ----------
        theta : numpy.ndarray
            (p,) scheduling parameters θ.

        Returns
        -------
        A : numpy.ndarray
            (n, n) A(θ).
        B : numpy.ndarray
            (n, m) B(θ).
        """
        return self.entry_map.matrices(theta, self.A0, self.B0)

    def terminal_gain(self, theta: np.ndarray) -> np.ndarray:
        """The terminal law's gain at θ: K, or the matched K_f(θ) of ``terminal_loop``.

        Parameters
        ----------
        theta : numpy.ndarray
            (p,) scheduling parameters θ.

        Returns
        -------
        numpy.ndarray
            (m, n) the gain.

        Raises
        ------
        TubeDesignError
            Where A_cl − A(θ) is not in the range of B(θ) (see :func:`matched_gain`).
        """
        if self.terminal_loop is None:
            return self.K
        return matched_gain(*self.matrices(theta), self.terminal_loop)

    def terminal_closed_loop(self, theta: np.ndarray) -> np.ndarray:
        """A(θ) + B(θ) K_f(θ): the closed loop the terminal set and (49) are designed for.

        Parameters
        ----------
        theta : numpy.ndarray
            (p,) scheduling parameters θ.

        Returns
        -------
        numpy.ndarray
            (n, n) the closed-loop matrix.
        """
        A, B = self.matrices(theta)
        return A + B @ self.terminal_gain(theta)


def rate_bound(
    theta: Callable[[np.ndarray], np.ndarray], rho: np.ndarray, steps: np.ndarray, rates: np.ndarray
) -> np.ndarray:
    """Σ_j |∂θ/∂ρ_j|(ρ) Δρ̄_j: the bound on one period's parameter change |Δθ| at a scheduling point.

    Each signal ρ_j changes by at most ``rates[j]`` per period; the derivatives are central differences.
    The offline designs take its maximum over envelope samples, times a margin.

    Parameters
    ----------
    theta : callable
        ``theta(rho) -> (p,)`` the parameters at a scheduling point.
    rho : numpy.ndarray
        (k,) the scheduling point.
    steps : numpy.ndarray
        (k,) step of the central difference for each ρ_j, in the units of ρ_j.
    rates : numpy.ndarray
        (k,) Δρ̄_j, the largest change of each ρ_j in one period.

    Returns
    -------
    numpy.ndarray
        (p,) the bound on |Δθ|.
    """
    out = np.zeros_like(theta(rho))
    for j, (h, r) in enumerate(zip(steps, rates, strict=True)):
        e = np.zeros_like(rho)
        e[j] = h
        out += np.abs((theta(rho + e) - theta(rho - e)) / (2 * h)) * r
    return out


#: Margin on the scale of K's cost-to-go in :func:`_terminal_weight` ("lyapunov-scaled").
LYAPUNOV_SCALE_MARGIN = 1.5


def _lyapunov_margin(P: np.ndarray, AKs: np.ndarray, QK: np.ndarray) -> float:
    """Largest eigenvalue of A_Kᵀ P A_K − P + QK over the samples; QK (n, n) or one per sample (S, n, n)."""
    lhs = np.einsum("sji,jk,skl->sil", AKs, P, AKs) - P + QK
    return float(np.max(np.linalg.eigvalsh(0.5 * (lhs + lhs.transpose(0, 2, 1)))))


def _terminal_weight(
    P_cfg: np.ndarray, P_dare: np.ndarray, AKs: np.ndarray, QK: np.ndarray
) -> tuple[np.ndarray, str, float]:
    """A P satisfying (49) at every sample: the configured one, else K's nominal cost-to-go, else it scaled.

    (49) reads A_Kᵀ P A_K − P ⪯ −(Q + Kᵀ R K). When K's nominal cost-to-go P is a strict Lyapunov matrix at
    every sample (A_Kᵀ P A_K − P ≺ 0), c·P satisfies (49) for c >= max_s λ_max(QK, −(A_Kᵀ P A_K − P));
    otherwise an LMI over the samples gives P (:func:`_lmi_terminal_weight`).
    """
    for P, src in ((P_cfg, "config"), (P_dare, "lyapunov")):
        margin = _lyapunov_margin(P, AKs, QK)
        if margin <= 1e-9:
            return P, src, margin
    scaled = _scaled_lyapunov(P_dare, AKs, QK)
    if scaled is not None:
        return scaled, "lyapunov-scaled", _lyapunov_margin(scaled, AKs, QK)
    P_lmi = _lmi_terminal_weight(AKs, QK)
    P = _scaled_lyapunov(P_lmi, AKs, QK)  # None only if the cutting planes ran out of rounds
    if P is None:
        return P_lmi, "lmi", _lyapunov_margin(P_lmi, AKs, QK)
    return P, "lmi-scaled", _lyapunov_margin(P, AKs, QK)


def _scaled_lyapunov(P: np.ndarray, AKs: np.ndarray, QK: np.ndarray) -> np.ndarray | None:
    """c·P with c the smallest scale for which (49) holds at every sample, times LYAPUNOV_SCALE_MARGIN
    (at least 1); None when P is not a strict Lyapunov matrix (A_Kᵀ P A_K − P ≺ 0) at every sample.

    The margin is for the envelope between the samples: with 1.01 the paper's attitude design failed (49)
    at 1.6 % of the 1000 fresh samples of tests/unit/test_tube_design.py, with 1.5 at none of them.
    """
    L = np.einsum("sji,jk,skl->sil", AKs, P, AKs) - P
    L = 0.5 * (L + L.transpose(0, 2, 1))
    if float(np.max(np.linalg.eigvalsh(L))) >= 0:
        return None
    QKs = np.broadcast_to(QK, L.shape)
    c = max(float(np.max(scipy.linalg.eigvalsh(q, -Li))) for q, Li in zip(QKs, L, strict=True))
    c *= LYAPUNOV_SCALE_MARGIN
    return max(c, 1.0) * P


def _lmi_terminal_weight(
    AKs: np.ndarray, QK: np.ndarray, rounds: int = 12, per_round: int = 16
) -> np.ndarray:
    """An LMI for (49): min trace P s.t. A_Kᵀ P A_K − P + 1.05 (Q + Kᵀ R K) ⪯ 0 on the samples.

    Solved offline with cvxpy/Clarabel on a working set of samples (cutting planes): the ``per_round``
    least stable first, then each round the ``per_round`` samples at which the last P violates (49)
    most, until none does or ``rounds`` run out (adding every violator at once makes the working set, and
    each solve, grow with the number of samples).
    """
    import cvxpy as cp

    n = QK.shape[-1]
    QKs = np.broadcast_to(QK, AKs.shape)
    active = list(np.argsort([-np.abs(np.linalg.eigvals(a)).max() for a in AKs])[:per_round])
    P_val = None
    for _ in range(rounds):
        P = cp.Variable((n, n), symmetric=True)
        cons = [P >> QKs[0]]  # implied by (49) below (P ⪰ 1.05 QK_s); keeps the solver's P away from 0
        cons += [AKs[i].T @ P @ AKs[i] - P + 1.05 * QKs[i] << 0 for i in active]
        prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
        prob.solve(solver=cp.CLARABEL)
        if P.value is None:
            raise TubeDesignError(
                f"no terminal weight: the LMI of (49) over {len(active)} parameter samples is infeasible "
                f"({prob.status}); shrink the envelope (controller.tube)"
            )
        P_val = 0.5 * (P.value + P.value.T)
        lhs = np.einsum("sji,jk,skl->sil", AKs, P_val, AKs) - P_val + QKs
        worst = np.linalg.eigvalsh(lhs).max(axis=1)
        worst[active] = -np.inf
        bad = np.flatnonzero(worst > 1e-9)
        if not bad.size:
            break
        active += [int(i) for i in bad[np.argsort(-worst[bad])][:per_round]]
    return P_val


def _terminal_set(
    family: np.ndarray, W: ZonotopeHull, X: HPolytope, U_K: HPolytope
) -> tuple[HPolytope, bool, str]:
    """X_f, whether it is robust, and why not: the maximal RPI set of the closed loops ``family`` under W
    within X ∩ U_K, else (W too large: said in the note) the maximal positively invariant one."""
    try:
        return maximal_rpi(family, W, X, U_K), True, ""
    except SetError as exc:
        note = f"robust terminal set empty ({exc}); using the maximal positively invariant set"
    return maximal_rpi(family, None, X, U_K), False, note


#: Factor on the residual zonotopes of :func:`_envelope_terminal_set`, for the envelope between the samples
#: (a margin, not a bound: with it the paper's attitude set without the lag keeps -0.0098 of invariance
#: margin at 1000 fresh samples, benchmarks/tube_diagnostics.py --only envelope).
ENVELOPE_RESIDUAL_MARGIN = 1.1


def _hull_residuals(AKs: np.ndarray, family: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """R_s = A_K(θ_s) − Σ_v λ_sv A_v (S, n, n): each closed loop less a convex combination of ``family``.

    λ_s is the non-negative least-squares fit of A_K(θ_s) by the family in the metric of the box
    ``scale`` (n,) (entry (i, j) weighted by scale_j / scale_i: its effect on the box, relative to it), with
    Σ λ = 1 as a heavily weighted extra row and then imposed exactly. Whatever λ the fit returns, the
    split A_K(θ_s) = Σ λ A_v + R_s is exact; a better fit only makes R_s smaller.
    """
    weight = scale[None, :] / scale[:, None]
    fam = (family * weight).reshape(family.shape[0], -1).T
    row = 1e3
    lhs = np.vstack([fam, np.full((1, fam.shape[1]), row)])
    out = np.empty_like(AKs)
    for s, AK in enumerate(AKs):
        lam, _ = scipy.optimize.nnls(lhs, np.append((AK * weight).ravel(), row))
        lam /= lam.sum()
        out[s] = AK - np.tensordot(lam, family, axes=1)
    return out


def _box(P: HPolytope) -> np.ndarray:
    """Half-widths (n,) of the smallest origin-centred box holding P (2n LPs)."""
    return np.array([max(P.support(e), P.support(-e)) for e in np.eye(P.dim)])


def _envelope_terminal_set(
    X_f: HPolytope, family: np.ndarray, AKs: np.ndarray, W: ZonotopeHull | None, U_K: HPolytope
) -> tuple[HPolytope | None, np.ndarray, str]:
    """An RPI set for every closed loop of ``AKs`` (the envelope samples), not only the hull of ``family``.

    Each sample's loop is a point of conv(family) plus a residual R_s (:func:`_hull_residuals`). Inside
    ``X_f``, whose box is b, R_s x lies in the zonotope R_s diag(b) [−1, 1]ⁿ, so the maximal RPI set of
    the family within X_f under W ⊕ hull_s(R_s diag(b) [−1, 1]ⁿ) (times ENVELOPE_RESIDUAL_MARGIN) is RPI
    under every sample's loop and W. Returns that set (None when it is empty), the box of the residual
    disturbance (n,) and, when empty, why.
    """
    b = _box(X_f)
    residual = ZonotopeHull(_hull_residuals(AKs, family, b) * b * ENVELOPE_RESIDUAL_MARGIN)
    box = residual.interval_hull()
    try:
        return maximal_rpi(family, (W, residual), X_f, U_K), box, ""
    except SetError as exc:
        return None, box, f"not invariant over the envelope samples ({exc})"


#: Sizes the terminal set's family is grown to, in turn, while the envelope set is empty
#: (:func:`_grown_envelope_set`). The paper's rotor-lag attitude design finds it at 24 loops (its report's
#: ``terminal_vertices``; 364 rows, benchmarks/tube_diagnostics.py --only terminal_region).
FAMILY_SIZES = (12, 16, 24)


def _grow_family(family: np.ndarray, AKs: np.ndarray, b: np.ndarray, size: int) -> np.ndarray:
    """``family`` with samples of ``AKs`` appended until it has ``size`` loops: each time the one whose
    residual to the family's hull (:func:`_hull_residuals`) moves the box ``b`` most, relative to it."""
    while family.shape[0] < size:
        R = _hull_residuals(AKs, family, b)
        family = np.concatenate([family, AKs[np.argmax((np.abs(R) @ b / b).max(axis=1))][None]])
    return family


def _grown_envelope_set(
    X_f: HPolytope,
    family: np.ndarray,
    AKs: np.ndarray,
    W: ZonotopeHull | None,
    X: HPolytope,
    U_K: HPolytope,
    sizes: tuple[int, ...] = FAMILY_SIZES,
) -> tuple[HPolytope, np.ndarray, bool, np.ndarray, str]:
    """The envelope set of :func:`_envelope_terminal_set`, growing the family (:func:`_grow_family`) to
    each of ``sizes`` in turn while it is empty: a larger family leaves smaller residuals.

    ``X_f`` is the maximal RPI set of ``family`` under W in X ∩ U_K. Returns the terminal set, its family,
    whether it holds over the envelope samples, the last residual box and, if not, why. When no size
    gives an envelope set, ``X_f`` and ``family`` are returned unchanged: a larger family's hull set
    has more rows and is still not invariant over the samples.
    """
    hull, loops, notes = X_f, family, []
    for size in (family.shape[0], *(k for k in sizes if k > family.shape[0])):
        if size > loops.shape[0]:
            loops = _grow_family(loops, AKs, _box(hull), size)
            try:
                hull = maximal_rpi(loops, W, X, U_K)
            except SetError as exc:
                notes.append(f"{size} loops: their hull set is empty ({exc})")
                break
        X_env, box, note = _envelope_terminal_set(hull, loops, AKs, W, U_K)
        if X_env is not None:
            return X_env, loops, True, box, ""
        notes.append(f"{size} loops: {note}")
        # Every RPI set contains its disturbance set (x = 0 is in it): a residual box beyond the set's
        # own leaves nothing at this size, and the few loops a larger family adds will not close that.
        reach = _box(hull) - (0.0 if W is None else W.interval_hull())
        if np.any(box > reach):
            i = int(np.argmax(box / np.maximum(reach, 1e-12)))
            notes.append(
                f"the residual box exceeds what the set leaves (state {i}: {box[i]:.3g} > {reach[i]:.3g}), "
                "so no larger family is tried"
            )
            break
    return X_f, family, False, box, "; ".join(notes)


def _minimal_rpi_share(AK: np.ndarray, W: ZonotopeHull, O: HPolytope, steps: int = 300) -> float:
    """max_r h_{F_∞}(F_r) / f_r: how much of the tightest row of O the minimal RPI set F_∞ = ⊕_k A_K^k W of
    the closed loop ``AK`` takes (truncated after ``steps`` terms: A_K Schur). Above 1 no RPI set of this
    loop fits in O, as every RPI set contains F_∞."""
    total, M = np.zeros(O.n_rows), O.F.copy()
    for _ in range(steps):
        total += W.support(M)
        M = M @ AK
    return float(np.max(total / O.f))


def terminal_constraints(
    x_env: np.ndarray, K: np.ndarray, u_max: np.ndarray, input_fraction: float
) -> tuple[HPolytope, HPolytope]:
    """X and U_K of the terminal set: the state envelope box and the share of the actuator box for K x.

    Parameters
    ----------
    x_env : numpy.ndarray
        (n,) half-widths of the state envelope box |x| <= x_env.
    K : numpy.ndarray
        (m, n) the gain, or (S, m, n) each of the gains of a scheduled terminal law.
    u_max : numpy.ndarray
        (m,) half-widths of the actuator box.
    input_fraction : float
        Share of the actuator box for |K x| <= input_fraction · u_max (the rest of the actuator box is
        left for the per-step input offsets).

    Returns
    -------
    X : HPolytope
        The state box.
    U_K : HPolytope
        The rows ``|K x| <= input_fraction · u_max``, for every gain.
    """
    u_f = input_fraction * np.asarray(u_max, float)
    gains = np.asarray(K, float).reshape(-1, *np.shape(K)[-2:])
    rows = np.concatenate([np.vstack([k, -k]) for k in gains])
    return HPolytope.box(-x_env, x_env), HPolytope(rows, np.tile(np.concatenate([u_f, u_f]), len(gains)))


#: Largest entry of |A + B K_f − A_cl| (relative to max(1, max |A_cl|)) at which a sample's computed-torque
#: gain counts as matching the terminal loop exactly (:func:`matched_gain`).
MATCH_TOL = 1e-9


def matched_gain(A: np.ndarray, B: np.ndarray, A_cl: np.ndarray) -> np.ndarray:
    """K_f with A + B K_f = A_cl (least squares), the terminal law that makes the closed loop ``A_cl``.

    At this parameter: computed torque for the arm (the columns of A_cl − A lie in the range of B).

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) A(θ).
    B : numpy.ndarray
        (n, m) B(θ).
    A_cl : numpy.ndarray
        (n, n) the closed loop to match.

    Returns
    -------
    numpy.ndarray
        (m, n) K_f.

    Raises
    ------
    TubeDesignError
        A_cl − A is not in the range of B (residual above MATCH_TOL).
    """
    K_f = np.linalg.lstsq(B, A_cl - A, rcond=None)[0]
    residual = float(np.abs(A + B @ K_f - A_cl).max())
    if residual > MATCH_TOL * max(1.0, float(np.abs(A_cl).max())):
        raise TubeDesignError(
            f"terminal_loop: A(θ) + B(θ) K_f = A_cl has no solution at a sample (residual {residual:.3g}); "
            "the matched terminal law needs A_cl − A(θ) in the range of B(θ)"
        )
    return K_f


def design_tube(
    entry_map: EntryMap,
    A0: np.ndarray,
    B0: np.ndarray,
    theta_samples: np.ndarray,
    theta_nominal: np.ndarray,
    rate_bound: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P_cfg: np.ndarray,
    u_max: np.ndarray,
    x_env: np.ndarray,
    u_env: np.ndarray,
    input_fraction: float,
    max_vertices: int = 8,
    offset: ZonotopeHull | None = None,
    R_ancillary: np.ndarray | None = None,
    check_samples: np.ndarray | None = None,
    terminal_loop: np.ndarray | None = None,
) -> TubeDesign:
    """Offline design of a tube LPV-MPC (see the module docstring).

    Parameters
    ----------
    entry_map : EntryMap
        Parameter structure of the LPV model.
    A0 : numpy.ndarray
        (n, n) parameter-free part of A.
    B0 : numpy.ndarray
        (n, m) parameter-free part of B.
    theta_samples : numpy.ndarray
        (S, p) parameters at samples of the operating envelope.
    theta_nominal : numpy.ndarray
        (p,) design point of K.
    rate_bound : numpy.ndarray
        (p,) Δθ̄.
    Q : numpy.ndarray
        (n, n) state weight (Table II).
    R : numpy.ndarray
        (m, m) input weight (Table II).
    P_cfg : numpy.ndarray
        (n, n) configured terminal weight (Table II).
    u_max : numpy.ndarray
        (m,) half-widths of the actuator box U.
    x_env : numpy.ndarray
        (n,) half-widths of the envelope box used to bound x in w (within the state box); also the state
        box of the terminal set.
    u_env : numpy.ndarray
        (m,) half-widths of the envelope box used to bound u in w (<= u_max + the input offsets).
    input_fraction : float
        Share of the actuator box the terminal set may use for u = K x.
    max_vertices : int, default 8
        Extreme samples (least stable first) besides the nominal in the terminal set's family.
    offset : ZonotopeHull, optional
        Per-step disturbance from the error of the input offset (τ̄ of the attitude, T of the arm:
        u = τ + τ̄ is known only as well as the accelerations it is evaluated at), as the hull of its
        zonotopes at samples of the envelope. Its box is added to every W(i|k); the set itself is the
        terminal set's disturbance. None: zero.
    R_ancillary : numpy.ndarray, optional
        (m, m) input weight of the ancillary LQR gain K (None: R, the MPC's).
    check_samples : numpy.ndarray, optional
        (S', p) further parameters at which K must be Schur and P satisfy (49) as well, and whose closed
        loops the terminal set must hold under (with the design samples'; see
        :func:`_envelope_terminal_set`); None: none.
    terminal_loop : numpy.ndarray, optional
        (n, n) A_cl of a matched terminal law (:func:`matched_gain`): X_f and P are designed for
        u = K_f(θ) x with A(θ) + B(θ) K_f(θ) = A_cl at every θ, so the terminal closed loop is A_cl over
        the whole parameter box and only the input constraint |K_f(θ) x| <= the input share depends on θ
        (imposed at every design and check sample). None: the terminal law is the ancillary K.

    Returns
    -------
    TubeDesign
        The offline ingredients.

    Raises
    ------
    TubeDesignError
        K does not stabilise every sample, no terminal weight satisfies (49), or the terminal set is
        empty; the message has the numbers.
    """
    t0 = time.perf_counter()
    n = B0.shape[0]
    if offset is None:
        offset = ZonotopeHull(np.zeros((1, n, 1)))
    w_offset = offset.interval_hull()
    # K must be Schur and P satisfy (49) at the design samples and the further check samples: at the
    # design samples alone, the arm's K reached a spectral radius of 1.03 at corners of the envelope and
    # its P failed (49) at 0.8 % of fresh envelope samples (benchmarks/tube_diagnostics.py --only corners).
    checks = np.empty(0) if check_samples is None else np.asarray(check_samples, float)
    checks = checks.reshape(-1, theta_samples.shape[1])
    mats = [entry_map.matrices(th, A0, B0) for th in np.concatenate([theta_samples, checks])]

    def closed_loops(K: np.ndarray) -> tuple[np.ndarray, float]:
        AKs = np.array([a + b @ K for a, b in mats])
        return AKs, float(np.max(np.abs(np.linalg.eigvals(AKs))))

    A_nom, B_nom = entry_map.matrices(theta_nominal, A0, B0)
    R_K = R if R_ancillary is None else R_ancillary
    # The ancillary gain only shapes the tube, the terminal set and the fallback; the MPC's cost keeps
    # Q and R. When the LQR gain at the nominal point does not stabilise every sample, it is designed
    # with a prescribed degree of stability α (LQR of (A/α, B/α): nominal closed-loop poles inside the
    # circle of radius α, the pole-placement-by-LQR of the paper's ref. [50]), lowering α until it does.
    # With Table II's arm weights (Q = 100 I on q and q̇ alike) the nominal q-modes sit at 0.975 and the
    # Euler-discretised arm's stiffness variation pushes half the samples past 1.
    for alpha in (1.0, 0.95, 0.9, 0.85, 0.8, 0.7, 0.6, 0.5):
        K, _ = lqr_gain(A_nom / alpha, B_nom / alpha, Q, R_K)
        AKs_all, radius = closed_loops(K)
        if radius < 1.0:
            break
    stability_degree = float(alpha)
    AK_nom = A_nom + B_nom @ K
    # The cost-to-go of this gain at the nominal point: (49) with equality there.
    P_dare = scipy.linalg.solve_discrete_lyapunov(AK_nom.T, Q + K.T @ R @ K)
    if radius >= 1.0:
        raise TubeDesignError(
            f"no LQR gain stabilises every parameter sample (max spectral radius of A_K = {radius:.4f} "
            f">= 1 down to a prescribed stability degree of {alpha}); shrink the envelope (controller.tube)"
        )
    # The terminal law: K itself, or the matched K_f(θ) of terminal_loop at every sample. With a matched
    # law P satisfies (49) for it and, as without one, for K (the MPC's terminal cost bounds the cost-to-go
    # of either law; for the paper's arm it is K's alone, benchmarks/tube_diagnostics.py --only
    # terminal_law).
    AK_f, QK = AKs_all, Q + K.T @ R @ K
    gains = K
    if terminal_loop is not None:
        A_cl = np.asarray(terminal_loop, float)
        gains = np.array([matched_gain(a, b, A_cl) for a, b in mats])
        AK_f = np.concatenate([AKs_all, np.broadcast_to(A_cl, AKs_all.shape)])
        QK = np.concatenate(
            [np.broadcast_to(QK, AKs_all.shape), Q + np.einsum("sji,jk,skl->sil", gains, R, gains)]
        )
    P, P_source, lyap = _terminal_weight(P_cfg, P_dare, AK_f, QK)

    # W per prediction step over the whole envelope (used online before there is a previous plan).
    w1 = disturbance_box(entry_map, rate_bound, x_env, u_env, 1)
    # Terminal set: X_f must hold the actual state under u = K x, x+ = A_K(θ) x + w, for every θ of the
    # envelope and w in the input-offset error set. A_K(θ) is affine in θ, so invariance under the closed
    # loops at the extreme samples (min and max of every θ_j) and the nominal gives invariance on their
    # convex hull (the rest of the envelope: _envelope_terminal_set below). The parameter drift of (30)
    # is not a further disturbance here: it is the difference between A_K(θ) and the prediction's
    # A_K(θ̃), and A_K(θ) is already any closed loop of the family.
    # (Treating the whole parameter offset as a disturbance, |ΔB u| over the envelope, instead empties the
    # set for the paper's UAM: the arm's inertia about the UAV CoM changes P2 = (I_t − M_d)^-1 by ~2x over
    # the joints.)
    lo, hi = theta_samples.min(axis=0), theta_samples.max(axis=0)
    if terminal_loop is None:
        # The least stable closed loops matter most; more vertices multiply the work of the iteration.
        AKs = AKs_all[: theta_samples.shape[0]]
        radii = np.abs(np.linalg.eigvals(AKs)).max(axis=1)
        picks = np.unique(np.concatenate([theta_samples.argmin(axis=0), theta_samples.argmax(axis=0)]))
        picks = picks[np.argsort(-radii[picks])][:max_vertices]
        family = np.concatenate([AK_nom[None], AKs[picks]])
    else:
        family = A_cl[None]
    X, U_K = terminal_constraints(x_env, gains, u_max, input_fraction)
    X_f, robust, note = _terminal_set(family, offset, X, U_K)
    if not robust:
        share = _minimal_rpi_share(family[0], offset, X.intersect(U_K))
        note += (
            f"; the minimal RPI set of the nominal closed loop alone reaches {share:.1%} of the tightest "
            "constraint of X ∩ U_K (above 100 % no RPI set exists inside the constraints for this law)"
        )
    if terminal_loop is None:
        # Invariance on the hull of the family misses most of the envelope (θ has 18 to 54 dimensions,
        # the family 9 members): shrink X_f until it absorbs every sample's distance to that hull too,
        # with a larger family where that is empty.
        X_f, family, on_envelope, residual_box, envelope_note = _grown_envelope_set(
            X_f, family, AKs_all, offset if robust else None, X, U_K
        )
    else:  # the terminal closed loop is A_cl at every θ: nothing is left over
        on_envelope, residual_box, envelope_note = True, np.zeros(n), ""
    report = {
        "schur_radius_max": radius,
        "stability_degree": stability_degree,
        "terminal_law": "ancillary K" if terminal_loop is None else "matched: A(θ) + B(θ) K_f(θ) = A_cl",
        "P_source": P_source,
        "lyapunov_margin": lyap,
        "w1": w1.tolist(),
        "w_offset": w_offset.tolist(),
        "terminal_vertices": int(family.shape[0]),
        "terminal_robust": robust,
        "terminal_note": note,
        "terminal_rows": int(X_f.F.shape[0]),
        "terminal_envelope": on_envelope,
        "terminal_envelope_note": envelope_note,
        "terminal_residual_box": residual_box.tolist(),
        "samples": int(theta_samples.shape[0]),
        "check_samples": int(AKs_all.shape[0]),
    }
    return TubeDesign(
        entry_map=entry_map,
        A0=A0,
        B0=B0,
        theta_nominal=theta_nominal,
        theta_lo=lo,
        theta_hi=hi,
        rate_bound=rate_bound,
        K=K,
        P=P,
        P_source=P_source,
        lyapunov_margin=lyap,
        schur_radius=radius,
        w1=w1,
        w_offset=w_offset,
        x_env=np.asarray(x_env, float),
        u_env=np.asarray(u_env, float),
        X_f=X_f,
        vertices=family,
        W_terminal=offset,
        terminal_robust=robust,
        terminal_envelope=on_envelope,
        terminal_loop=None if terminal_loop is None else A_cl,
        design_time_s=time.perf_counter() - t0,
        report=report,
    )
