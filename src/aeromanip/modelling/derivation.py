"""From the Newton-Euler expressions to every term the controllers and the model need.

Coupling modes. The base proper acceleration ``a0`` of the recursion is

- ``paper``: ``a0 = [0, 0, f_z / m_total]`` (the paper's v_dot_0; exact in hover);
- ``exact``: the algebraic loop solved in closed form. The arm's force on the body is
  ``F1 = m_arm a0 + F1_rest`` (the recursion propagates ``a0`` by rotations only, so its coefficient is
  ``m_arm I``), and ``m_uav a0 = f_z e3 - F1`` gives ``a0 = (f_z e3 - F1_rest) / m_total``.

Either way the arm terms become functions of (q, dq, ddq, w, dw, f_z). Coefficients are extracted
by differentiation, never by expansion:

- eq. (10): ``M_d = d tau/d dw``; ``M_c``, ``M_s`` from the Hessian in ``w``; ``M_l = d tau/d w`` at
  ``w = 0``;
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

__all__ = ["ARGUMENTS", "COUPLINGS", "FUNCTIONS", "Derivation"]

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
    Gauss-Legendre quadrature with the fewest nodes that are exact for the integrand's degree.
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
    nodes, weights = _gauss_legendre_01(max(1, -(-_degree_in(Gz, z) // 2)))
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


def _degree_in(exprs: Sequence[sp.Expr], z: Sequence[sp.Symbol], max_degree: int = 40) -> int:
    """Total polynomial degree of ``exprs`` in ``z``, found numerically along a random ray.

    ``g(l) = exprs(z = l z0)`` at random values of every other symbol is a polynomial in l; its degree
    is the smallest d whose least-squares fit (Chebyshev basis) reproduces every sample.
    Expanding symbolically to read the degree would cost more than the rest of the derivation.
    """
    others = sorted(set().union(*(e.free_symbols for e in exprs)) - set(z), key=str)
    lam = sp.Symbol("lam")
    ray = [e.xreplace({zj: lam * zj for zj in z}) for e in exprs]
    fn = sp.lambdify([lam, list(z), others], ray, modules=[{"sincq": lambda x: 0.7}, "math"])
    rng = np.random.default_rng(0)
    z0, o0 = rng.uniform(0.5, 1.5, len(z)), rng.uniform(0.5, 1.5, len(others))
    cheb = np.polynomial.chebyshev
    ls = np.cos(np.pi * (np.arange(max_degree + 3) + 0.5) / (max_degree + 3))  # well-conditioned fits
    vals = np.array([fn(x, z0, o0) for x in ls])  # (samples, outputs)
    scale = 1.0 + np.abs(vals).max()
    for d in range(max_degree + 1):
        pred = cheb.chebval(ls, cheb.chebfit(ls, vals, d)).T
        if np.abs(pred - vals).max() <= 1e-10 * scale:
            return d
    raise RuntimeError(f"G is not a polynomial of degree <= {max_degree} in the sinc factors")


def _gauss_legendre_01(k: int) -> tuple[list[sp.Float], list[sp.Float]]:
    """Nodes and weights of k-point Gauss-Legendre quadrature on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(k)
    return [sp.Float((xi + 1) / 2, 17) for xi in x], [sp.Float(wi / 2, 17) for wi in w]


