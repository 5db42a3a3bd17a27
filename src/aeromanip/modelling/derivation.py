"""From the Newton-Euler expressions to every term the controllers and the model need.

Coupling modes (DESIGN.md §3). The base proper acceleration ``a0`` of the recursion is

- ``paper``: ``a0 = [0, 0, f_z / m_total]`` (the paper's v_dot_0; exact in hover);
- ``exact``: the algebraic loop solved in closed form. The arm's force on the body is
  ``F1 = m_arm a0 + F1_rest`` (the recursion propagates ``a0`` by rotations only, so its coefficient is
  ``m_arm I``), and ``m_uav a0 = f_z e3 - F1`` gives ``a0 = (f_z e3 - F1_rest) / m_total``.

Either way the arm terms become functions of (q, dq, ddq, w, dw, f_z). Coefficients are extracted
by differentiation, never by expansion:

- eq. (10): ``M_d = d tau/d dw``; ``M_c``, ``M_s`` from the Hessian in ``w``; ``M_l = d tau/d w`` at ``w = 0``;
  ``tau_bar`` = the rest (it depends on q, dq, ddq and f_z);
- eq. (11): ``M_f = d f/d f_z``, ``f_bar = f`` at ``f_z = 0``;
- eq. (8): ``M = d tau/d ddq``, ``G = tau`` at ``dq = ddq = 0``, ``C(q, dq, w) = d tau/d dq`` evaluated at
  ``dq / 2`` (exact because tau is quadratic in dq: then ``C dq`` reproduces the velocity terms);
- eq. (39): ``G = Q q + T`` by the sinc substitution ``sin(a) -> sinc(a) a`` (see :func:`_sinc_split`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import sympy as sp

from aeromanip.modelling import newton_euler as ne
from aeromanip.modelling.codegen import FunctionSpec
from aeromanip.params import UAMParams

__all__ = ["COUPLINGS", "derive"]

COUPLINGS = ("paper", "exact")


def _jac(exprs: Sequence[sp.Expr], syms: Sequence[sp.Symbol]) -> list[list[sp.Expr]]:
    return [[sp.diff(e, x) for x in syms] for e in exprs]


def _subs(exprs: Sequence[sp.Expr], mapping: dict) -> list[sp.Expr]:
    return [e.xreplace(mapping) for e in exprs]


def _flat(rows: Sequence[Sequence[sp.Expr]]) -> list[sp.Expr]:
    return [e for row in rows for e in row]


class _LinearInA0:
    """``X = X0 + J a0`` with J independent of everything but q, and ``a0 = A`` of the coupling mode.

    ``map(op)`` applies a scalar operation that is linear and leaves q-functions alone (a derivative in
    a velocity, acceleration or f_z; a substitution of those symbols): op(X) = op(X0) + J op(A).
    """

    def __init__(self, X0: list[sp.Expr], J: list[list[sp.Expr]], A: list[sp.Expr]):
        self.X0, self.J, self.A = X0, J, A

    def map(self, op) -> list[sp.Expr]:
        opA = [op(a) for a in self.A]
        return [op(x) + sum(j * a for j, a in zip(row, opA)) for x, row in zip(self.X0, self.J)]


def _sinc_split(G: Sequence[sp.Expr], q: Sequence[sp.Symbol]) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """Write ``G(q) = Q(q) q + T(q)`` with the sinc substitution of eq. (39).

    Each ``sin(q_j)`` becomes ``sinc(q_j) * z_j`` with a fresh symbol ``z_j``; sinc and cos keep the
    true angle. The result is a polynomial in z with coefficients in the frozen (sinc, cos) values,
    ``T = G(z = 0)``, and ``Q q`` collects all terms of degree >= 1 in z, split between the z_j by
    Euler's identity for homogeneous parts: ``Q_j = integral_0^1 dG/dz_j (s z) ds``, evaluated exactly by
    Gauss-Legendre quadrature (the integrand is a polynomial in s of degree < 2 * nodes).
    """
    n = len(q)
    z = sp.symbols(f"z1:{n + 1}", real=True)
    sinc = sp.Function("sincq")
    sub = {sp.sin(q[j]): sinc(q[j]) * z[j] for j in range(n)}
    Gz = [g.xreplace(sub) for g in G]
    leftover = [g for g in Gz if any(isinstance(a, sp.sin) for a in g.atoms(sp.sin))]
    if leftover:  # sines of sums of angles would need the same treatment; the recursion makes none
        raise RuntimeError("unexpected sine argument in G; only sin(q_j) is handled")
    T = [g.xreplace(dict.fromkeys(z, 0)) for g in Gz]
    nodes, weights = _gauss_legendre_01(n + 2)
    dG = _jac(Gz, z)
    Q = []
    for row in dG:
        Q.append(
            [
                sum(wk * d.xreplace({z[j]: sk * q[j] for j in range(n)}) for sk, wk in zip(nodes, weights))
                for d in row
            ]
        )
    return _flat(Q), T


def _gauss_legendre_01(k: int) -> tuple[list[sp.Float], list[sp.Float]]:
    """Nodes and weights of k-point Gauss-Legendre quadrature on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(k)
    return [sp.Float((xi + 1) / 2, 17) for xi in x], [sp.Float(wi / 2, 17) for wi in w]


