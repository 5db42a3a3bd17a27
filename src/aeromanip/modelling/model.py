"""Numeric model of the UAM: forward dynamics, reaction decomposition and arm terms.

Wraps the generated functions of :mod:`aeromanip.modelling.derivation` behind named types.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aeromanip import native
from aeromanip.modelling import codegen, derivation, newton_euler
from aeromanip.params import UAMParams
from aeromanip.rotations import euler_to_matrix
from aeromanip.types import Accelerations, Inputs, State

__all__ = ["UAMModel", "ReactionTerms", "ArmTerms"]


@dataclass(frozen=True)
class ReactionTerms:
    """Decomposed arm reaction on the UAV, body frame, eqs. (10)-(11).

    tau_rea = M_d dω + M_c [pq, qr, pr] + M_s [p², q², r²] + M_l ω + tau_bar   (N·m)
    f_rea = M_f f_z + f_bar                                                   (N)

    Parameters
    ----------
    M_d : numpy.ndarray
        (3, 3) coefficient of the body angular acceleration dω, kg·m².
    M_c : numpy.ndarray
        (3, 3) coefficient of the rate products [pq, qr, pr], kg·m².
    M_s : numpy.ndarray
        (3, 3) coefficient of the squared rates [p², q², r²], kg·m².
    M_l : numpy.ndarray
        (3, 3) coefficient of the body rates ω, kg·m²/s.
    tau_bar : numpy.ndarray
        (3,) remaining torque, N·m.
    M_f : numpy.ndarray
        (3,) coefficient of the collective thrust f_z (dimensionless).
    f_bar : numpy.ndarray
        (3,) remaining force, N.
    """

    M_d: np.ndarray
    M_c: np.ndarray
    M_s: np.ndarray
    M_l: np.ndarray
    tau_bar: np.ndarray
    M_f: np.ndarray
    f_bar: np.ndarray

    def torque(self, omega: np.ndarray, domega: np.ndarray) -> np.ndarray:
        """Rebuild tau_rea from the decomposition, eq. (10).

        Parameters
        ----------
        omega : numpy.ndarray
            (3,) body rates (p, q, r), rad/s.
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².

        Returns
        -------
        numpy.ndarray
            (3,) tau_rea, N·m.
        """
        p, q, r = omega
        return (
            self.M_d @ domega
            + self.M_c @ np.array([p * q, q * r, p * r])
            + self.M_s @ (omega * omega)
            + self.M_l @ omega
            + self.tau_bar
        )

    def force(self, f_z: float) -> np.ndarray:
        """Rebuild f_rea from the decomposition, eq. (11).

        Parameters
        ----------
        f_z : float
            Collective thrust, N.

        Returns
        -------
        numpy.ndarray
            (3,) f_rea, N.
        """
        return self.M_f * f_z + self.f_bar


@dataclass(frozen=True)
class ArmTerms:
    """Arm dynamics on the moving base, eqs. (8) and (39): M ddq + C dq + G = tau_arm, G = Q q + T.

    Parameters
    ----------
    M : numpy.ndarray
        (n, n) inertia matrix, N·m per rad/s².
    C : numpy.ndarray
        (n, n) Coriolis and centrifugal matrix, N·m per rad/s.
    G : numpy.ndarray
        (n,) gravity and base-acceleration torque, N·m.
    Q : numpy.ndarray
        (n, n) coefficient of q in G, N·m per rad.
    T : numpy.ndarray
        (n,) remainder of G, N·m.
    """

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    Q: np.ndarray
    T: np.ndarray


class UAMModel:
    """The decoupled UAM model of the paper, derived symbolically once and cached on disk.

    Parameters
    ----------
    uam : UAMParams
        The UAM parameters.
    coupling : {"exact", "paper"}
        ``"exact"`` (floating-base dynamics, algebraic loop solved) or ``"paper"`` (base acceleration
        [0, 0, f_z / m_total] in the recursion, as printed). See docs/model.md.
    """

    def __init__(self, uam: UAMParams, coupling: str = "exact"):
        if coupling not in derivation.COUPLINGS:
            raise ValueError(f"coupling: expected one of {derivation.COUPLINGS}, got {coupling!r}")
        self.uam = uam
        self.coupling = coupling
        self.n = uam.arm.n
        key = self._key = f"{uam.structure_hash()}_{coupling}_{_FINGERPRINT}"
        self._derivation: derivation.Derivation | None = None
        n = self.n
        # arm_mcg: the M, C, G outputs of arm_terms (its first 2 n^2 + n) without the sinc split.
        self._fn = codegen.GeneratedFunctions(
            key, derivation.FUNCTIONS, self._spec, leading={"arm_mcg": ("arm_terms", 2 * n * n + n)}
        )
        self._I = np.asarray(uam.uav.inertia)
        Uc, Us = self._unpack(self._fn["uav_terms"]([0.0]), (3, 3), (3, 3))
        self.uav_M_c, self.uav_M_s = Uc, Us
        self._e3 = np.array([0.0, 0.0, 1.0])

    @property
    def backend(self) -> str:
        """The backend of the generated functions: ``"c"`` (compiled) or ``"python"``."""
        return self._fn.backend

    @property
    def cache_key(self) -> str:
        """What this model's numbers depend on: arm structure, coupling, derivation source, backend."""
        return f"{self._key}_{self._fn.backend}"

    def load(self) -> None:
        """Load (derive and compile on a cache miss) every generated function now, not on first use.

        A closed loop calls this before its clock starts, so no control step pays for code generation.
        """
        for name in self._fn:
            self._fn[name]

    def generated(self, name: str) -> Callable:
        """The generated function ``name`` itself (e.g. ``"reaction_torque_terms"``), as the backend built
        it: a :class:`~aeromanip.modelling.codegen.CompiledFunction` with the C backend, whose address
        compiled callers take.

        Parameters
        ----------
        name : str
            One of :data:`aeromanip.modelling.derivation.FUNCTIONS`.

        Returns
        -------
        callable
            ``f(*groups) -> ndarray``.
        """
        return self._fn[name]

    def _spec(self, name: str) -> codegen.FunctionSpec:
        if self._derivation is None:  # the recursion runs once, on the first cache miss
            self._derivation = derivation.Derivation(self.uam, self.coupling)
        return self._derivation.spec(name)

    @staticmethod
    def _unpack(values: list[float], *shapes: tuple[int, ...]) -> list[np.ndarray]:
        flat = np.asarray(values, dtype=float)
        out, k = [], 0
        for shp in shapes:
            size = math.prod(shp)  # np.prod costs ~3 µs per call on a tuple
            out.append(flat[k : k + size].reshape(shp))
            k += size
        return out

    def forward_dynamics(self, s: State, u: Inputs) -> Accelerations:
        """Accelerations of the UAM under ``u`` at ``s``.

        In ``exact`` mode this is the full floating-base dynamics; in ``paper`` mode it is the paper's
        model: (12b) with the paper's reaction terms, the arm (9) with v_dot_0 = [0, 0, f_z/m_total], and
        (12a) with m = m_uav.

        Parameters
        ----------
        s : State
            The state.
        u : Inputs
            Collective thrust (N), body torque (N·m) and joint torques (N·m).

        Returns
        -------
        Accelerations
            Inertial ζ̈ (m/s²), body ω̇ (rad/s²), q̈ (rad/s²).
        """
        n = self.n
        vals = self._fn["floating_terms"](s.q, s.dq, s.omega, (u.f_z,))
        M, bias = self._unpack(vals, (3 + n, 3 + n), (3 + n,))
        rhs = np.concatenate([u.tau, u.tau_arm]) - bias
        sol = np.linalg.solve(M, rhs)
        domega, ddq = sol[:3], sol[3:]
        f_rea = np.asarray(self._fn["reaction_wrench"](s.q, s.dq, ddq, s.omega, domega, (u.f_z,))[:3])
        R = euler_to_matrix(s.euler)
        acc = R @ (u.f_z * self._e3 + f_rea) / self.uam.m_uav - self.uam.gravity * self._e3
        return Accelerations(acc=acc, domega=domega, ddq=ddq)

    def reaction(self, s: State, ddq: np.ndarray, domega: np.ndarray, f_z: float) -> ReactionTerms:
        """Decomposition (10)-(11) of the arm's reaction at ``s`` with joint and body accelerations.

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates).
        ddq : numpy.ndarray
            (n,) joint accelerations, rad/s².
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        ReactionTerms
            The decomposed reaction, body frame.
        """
        Md, Mc, Ms, Ml, tb = self._unpack(
            self._fn["reaction_torque_terms"](s.q, s.dq, ddq, (float(f_z),)),
            (3, 3),
            (3, 3),
            (3, 3),
            (3, 3),
            (3,),
        )
        Mf, fb = self._unpack(self._fn["reaction_force_terms"](s.q, s.dq, ddq, s.omega, domega), (3,), (3,))
        return ReactionTerms(M_d=Md, M_c=Mc, M_s=Ms, M_l=Ml, tau_bar=tb, M_f=Mf, f_bar=fb)

    def reaction_tau_bar(self, s: State, ddq: np.ndarray, f_z: float) -> np.ndarray:
        """tau_bar of eq. (10) alone: ``reaction(...).tau_bar`` without the other terms.

        Parameters
        ----------
        s : State
            The state (joint angles and rates).
        ddq : numpy.ndarray
            (n,) joint accelerations, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        numpy.ndarray
            (3,) tau_bar, N·m.
        """
        return np.asarray(self._fn["reaction_torque_terms"](s.q, s.dq, ddq, (float(f_z),)), dtype=float)[-3:]

    def reaction_force_terms(
        self, s: State, ddq: np.ndarray, domega: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """M_f and f_bar of eq. (11) alone: ``reaction(...)``'s, without its torque terms.

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates).
        ddq : numpy.ndarray
            (n,) joint accelerations, rad/s².
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².

        Returns
        -------
        M_f : numpy.ndarray
            (3,) coefficient of f_z.
        f_bar : numpy.ndarray
            (3,) remaining force, N.
        """
        Mf, fb = self._unpack(self._fn["reaction_force_terms"](s.q, s.dq, ddq, s.omega, domega), (3,), (3,))
        return Mf, fb

    def reaction_wrench(
        self, s: State, ddq: np.ndarray, domega: np.ndarray, f_z: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Recursive Newton-Euler reaction, body frame, undecomposed.

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates).
        ddq : numpy.ndarray
            (n,) joint accelerations, rad/s².
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        f_rea : numpy.ndarray
            (3,) reaction force, N.
        tau_rea : numpy.ndarray
            (3,) reaction torque, N·m.
        """
        v = np.asarray(self._fn["reaction_wrench"](s.q, s.dq, ddq, s.omega, domega, (float(f_z),)))
        return v[:3], v[3:]

    def reaction_wrench_rows(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        ddq: np.ndarray,
        omega: np.ndarray,
        domega: np.ndarray,
        f_z: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`reaction_wrench` at each of a block of samples (the same numbers, row by row).

        Parameters
        ----------
        q : numpy.ndarray
            (rows, n) joint angles, rad.
        dq : numpy.ndarray
            (rows, n) joint rates, rad/s.
        ddq : numpy.ndarray
            (rows, n) joint accelerations, rad/s².
        omega : numpy.ndarray
            (rows, 3) body rates, rad/s.
        domega : numpy.ndarray
            (rows, 3) body angular accelerations, rad/s².
        f_z : numpy.ndarray
            (rows,) collective thrust, N.

        Returns
        -------
        f_rea : numpy.ndarray
            (rows, 3) reaction force, body frame, N.
        tau_rea : numpy.ndarray
            (rows, 3) reaction torque, body frame, N·m.
        """
        fn = self._fn["reaction_wrench"]
        groups = (q, dq, ddq, omega, domega, np.reshape(f_z, (-1, 1)))
        if isinstance(fn, codegen.CompiledFunction):
            v = fn.rows(np.concatenate(groups, axis=1))
        else:
            v = np.array([fn(*(g[i] for g in groups)) for i in range(len(f_z))]).reshape(-1, 6)
        return v[:, :3], v[:, 3:]

    def arm_terms(self, s: State, domega: np.ndarray, f_z: float) -> ArmTerms:
        """M, C, G, Q, T of eqs. (8) and (39) at ``s`` (ω from ``s``, ω̇ and f_z given).

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates).
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        ArmTerms
            The arm's terms.
        """
        n = self.n
        M, C, G, Q, T = self._unpack(
            self._fn["arm_terms"](s.q, s.dq, s.omega, domega, (float(f_z),)),
            (n, n),
            (n, n),
            (n,),
            (n, n),
            (n,),
        )
        return ArmTerms(M=M, C=C, G=G, Q=Q, T=T)

    def arm_mcg(self, s: State, domega: np.ndarray, f_z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, C, G of eq. (8) alone: ``arm_terms``' values without its sinc split (Q, T).

        At a twentieth of the cost. For controllers that need only eq. (8), e.g. computed torque.

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates).
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        M : numpy.ndarray
            (n, n) inertia matrix.
        C : numpy.ndarray
            (n, n) Coriolis and centrifugal matrix.
        G : numpy.ndarray
            (n,) gravity and base-acceleration torque, N·m.
        """
        n = self.n
        M, C, G = self._unpack(
            self._fn["arm_mcg"](s.q, s.dq, s.omega, domega, (float(f_z),)), (n, n), (n, n), (n,)
        )
        return M, C, G

    def rotational_acceleration(self, s: State, tau: np.ndarray, r: ReactionTerms) -> np.ndarray:
        """ω̇ of the modified UAV model (12b) with the decomposed reaction ``r``.

        Parameters
        ----------
        s : State
            The state (body rates).
        tau : numpy.ndarray
            (3,) body torque, N·m.
        r : ReactionTerms
            The decomposed reaction.

        Returns
        -------
        numpy.ndarray
            (3,) ω̇, rad/s².
        """
        p, q, rr = s.omega
        I = np.diag(self._I)
        rhs = (
            (self.uav_M_c + r.M_c) @ np.array([p * q, q * rr, p * rr])
            + (self.uav_M_s + r.M_s) @ (s.omega * s.omega)
            + r.M_l @ s.omega
            + tau
            + r.tau_bar
        )
        return np.linalg.solve(I - r.M_d, rhs)

    def translational_acceleration(self, s: State, f_z: float, r: ReactionTerms) -> np.ndarray:
        """ζ̈ of the modified UAV model (12a), m = m_uav.

        Parameters
        ----------
        s : State
            The state (Euler angles).
        f_z : float
            Collective thrust, N.
        r : ReactionTerms
            The decomposed reaction (its force terms).

        Returns
        -------
        numpy.ndarray
            (3,) ζ̈, m/s².
        """
        F = f_z * self._e3 + r.force(f_z)
        return euler_to_matrix(s.euler) @ F / self.uam.m_uav - self.uam.gravity * self._e3


_FINGERPRINT = codegen.source_fingerprint(newton_euler, derivation, sys.modules[codegen.__name__], native)
