"""The ``geometric`` baseline: a practitioner's controller for the same cascade.

* Outer loop: the project's LMPC (13)-(18) and attitude reference (19)-(21), with the reaction-force
  terms ``M_f, f̄`` of eq. (11) from the model at the measured state (:class:`ModelReactionForce`).
* Attitude: a Lee-style geometric controller on SO(3) (Lee, Leok, McClamroch, CDC 2010)::

      e_R = ½ vee(R_dᵀ R − Rᵀ R_d),     e_ω = ω − ω_r,
      τ = J(−k_R e_R − k_ω e_ω) + ω × Jω − J(ω × ω_r − ω̇_r) − τ_rea

  ``ω_r`` is the body-rate target of the attitude reference, already expressed in the current body frame
  (it is T(η) at the measured attitude times the Euler-rate target), so Lee's ``Rᵀ R_d ω_d`` is ``ω_r``
  itself. ω_r carries the attitude reference's own feedback K_η(η_r − η); the roll/pitch closed loop is
  then ``s² + k_ω s + (k_R + k_ω K_η)`` per unit inertia. The gains are chosen by the tuning rule
  (:mod:`aeromanip.tuning`).
  ``τ_rea`` is the arm's reaction torque on the UAV from recursive Newton-Euler at the measured state
  and the current thrust (``model.reaction_wrench``), with the backward-difference accelerations or,
  with ``controller.geometric.accelerations = "quasi-static"``, ω̇ = q̈ = 0. τ is clipped per axis to
  the body-torque box every controller imposes (:func:`~aeromanip.controllers.actuators.actuator_limits`).
* Arm: computed-torque PD on the moving base, ``τ_arm = M(q̈_r + K_d ė + K_p e) + C q̇ + G``, e = q_r − q,
  with M, C, G of eq. (8) from ``model.arm_terms`` at the measured ω and the current f_z, with ω̇ = 0
  (see :class:`ComputedTorqueArm`), clipped to each joint's torque limit.
* The attitude reference's ``M_f, f̄`` are the quasi-static ones (ω̇ = q̈ = 0 in eq. 11, see
  :class:`~aeromanip.controllers.outer.ModelReactionForce`); the attitude controller's τ_rea uses the
  measured accelerations, as the practitioner's RNE feedforward does.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from aeromanip.controllers.actuators import actuator_limits
from aeromanip.controllers.attitude_reference import AttitudeReference
from aeromanip.controllers.cascade import Cascade
from aeromanip.controllers.contracts import (
    AttitudeTarget,
    CouplingSignals,
    LoopInfo,
    Reference,
)
from aeromanip.controllers.outer import ModelReactionForce, OuterLoop
from aeromanip.params import Config, GeometricParams
from aeromanip.rotations import euler_to_matrix
from aeromanip.types import State

__all__ = ["GeometricAttitude", "ComputedTorqueArm", "make_geometric"]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two (3,) vectors (np.cross costs ~25 µs of axis handling for two 3-vectors; numpy scalar
    arithmetic ~3 µs; Python floats <1 µs, with the same IEEE products and differences)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _clip_into(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """``np.clip(x, lo, hi, out=x)`` (same values: max then min) without np.clip's Python dispatch;
    returns whether anything was clipped (lo = -hi here, so: any |x| > hi)."""
    clipped = bool((np.abs(x) > hi).any())
    np.minimum(np.maximum(x, lo, out=x), hi, out=x)
    return clipped


def _vee_antisym(M: np.ndarray) -> np.ndarray:
    """vee(½(M − Mᵀ)) of a 3×3 matrix, (3,)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = M.tolist()
    return 0.5 * np.array([m21 - m12, m02 - m20, m10 - m01])