def derive(uam: UAMParams, coupling: str) -> dict[str, FunctionSpec]:
    """All generated functions of the model of ``uam`` in ``coupling`` mode (see module docstring)."""
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling: expected one of {COUPLINGS}, got {coupling!r}")
    n = uam.arm.n
    s = ne.ArmSymbols.make(n)
    res = ne.newton_euler(uam.arm, s)
    m_total = sp.Rational(repr(uam.m_total))

    q, dq, ddq, w, dw, fz = list(s.q), list(s.dq), list(s.ddq), list(s.w), list(s.dw), s.f_z
    a0s = list(s.a0)
    a0_zero = dict.fromkeys(a0s, 0)
    # Every output X of the recursion is linear in a0 with a coefficient that depends on q only:
    # X = X0 + J_X a0. Substituting the exact a0 (itself a long expression) and differentiating the
    # result costs minutes for 3 links; applying each linear operation to X0 and to a0 separately
    # and recombining (chain rule) costs seconds.
    if coupling == "paper":
        A = [sp.S.Zero, sp.S.Zero, fz / m_total]
    else:
        rest = _subs(res.base_force, a0_zero)
        A = [-rest[0] / m_total, -rest[1] / m_total, (fz - rest[2]) / m_total]

    def split(exprs: Sequence[sp.Expr], sign: int = 1) -> _LinearInA0:
        exprs = [sign * e for e in exprs]
        return _LinearInA0(_subs(exprs, a0_zero), _jac(exprs, a0s), A)

    tau_j = split(res.joint_torque)
    f_rea = split(res.base_force, -1)
    t_rea = split(res.base_torque, -1)

    zero_wdw = dict.fromkeys(w + dw, 0)

    def at_rest(e: sp.Expr) -> sp.Expr:
        return e.xreplace(zero_wdw)

    # --- eq. (10): reaction torque decomposition ------------------------------------------------
    M_d = _flat(zip(*[t_rea.map(lambda e, x=x: at_rest(sp.diff(e, x))) for x in dw]))
    M_l = _flat(zip(*[t_rea.map(lambda e, x=x: at_rest(sp.diff(e, x))) for x in w]))
    pairs_c = [(w[0], w[1], 1), (w[1], w[2], 1), (w[0], w[2], 1)]  # columns pq, qr, pr
    pairs_s = [(x, x, sp.Rational(1, 2)) for x in w]  # columns p^2, q^2, r^2
    M_c = _flat(zip(*[t_rea.map(lambda e, a=a, b=b, c=c: c * at_rest(sp.diff(e, a, b))) for a, b, c in pairs_c]))
    M_s = _flat(zip(*[t_rea.map(lambda e, a=a, b=b, c=c: c * at_rest(sp.diff(e, a, b))) for a, b, c in pairs_s]))
    tau_bar = t_rea.map(at_rest)
    # --- eq. (11): reaction force decomposition -------------------------------------------------
    M_f = f_rea.map(lambda e: sp.diff(e, fz))
    f_bar = f_rea.map(lambda e: e.xreplace({fz: 0}))
    # --- eq. (5b): the UAV's own gyroscopic terms, -w x I w = M_c [pq qr pr] + M_s [p^2 q^2 r^2] -
    I_uav = sp.diag(*ne.rational_vector(uam.uav.inertia))
    wv = sp.Matrix(w)
    gyro = list(-wv.cross(I_uav * wv))
    U_c = _flat(zip(*[[c * sp.diff(e, a, b) for e in gyro] for a, b, c in pairs_c]))
    U_s = _flat(zip(*[[c * sp.diff(e, a, b) for e in gyro] for a, b, c in pairs_s]))
    # --- eq. (8) and (39): the arm ------------------------------------------------------------------
    zero_acc = dict.fromkeys(ddq, 0)
    zero_vel = dict.fromkeys(dq, 0) | zero_acc
    half_dq = {d: d / 2 for d in dq}
    M_arm = _flat(zip(*[tau_j.map(lambda e, x=x: sp.diff(e, x)) for x in ddq]))
    C = _flat(zip(*[tau_j.map(lambda e, x=x: sp.diff(e.xreplace(zero_acc), x).xreplace(half_dq)) for x in dq]))
    G = tau_j.map(lambda e: e.xreplace(zero_vel))
    Q_arm, T_arm = _sinc_split(G, q)
    # --- floating-base forward dynamics in (dw, ddq) ------------------------------------------------
    # rows: I dw + w x I w - tau_rea = tau_uav ; tau_joint = tau_arm
    acc_syms = dw + ddq
    zero_dd = dict.fromkeys(acc_syms, 0)
    I_dw = list(I_uav * sp.Matrix(dw))
    dT = [t_rea.map(lambda e, x=x: sp.diff(e, x)) for x in acc_syms]  # dT[j][k] = d tau_rea_k / d x_j
    dJ = [tau_j.map(lambda e, x=x: sp.diff(e, x)) for x in acc_syms]
    M_full = [sp.diff(I_dw[k], x) - dT[j][k] for k in range(3) for j, x in enumerate(acc_syms)]
    M_full += [dJ[j][k] for k in range(n) for j in range(len(acc_syms))]
    t_rea_0 = t_rea.map(lambda e: e.xreplace(zero_dd))
    bias = [-gyro[k] - t_rea_0[k] for k in range(3)] + tau_j.map(lambda e: e.xreplace(zero_dd))
    f_rea_full = f_rea.map(lambda e: e)  # the undecomposed wrench with a0 of the mode
    t_rea_full = t_rea.map(lambda e: e)

    nl = f"n_l = {n}"
    return {
        "reaction_torque_terms": FunctionSpec(
            [q, dq, ddq, [fz]],
            M_d + M_c + M_s + M_l + tau_bar,
            f"Eq. (10), coupling={coupling}. Args: q (n), dq (n), ddq (n), [f_z]; {nl}. Returns 39 floats: "
            "M_d (3x3 row-major), M_c (3x3, columns pq, qr, pr), M_s (3x3, columns p^2, q^2, r^2), "
            "M_l (3x3), tau_bar (3); body frame, N m.",
        ),
        "reaction_force_terms": FunctionSpec(
            [q, dq, ddq, w, dw],
            M_f + f_bar,
            f"Eq. (11), coupling={coupling}. Args: q, dq, ddq (n each), w (3), dw (3). Returns M_f (3), "
            "f_bar (3); body frame, N.",
        ),
        "reaction_wrench": FunctionSpec(
            [q, dq, ddq, w, dw, [fz]],
            f_rea_full + t_rea_full,
            f"Arm reaction on the UAV, coupling={coupling}. Args: q, dq, ddq (n each), w (3), dw (3), "
            "[f_z]. Returns f_rea (3, N), tau_rea (3, N m about the body origin), body frame.",
        ),
        "uav_terms": FunctionSpec(
            [[fz]],
            U_c + U_s,
            "Eq. (5b) UAV terms. Args: [f_z] (unused). Returns M_c (3x3), M_s (3x3), N m s^2.",
        ),
        "arm_terms": FunctionSpec(
            [q, dq, w, dw, [fz]],
            M_arm + C + G + Q_arm + T_arm,
            f"Eqs. (8), (39), coupling={coupling}. Args: q, dq (n each), w (3), dw (3), [f_z]. Returns "
            "M (n x n), C (n x n), G (n), Q (n x n), T (n), row-major, joint-torque units.",
        ),
        "floating_terms": FunctionSpec(
            [q, dq, w, [fz]],
            M_full + bias,
            f"Floating-base dynamics in (dw, ddq), coupling={coupling}. Args: q, dq (n each), w (3), "
            "[f_z]. Returns M ((3+n)x(3+n), row-major), bias (3+n): M [dw; ddq] + bias = [tau; tau_arm].",
        ),
    }