class Derivation:
    """The symbolic model of ``uam`` in ``coupling`` mode; each generated function is built on demand.

    ``spec(name)`` returns the :class:`FunctionSpec` of one function of :data:`FUNCTIONS`. Only the
    Newton-Euler recursion is shared; a model that needs only its forward dynamics never pays for the
    sinc split of the arm terms.

    Parameters
    ----------
    uam : UAMParams
        The UAM parameters.
    coupling : {"exact", "paper"}
        One of :data:`COUPLINGS`: ``"exact"`` (floating-base dynamics) or ``"paper"`` (base acceleration
        [0, 0, f_z / m_total] in the recursion, as printed).

    Raises
    ------
    ValueError
        Where ``coupling`` is not one of :data:`COUPLINGS`.
    """

    def __init__(self, uam: UAMParams, coupling: str):
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling: expected one of {COUPLINGS}, got {coupling!r}")
        self.uam, self.coupling, self.n = uam, coupling, uam.arm.n
        s = self.sym = ne.ArmSymbols.make(self.n)
        res = ne.newton_euler(uam.arm, s)
        m_total = sp.Rational(repr(uam.m_total))
        self.q, self.dq, self.ddq = list(s.q), list(s.dq), list(s.ddq)
        self.w, self.dw, self.fz = list(s.w), list(s.dw), s.f_z
        a0s = list(s.a0)
        a0_zero = dict.fromkeys(a0s, 0)
        # Every output X of the recursion is linear in a0 with a coefficient that depends on q only:
        # X = X0 + J_X a0. Substituting the exact a0 (itself a long expression) and differentiating the
        # result costs minutes for 3 links; applying each linear operation to X0 and to a0 separately
        # and recombining (chain rule) costs seconds.
        if coupling == "paper":
            A = [sp.S.Zero, sp.S.Zero, self.fz / m_total]
        else:
            rest = _subs(res.base_force, a0_zero)
            A = [-rest[0] / m_total, -rest[1] / m_total, (self.fz - rest[2]) / m_total]

        def split(exprs: Sequence[sp.Expr], sign: int = 1) -> _LinearInA0:
            exprs = [sign * e for e in exprs]
            return _LinearInA0(_subs(exprs, a0_zero), _jac(exprs, a0s), A)

        self.tau_j = split(res.joint_torque)
        self.f_rea = split(res.base_force, -1)
        self.t_rea = split(res.base_torque, -1)
        self.I_uav = sp.diag(*ne.rational_vector(uam.uav.inertia))
        wv = sp.Matrix(self.w)
        self.gyro = list(-wv.cross(self.I_uav * wv))  # -w x I w of eq. (5b)
        self._zero_wdw = dict.fromkeys(self.w + self.dw, 0)
        w = self.w
        self._pairs_c = [(w[0], w[1], 1), (w[1], w[2], 1), (w[0], w[2], 1)]  # columns pq, qr, pr
        self._pairs_s = [(x, x, sp.Rational(1, 2)) for x in w]  # columns p^2, q^2, r^2

    def spec(self, name: str) -> FunctionSpec:
        """The :class:`FunctionSpec` of the generated function ``name``, derived on this call.

        Parameters
        ----------
        name : str
            One of :data:`FUNCTIONS`.

        Returns
        -------
        FunctionSpec
            Its argument groups, outputs and docstring.

        Raises
        ------
        KeyError
            Where ``name`` is not one of :data:`FUNCTIONS`.
        """
        if name not in FUNCTIONS:
            raise KeyError(f"unknown generated function {name!r}; known: {FUNCTIONS}")
        return getattr(self, f"_{name}")()

    def _args(self, name: str) -> list[list[sp.Symbol]]:
        groups = {"q": self.q, "dq": self.dq, "ddq": self.ddq, "w": self.w, "dw": self.dw, "f_z": [self.fz]}
        return [groups[g] for g in ARGUMENTS[name]]

    def _at_rest(self, e: sp.Expr) -> sp.Expr:
        return e.xreplace(self._zero_wdw)

    # --- eq. (10): reaction torque decomposition ------------------------------------------------
    def _reaction_torque_terms(self) -> FunctionSpec:
        t, rest = self.t_rea, self._at_rest
        M_d = _flat(zip(*[t.map(lambda e, x=x: rest(sp.diff(e, x))) for x in self.dw]))
        M_l = _flat(zip(*[t.map(lambda e, x=x: rest(sp.diff(e, x))) for x in self.w]))
        M_c = _flat(
            zip(*[t.map(lambda e, a=a, b=b, c=c: c * rest(sp.diff(e, a, b))) for a, b, c in self._pairs_c])
        )
        M_s = _flat(
            zip(*[t.map(lambda e, a=a, b=b, c=c: c * rest(sp.diff(e, a, b))) for a, b, c in self._pairs_s])
        )
        tau_bar = t.map(rest)
        return FunctionSpec(
            self._args("reaction_torque_terms"),
            M_d + M_c + M_s + M_l + tau_bar,
            f"Eq. (10), coupling={self.coupling}. Args: q (n), dq (n), ddq (n), [f_z]; n_l = {self.n}. "
            "Returns 39 floats: M_d (3x3 row-major), M_c (3x3, columns pq, qr, pr), M_s (3x3, columns "
            "p^2, q^2, r^2), M_l (3x3), tau_bar (3); body frame, N m.",
        )

    # --- eq. (11): reaction force decomposition -------------------------------------------------
    def _reaction_force_terms(self) -> FunctionSpec:
        M_f = self.f_rea.map(lambda e: sp.diff(e, self.fz))
        f_bar = self.f_rea.map(lambda e: e.xreplace({self.fz: 0}))
        return FunctionSpec(
            self._args("reaction_force_terms"),
            M_f + f_bar,
            f"Eq. (11), coupling={self.coupling}. Args: q, dq, ddq (n each), w (3), dw (3). Returns M_f "
            "(3), f_bar (3); body frame, N.",
        )

    def _reaction_wrench(self) -> FunctionSpec:
        same = lambda e: e  # noqa: E731 - the undecomposed wrench with the a0 of the mode
        return FunctionSpec(
            self._args("reaction_wrench"),
            self.f_rea.map(same) + self.t_rea.map(same),
            f"Arm reaction on the UAV, coupling={self.coupling}. Args: q, dq, ddq (n each), w (3), dw (3), "
            "[f_z]. Returns f_rea (3, N), tau_rea (3, N m about the body origin), body frame.",
        )

    # --- eq. (5b): the UAV's own gyroscopic terms, -w x I w = M_c [pq qr pr] + M_s [p^2 q^2 r^2] -
    def _uav_terms(self) -> FunctionSpec:
        U_c = _flat(zip(*[[c * sp.diff(e, a, b) for e in self.gyro] for a, b, c in self._pairs_c]))
        U_s = _flat(zip(*[[c * sp.diff(e, a, b) for e in self.gyro] for a, b, c in self._pairs_s]))
        return FunctionSpec(
            self._args("uav_terms"),
            U_c + U_s,
            "Eq. (5b) UAV terms. Args: [f_z] (unused). Returns M_c (3x3), M_s (3x3).",
        )

    # --- eq. (8) and (39): the arm ------------------------------------------------------------------
    def _arm_terms(self) -> FunctionSpec:
        tj = self.tau_j
        zero_acc = dict.fromkeys(self.ddq, 0)
        zero_vel = dict.fromkeys(self.dq, 0) | zero_acc
        half_dq = {d: d / 2 for d in self.dq}
        M_arm = _flat(zip(*[tj.map(lambda e, x=x: sp.diff(e, x)) for x in self.ddq]))
        C = _flat(
            zip(*[tj.map(lambda e, x=x: sp.diff(e.xreplace(zero_acc), x).xreplace(half_dq)) for x in self.dq])
        )
        G = tj.map(lambda e: e.xreplace(zero_vel))
        Q_arm, T_arm = _sinc_split(G, self.q)
        return FunctionSpec(
            self._args("arm_terms"),
            M_arm + C + G + Q_arm + T_arm,
            f"Eqs. (8), (39), coupling={self.coupling}. Args: q, dq (n each), w (3), dw (3), [f_z]. Returns "
            "M (n x n), C (n x n), G (n), Q (n x n), T (n), row-major, joint-torque units.",
        )

    # --- floating-base forward dynamics in (dw, ddq) ------------------------------------------------
    def _floating_terms(self) -> FunctionSpec:
        # rows: I dw + w x I w - tau_rea = tau_uav ; tau_joint = tau_arm
        n, acc_syms = self.n, self.dw + self.ddq
        zero_dd = dict.fromkeys(acc_syms, 0)
        I_dw = list(self.I_uav * sp.Matrix(self.dw))
        dT = [self.t_rea.map(lambda e, x=x: sp.diff(e, x)) for x in acc_syms]  # dT[j][k] = d tau_k/d x_j
        dJ = [self.tau_j.map(lambda e, x=x: sp.diff(e, x)) for x in acc_syms]
        M_full = [sp.diff(I_dw[k], x) - dT[j][k] for k in range(3) for j, x in enumerate(acc_syms)]
        M_full += [dJ[j][k] for k in range(n) for j in range(len(acc_syms))]
        t_rea_0 = self.t_rea.map(lambda e: e.xreplace(zero_dd))
        bias = [-self.gyro[k] - t_rea_0[k] for k in range(3)] + self.tau_j.map(lambda e: e.xreplace(zero_dd))
        return FunctionSpec(
            self._args("floating_terms"),
            M_full + bias,
            f"Floating-base dynamics in (dw, ddq), coupling={self.coupling}. Args: q, dq (n each), w (3), "
            "[f_z]. Returns M ((3+n)x(3+n), row-major), bias (3+n): M [dw; ddq] + bias = [tau; tau_arm].",
        )


#: The argument groups of each generated function, in order: q, dq, ddq (n_l each), w, dw (3 each),
#: f_z (1).
ARGUMENTS = {
    "reaction_torque_terms": ("q", "dq", "ddq", "f_z"),
    "reaction_force_terms": ("q", "dq", "ddq", "w", "dw"),
    "reaction_wrench": ("q", "dq", "ddq", "w", "dw", "f_z"),
    "uav_terms": ("f_z",),
    "arm_terms": ("q", "dq", "w", "dw", "f_z"),
    "floating_terms": ("q", "dq", "w", "f_z"),
}
FUNCTIONS = tuple(ARGUMENTS)
