"""Symbolic iterative Newton-Euler of an n-link arm on a moving base, eqs. (6)-(7) of the paper.

The base is the UAV body frame B (frame 0). Its angular velocity ``w`` and acceleration ``dw`` (body
coordinates) and the *proper* acceleration ``a0`` of its origin (body coordinates, gravity included:
``a0 = R^T (zeta_ddot + g e3)``, so that the paper's hover value is ``[0, 0, f_z/m]``) are symbols.
Gravity then needs no separate term: it enters through ``a0``, as in eq. (6c) with
``v_dot_0 = [0, 0, f_z/m]``.

Expressions are kept unexpanded: no ``expand``/``trigsimp``; parameters become exact
rationals so that structural zeros vanish.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from aeromanip.params import ArmParams

__all__ = ["ArmSymbols", "NewtonEulerResult", "newton_euler", "rational_vector"]


def rational_vector(v: np.ndarray) -> sp.Matrix:
    """Exact rationals from the decimal representation of each entry (0.166 -> 83/500).

    Parameters
    ----------
    v : numpy.ndarray
        (k,) numbers.

    Returns
    -------
    sympy.Matrix
        (k, 1) column of rationals.
    """
    return sp.Matrix([sp.Rational(repr(float(x))) for x in v])


def _rodrigues(axis: sp.Matrix, angle: sp.Symbol) -> sp.Matrix:
    K = sp.Matrix([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return sp.eye(3) + sp.sin(angle) * K + (1 - sp.cos(angle)) * (K * K)


@dataclass(frozen=True)
class ArmSymbols:
    """The symbols of the derivation; each tuple is in index order.

    Parameters
    ----------
    q : tuple of sympy.Symbol
        (n,) joint angles, rad.
    dq : tuple of sympy.Symbol
        (n,) joint rates, rad/s.
    ddq : tuple of sympy.Symbol
        (n,) joint accelerations, rad/s².
    w : tuple of sympy.Symbol
        (3,) angular velocity of the base, body coordinates, rad/s.
    dw : tuple of sympy.Symbol
        (3,) angular acceleration of the base, body coordinates, rad/s².
    a0 : tuple of sympy.Symbol
        (3,) proper acceleration of the base origin, body coordinates, gravity included, m/s².
    f_z : sympy.Symbol
        Collective thrust, N.
    """

    q: tuple[sp.Symbol, ...]
    dq: tuple[sp.Symbol, ...]
    ddq: tuple[sp.Symbol, ...]
    w: tuple[sp.Symbol, sp.Symbol, sp.Symbol]
    dw: tuple[sp.Symbol, sp.Symbol, sp.Symbol]
    a0: tuple[sp.Symbol, sp.Symbol, sp.Symbol]
    f_z: sp.Symbol

    @classmethod
    def make(cls, n: int) -> ArmSymbols:
        """Fresh real symbols for an ``n``-link arm (``q1..qn``, ``dq1..``, ``ddq1..``, ``wx..``, ``dwx..``,
        ``a0x..``, ``f_z``).

        Parameters
        ----------
        n : int
            Number of links.

        Returns
        -------
        ArmSymbols
            The symbols.
        """

        def vec(name: str, k: int) -> tuple[sp.Symbol, ...]:
            return tuple(sp.symbols(f"{name}1:{k + 1}", real=True))

        return cls(
            q=vec("q", n),
            dq=vec("dq", n),
            ddq=vec("ddq", n),
            w=tuple(sp.symbols("wx wy wz", real=True)),
            dw=tuple(sp.symbols("dwx dwy dwz", real=True)),
            a0=tuple(sp.symbols("a0x a0y a0z", real=True)),
            f_z=sp.Symbol("f_z", real=True),
        )


@dataclass(frozen=True)
class NewtonEulerResult:
    """Outputs of the recursion, all functions of (q, dq, ddq, w, dw, a0).

    Parameters
    ----------
    joint_torque : list of sympy.Expr
        (n,) tau_{i} = tau_i^T Z_i, eq. (7c), N·m.
    base_force : list of sympy.Expr
        (3,) force the body exerts on link 1, body coordinates (= -f_arm^rea), N.
    base_torque : list of sympy.Expr
        (3,) torque the body exerts on link 1 about the *body origin*, body coordinates
        (= -tau_arm^rea; equals R_01 tau_1 when the mount offset is zero, as in the paper), N·m.
    """

    joint_torque: list[sp.Expr]
    base_force: list[sp.Expr]
    base_torque: list[sp.Expr]


def newton_euler(arm: ArmParams, s: ArmSymbols) -> NewtonEulerResult:
    """Run eqs. (6a)-(6f) outward and (7a)-(7c) inward for ``arm`` with base motion symbols.

    Parameters
    ----------
    arm : ArmParams
        The links: joint axes and positions, centres of mass, masses and principal inertias.
    s : ArmSymbols
        The symbols of the joint and base motion, for ``arm.n`` links.

    Returns
    -------
    NewtonEulerResult
        Joint torques and the wrench the body exerts on link 1.
    """
    n = arm.n
    axes = [rational_vector(lk.joint_axis) for lk in arm.links]
    pos = [rational_vector(lk.joint_pos) for lk in arm.links]  # ^{i-1}P_i
    coms = [rational_vector(lk.com) for lk in arm.links]
    masses = [sp.Rational(repr(float(lk.mass))) for lk in arm.links]
    inertias = [sp.diag(*rational_vector(lk.inertia)) for lk in arm.links]
    # ^{i-1}_i R: link-i coordinates -> parent coordinates.
    rot = [_rodrigues(axes[i], s.q[i]) for i in range(n)]

    w = sp.Matrix(s.w)
    dw = sp.Matrix(s.dw)
    dv = sp.Matrix(s.a0)
    F, N = [], []
    for i in range(n):  # outward, eqs. (6a)-(6f); frame i+1 of the paper is index i here
        Rt = rot[i].T
        z = axes[i]  # the joint axis is invariant under its own rotation
        w_prev, dw_prev = w, dw
        w = Rt * w_prev + s.dq[i] * z
        dw = Rt * dw_prev + (Rt * w_prev).cross(s.dq[i] * z) + s.ddq[i] * z
        dv = Rt * (dw_prev.cross(pos[i]) + w_prev.cross(w_prev.cross(pos[i])) + dv)
        dvc = dw.cross(coms[i]) + w.cross(w.cross(coms[i])) + dv
        F.append(masses[i] * dvc)
        N.append(inertias[i] * dw + w.cross(inertias[i] * w))

    f_next = sp.zeros(3, 1)
    n_next = sp.zeros(3, 1)
    torques: list[sp.Expr] = [sp.S.Zero] * n
    for i in reversed(range(n)):  # inward, eqs. (7a)-(7c)
        if i + 1 < n:
            Rf = rot[i + 1] * f_next
            n_i = N[i] + rot[i + 1] * n_next + coms[i].cross(F[i]) + pos[i + 1].cross(Rf)
            f_i = Rf + F[i]
        else:
            n_i = N[i] + coms[i].cross(F[i])
            f_i = F[i]
        torques[i] = (n_i.T * axes[i])[0, 0]
        f_next, n_next = f_i, n_i

    f_body = rot[0] * f_next
    n_body = rot[0] * n_next + pos[0].cross(f_body)
    return NewtonEulerResult(joint_torque=torques, base_force=list(f_body), base_torque=list(n_body))