class GeometricAttitude:
    """Lee-style SO(3) attitude controller with RNE reaction-torque compensation (module docstring).

    Parameters
    ----------
    model : object
        The UAM model (anything with ``reaction_wrench(s, ddq, domega, f_z)``).
    cfg : Config
        Configuration: the UAV's inertia, the actuator limits, ``controller.attitude.dt``.
    gains : GeometricParams or None, optional
        ``k_R`` (3,) 1/s², ``k_omega`` (3,) 1/s and ``accelerations``; None: ``cfg.controller.geometric``,
        else :meth:`GeometricParams.default`.
    """

    def __init__(self, model: Any, cfg: Config, gains: GeometricParams | None = None):
        g = gains or cfg.controller.geometric or GeometricParams.default(cfg.uam.n_joints)
        self.model = model
        self.dt = float(cfg.controller.attitude.dt)
        self.J = np.asarray(cfg.uam.uav.inertia, dtype=float)
        self.kR = self.J * np.asarray(g.k_R)  # N·m/rad
        self.kw = self.J * np.asarray(g.k_omega)  # N·m·s/rad
        self.tau_max = actuator_limits(cfg).tau
        self._neg_tau_max = -self.tau_max
        self._quasi_static = g.accelerations == "quasi-static"
        self._zero_ddq, self._zero3 = np.zeros(cfg.uam.n_joints), np.zeros(3)

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def __call__(
        self, t: float, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """One attitude step: the geometric law of the module docstring, clipped to the body-torque box.

        Parameters
        ----------
        t : float
            Time, s (the law does not depend on it).
        state : State
            The measured state.
        target : AttitudeTarget
            The outer loop's target: η_r (rad), ω_r (rad/s) and ω̇_r (rad/s²).
        sig : CouplingSignals
            This step's cross-coupling signals: ``sig.f_z`` (N) and, unless quasi-static, ``sig.ddq`` and
            ``sig.domega`` (rad/s²) enter τ_rea.

        Returns
        -------
        tau : numpy.ndarray
            (3,) body torque τ, N·m.
        info : LoopInfo
            Status ``"ok"``, never a fallback; ``details`` holds ``"e_R"`` ((3,), rad), ``"tau_rea"``
            ((3,), N·m) and ``"saturated"`` (True where τ was clipped).
        """
        t0 = time.perf_counter()
        R = euler_to_matrix(state.euler)
        Rd = euler_to_matrix(target.euler)
        e_R = _vee_antisym(Rd.T @ R)
        w, wr, J = state.omega, target.omega, self.J
        e_w = w - wr
        if self._quasi_static:
            _, tau_rea = self.model.reaction_wrench(state, self._zero_ddq, self._zero3, sig.f_z)
        else:
            _, tau_rea = self.model.reaction_wrench(state, sig.ddq, sig.domega, sig.f_z)
        tau = (
            -self.kR * e_R - self.kw * e_w + _cross(w, J * w) - J * (_cross(w, wr) - target.domega) - tau_rea
        )
        clipped = _clip_into(tau, self._neg_tau_max, self.tau_max)
        info = LoopInfo(
            solve_time_s=time.perf_counter() - t0,
            status="ok",
            fallback=False,
            details={"e_R": e_R, "tau_rea": tau_rea, "saturated": clipped},
        )
        return tau, info


class ComputedTorqueArm:
    """Computed-torque PD joint controller on the moving base (module docstring).

    Parameters
    ----------
    model : object
        The UAM model (``arm_mcg`` when it has one, else ``arm_terms``: the same M, C, G).
    cfg : Config
        Configuration: the joint torque limits, ``controller.arm.dt`` (``controller.attitude.dt`` without
        an arm section).
    gains : GeometricParams or None, optional
        ``arm_kp`` (n,) 1/s², ``arm_kd`` (n,) 1/s; None: ``cfg.controller.geometric``, else
        :meth:`GeometricParams.default`.
    use_domega : bool, default False
        Evaluate M, C, G with the estimated base angular acceleration (True) or with ω̇ = 0 (False; see the
        notes).

    Notes
    -----
    Feeding the backward-difference ω̇ into the computed torque closes a loop arm torque -> reaction torque
    -> ω̇ -> arm torque one period late; with the paper's arm (its inertia about the UAV CoM is comparable to
    the UAV's, the distal joint's is ~1e-3 of it) that loop is unstable: measured on ``hover``, the run
    diverges within 5 s with ``use_domega=True`` and tracks with ``use_domega=False``. The base's ω and the
    thrust f_z (through the base's linear acceleration) are still used.
    """

    def __init__(
        self, model: Any, cfg: Config, gains: GeometricParams | None = None, *, use_domega: bool = False
    ):
        g = gains or cfg.controller.geometric or GeometricParams.default(cfg.uam.n_joints)
        self.model = model
        self._mcg = getattr(model, "arm_mcg", None)
        self.use_domega = use_domega
        self._zero3 = np.zeros(3)
        arm = cfg.controller.arm
        self.dt = float(arm.dt if arm is not None else cfg.controller.attitude.dt)
        self.kp = np.asarray(g.arm_kp, dtype=float)
        self.kd = np.asarray(g.arm_kd, dtype=float)
        self.tau_max = actuator_limits(cfg).tau_arm
        self._neg_tau_max = -self.tau_max

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def __call__(
        self, t: float, state: State, ref: Reference, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """One arm step: the computed-torque PD law, clipped to each joint's torque limit.

        Parameters
        ----------
        t : float
            Time, s (the law does not depend on it).
        state : State
            The measured state.
        ref : Reference
            The scenario's reference at ``t``: q_r (rad), q̇_r (rad/s) and q̈_r (rad/s²).
        sig : CouplingSignals
            This step's cross-coupling signals: ``sig.f_z`` (N) and, with ``use_domega``, ``sig.domega``
            (rad/s²) enter M, C, G.

        Returns
        -------
        tau_arm : numpy.ndarray
            (n_l,) joint torques τ_arm, N·m.
        info : LoopInfo
            Status ``"ok"``, never a fallback; ``details`` holds ``"saturated"`` (True where τ_arm was
            clipped).
        """
        t0 = time.perf_counter()
        domega = sig.domega if self.use_domega else self._zero3
        if self._mcg is not None:  # eq. (8) alone: the model's arm_terms also computes the sinc split Q, T
            M, C, G = self._mcg(state, domega, sig.f_z)
        else:
            a = self.model.arm_terms(state, domega, sig.f_z)
            M, C, G = a.M, a.C, a.G
        acc = ref.ddq + self.kd * (ref.dq - state.dq) + self.kp * (ref.q - state.q)
        tau = M @ acc + C @ state.dq + G
        clipped = _clip_into(tau, self._neg_tau_max, self.tau_max)
        info = LoopInfo(
            solve_time_s=time.perf_counter() - t0, status="ok", fallback=False, details={"saturated": clipped}
        )
        return tau, info


def make_geometric(cfg: Config, model: Any | None = None) -> Cascade:
    """The ``geometric`` controller: LMPC + attitude reference, SO(3) attitude, computed-torque arm.

    Parameters
    ----------
    cfg : Config
        Configuration; ``controller.geometric`` gives the gains (:meth:`GeometricParams.default` where it
        is absent).
    model : UAMModel or None, optional
        A :class:`~aeromanip.modelling.UAMModel` of ``cfg.uam``; None: built, ``coupling="exact"``, from the
        on-disk cache.

    Returns
    -------
    Cascade
        The controller, named ``"geometric"``.
    """
    if model is None:
        from aeromanip.modelling import UAMModel

        model = UAMModel(cfg.uam)
    geo = cfg.controller.geometric or GeometricParams.default(cfg.uam.n_joints)
    reference = AttitudeReference(geo.attitude_gain, feedforward=cfg.controller.rate_feedforward)
    outer = OuterLoop(cfg, ModelReactionForce(model, use_accelerations=False), attitude_reference=reference)
    return Cascade(
        outer, GeometricAttitude(model, cfg), ComputedTorqueArm(model, cfg), model, cfg, name="geometric"
    )
