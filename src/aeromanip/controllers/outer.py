"""The outer loop of Algorithm 1: translational LMPC (13)-(18) at 20 Hz, then the attitude reference
(19)-(21).

Every cascade of the project shares this loop; it is parameterised by where its reaction-force terms
``M_f, f̄`` of eq. (11) come from (:class:`ModelReactionForce` for the LPV-MPC and the geometric baseline;
the ERTF baseline supplies its own). With :class:`ModelReactionForce` over compiled model functions, the
plain :class:`AttitudeReference` and the compiled LMPC, a period is one compiled call
(:class:`~aeromanip.controllers.outer_kernel.OuterStep`); the Python here is its reference and what runs
otherwise.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from aeromanip import native
from aeromanip.controllers.actuators import actuator_limits
from aeromanip.controllers.attitude_reference import AttitudeReference
from aeromanip.controllers.contracts import (
    AttitudeTarget,
    LoopInfo,
    OuterCommand,
    ReactionForceFn,
    ReactionForceTerms,
    Reference,
    ReferencePreview,
)
from aeromanip.controllers.lmpc import LMPCInfo, TranslationalLMPC
from aeromanip.controllers.outer_kernel import (
    OuterStep,
    StepDetails,
    attitude_result,
    outer_step_supported,
)
from aeromanip.controllers.qp import QPStatus
from aeromanip.params import Config
from aeromanip.types import State, filled

__all__ = ["ModelReactionForce", "OuterLoop"]


class ModelReactionForce:
    """Reaction-force terms M_f, f̄ of eq. (11) from the model at the measured state.

    Parameters
    ----------
    model : object
        A :class:`~aeromanip.modelling.UAMModel` (anything with ``reaction(s, ddq, domega, f_z)``).
    use_accelerations : bool, default True
        Evaluate f̄ with the estimated ω̇ and q̈ (True) or with ω̇ = q̈ = 0 (False: the quasi-static
        reaction — arm weight, centripetal and Coriolis terms at the measured ω, q, q̇).

    Notes
    -----
    With ``use_accelerations=True`` the attitude reference closes a loop through the arm's inertial
    reaction: the attitude target sets ω̇ (and, through the base motion, q̈), whose backward difference
    moves f̄ and hence the next target. With the paper's numbers (arm inertia about the UAV CoM comparable to
    the UAV's) that loop has a gain above one at the outer rate: measured, the ``geometric`` cascade on
    ``hover`` grows a 20 Hz oscillation by ~4x per outer step. The quasi-static terms avoid it.
    """

    def __init__(self, model: Any, *, use_accelerations: bool = True):
        self.model = model
        self.use_accelerations = use_accelerations

    def __call__(self, state: State, ddq: np.ndarray, domega: np.ndarray) -> ReactionForceTerms:
        """The reaction-force terms at the measured state.

        Parameters
        ----------
        state : State
            The measured state.
        ddq : numpy.ndarray
            (n_l,) joint acceleration estimate, rad/s² (ignored without ``use_accelerations``).
        domega : numpy.ndarray
            (3,) body angular acceleration estimate, rad/s² (ignored without ``use_accelerations``).

        Returns
        -------
        ReactionForceTerms
            ``M_f`` ((3,), dimensionless) and ``f_bar`` ((3,), N), body frame; f_z enters only the torque
            terms of the decomposition, so the force terms do not depend on it.
        """
        if not self.use_accelerations:
            ddq, domega = np.zeros(state.n_joints), np.zeros(3)
        # f_z enters only the torque terms of the decomposition; the force terms do not depend on it.
        force_terms = getattr(self.model, "reaction_force_terms", None)
        if force_terms is not None:  # the same M_f, f_bar without evaluating the torque terms
            M_f, f_bar = force_terms(state, ddq, domega)
            return ReactionForceTerms(M_f=M_f, f_bar=f_bar)
        r = self.model.reaction(state, ddq, domega, 0.0)
        return ReactionForceTerms(M_f=r.M_f, f_bar=r.f_bar)


def _lmpc_status(info: LMPCInfo) -> str:
    if info.fallback:
        return f"fallback_{info.fallback_kind}"
    return "soft" if info.status == QPStatus.SOFT_OPTIMAL else "ok"


class OuterLoop:
    """Translational LMPC (13)-(18) and attitude reference (19)-(21), the outer loop of Algorithm 1.

    Parameters
    ----------
    cfg : Config
        Configuration: ``cfg.controller.translation`` for the LMPC, ``cfg.controller.attitude_gain`` and
        ``cfg.controller.rate_feedforward`` for the attitude reference, the thrust range of the actuator
        limits.
    reaction_force : ReactionForceFn
        Source of the reaction-force terms ``M_f, f̄`` of eq. (11), see :data:`ReactionForceFn`.
    lmpc : TranslationalLMPC or None, optional
        Overrides the default :class:`TranslationalLMPC` of ``cfg``.
    attitude_reference : AttitudeReference or None, optional
        Overrides the default :class:`AttitudeReference` of ``cfg``.
    compiled : bool or None, optional
        Run each period as one compiled call where it can be (``reaction_force`` a
        :class:`ModelReactionForce` over compiled model functions, ``attitude_reference`` an
        :class:`AttitudeReference`, the LMPC compiled); default: when
        :func:`aeromanip.native.native_enabled`. The pieces are bound at construction: replacing
        ``reaction_force`` or ``attitude_reference`` afterwards affects the Python path only.

    Notes
    -----
    The LMPC is given the reference over its horizon: x_m^r(i|k) at t + i·dt, i = 1..N, from a
    :class:`ReferencePreview` when one is passed, otherwise from the second-order Taylor expansion of
    ``ref`` (its analytic velocity and acceleration), which is exact for references of constant
    acceleration. The attitude target's ``domega`` is the backward difference of ω_r over outer steps.
    """

    def __init__(
        self,
        cfg: Config,
        reaction_force: ReactionForceFn,
        *,
        lmpc: TranslationalLMPC | None = None,
        attitude_reference: AttitudeReference | None = None,
        compiled: bool | None = None,
    ):
        self.lmpc = TranslationalLMPC(cfg) if lmpc is None else lmpc
        self.attitude_reference = (
            AttitudeReference(cfg.controller.attitude_gain, feedforward=cfg.controller.rate_feedforward)
            if attitude_reference is None
            else attitude_reference
        )
        self.reaction_force = reaction_force
        self._f_min, self._f_max = actuator_limits(cfg).f_z
        self.dt = float(self.lmpc.dt)
        self.N = int(self.lmpc.N)
        self._offsets = self.dt * np.arange(1, self.N + 1)  # horizon times relative to t, s
        self._x = np.zeros(6)
        self._traj = np.zeros((self.N, 6))
        self._step: OuterStep | None = None
        ar = self.attitude_reference
        if (
            native.wanted(compiled)
            and type(reaction_force) is ModelReactionForce
            and type(ar) is AttitudeReference
            and outer_step_supported(self.lmpc, reaction_force.model)
        ):
            self._step = OuterStep(
                self.lmpc,
                reaction_force.model,
                use_accelerations=reaction_force.use_accelerations,
                gain=ar.gain,
                feedforward=ar.feedforward,
                f_min=self._f_min,
                f_max=self._f_max,
            )
            self._lmpc_c = self.lmpc  # the compiled step's LMPC, whatever later wraps self.lmpc
        self.reset()

    @property
    def stage_s(self) -> tuple[float, ...] | None:
        """The compiled period's stage times of the last step (:attr:`OuterStep.stage_s`), s; None on
        the Python path."""
        return None if self._step is None else self._step.stage_s

    @property
    def code_path(self) -> str:
        """Which implementation a period runs: ``"compiled"`` (one compiled call, the LMPC's fallbacks
        in Python), ``"compiled-lmpc"`` (the LMPC's step compiled, the rest in Python) or ``"numpy"``."""
        if self._step is not None:
            return "compiled"
        return "compiled-lmpc" if getattr(self.lmpc, "compiled", False) else "numpy"

    def reset(self) -> None:
        """Forget the past (LMPC, attitude reference, the previous ω_r)."""
        self.lmpc.reset()
        self.attitude_reference.reset()
        if self._step is not None:
            self._step.reset()
        self._omega_prev: np.ndarray | None = None
        self._t_prev = 0.0

    def horizon_reference(self, t: float, ref: Reference, preview: ReferencePreview | None) -> np.ndarray:
        """The LMPC's reference over its horizon, at t + i·dt, i = 1..N.

        Parameters
        ----------
        t : float
            Time of the step, s.
        ref : Reference
            The reference at ``t``; its position, velocity and acceleration give the second-order Taylor
            expansion used without a preview.
        preview : ReferencePreview or None
            The reference over the horizon; None: the Taylor expansion of ``ref``.

        Returns
        -------
        numpy.ndarray
            (N, 6) reference ``[x, ẋ, y, ẏ, z, ż]``, m and m/s. Without a preview it is a buffer the loop
            overwrites at the next call.
        """
        times = t + self._offsets
        if preview is not None:
            return preview.translational(times)
        tau = self._offsets[:, None]
        traj = self._traj
        traj[:, 0::2] = ref.pos + ref.vel * tau + 0.5 * ref.acc * tau * tau
        traj[:, 1::2] = ref.vel + ref.acc * tau
        return traj

    def __call__(
        self,
        t: float,
        state: State,
        ref: Reference,
        *,
        domega: np.ndarray | None = None,
        ddq: np.ndarray | None = None,
        preview: ReferencePreview | None = None,
    ) -> tuple[OuterCommand, LoopInfo]:
        """One outer-loop step.

        Parameters
        ----------
        t : float
            Time, s.
        state : State
            The measured state.
        ref : Reference
            The reference at ``t``.
        domega : numpy.ndarray or None, optional
            (3,) body angular acceleration estimate, rad/s², for the reaction terms; None: 0.
        ddq : numpy.ndarray or None, optional
            (n_l,) joint acceleration estimate, rad/s², for the reaction terms; None: 0.
        preview : ReferencePreview or None, optional
            The reference over the horizon (see the class notes).

        Returns
        -------
        cmd : OuterCommand
            The thrust f_z (N, clipped to the thrust range of the actuator limits), the LMPC's planned force
            u* (N) and the attitude target.
        info : LoopInfo
            What the step did: status ``"ok"``, ``"soft"`` or ``"fallback_<kind>"`` of the LMPC, an
            ``"ok"`` turned ``"no_thrust_solution"`` where the attitude reference's ``ok`` is False;
            ``fallback`` True on an LMPC fallback or where ``ok`` is False; ``details`` holds ``"lmpc"``
            (:class:`LMPCInfo`), ``"attitude_reference"`` (its output), ``"M_f"`` and ``"f_bar"`` (on the
            compiled path a mapping that builds them when read, :class:`StepDetails`). On the compiled
            path the LMPC's ``solve_time_s`` is the whole step's.
        """
        t0 = time.perf_counter()
        if self._step is not None:
            return self._compiled_call(t0, t, state, ref, domega, ddq, preview)
        x = self._x
        x[0::2] = state.pos
        x[1::2] = state.vel
        u_star, lmpc_info = self.lmpc(t, x, self.horizon_reference(t, ref, preview))
        if domega is None:
            domega = np.zeros(3)
        if ddq is None:
            ddq = np.zeros(state.n_joints)
        M_f, f_bar = self.reaction_force(state, ddq, domega)
        ar = self.attitude_reference(t, u_star, ref.yaw, M_f, f_bar, state.euler)
        if self._omega_prev is None or t <= self._t_prev:
            domega_r = np.zeros(3)
        else:
            domega_r = (ar.omega - self._omega_prev) / (t - self._t_prev)
        self._omega_prev = ar.omega
        self._t_prev = float(t)
        status = _lmpc_status(lmpc_info)
        if not ar.ok:
            status = "no_thrust_solution" if status == "ok" else status
        # The thrust range every controller imposes (actuator_limits); the attitude target stays the one
        # that points this thrust along the planned force.
        f_z = min(max(ar.f_z, self._f_min), self._f_max)
        cmd = OuterCommand(
            f_z=f_z, u_star=u_star, target=AttitudeTarget(euler=ar.euler, omega=ar.omega, domega=domega_r)
        )
        info = LoopInfo(
            solve_time_s=time.perf_counter() - t0,
            status=status,
            fallback=lmpc_info.fallback or not ar.ok,
            details={"lmpc": lmpc_info, "attitude_reference": ar, "M_f": M_f, "f_bar": f_bar},
        )
        return cmd, info

    def _compiled_call(
        self,
        t0: float,
        t: float,
        state: State,
        ref: Reference,
        domega: np.ndarray | None,
        ddq: np.ndarray | None,
        preview: ReferencePreview | None,
    ) -> tuple[OuterCommand, LoopInfo]:
        """:meth:`__call__` as one compiled call (the LMPC's fallbacks in Python)."""
        step, lmpc = self._step, self._lmpc_c
        flag = step(t, state, ref, domega, ddq, preview)
        if flag == 1 or flag == 2:
            lmpc.solved(t)
            status = "soft" if flag == 2 else "ok"
            fallback = False
            lmpc_info = None
        else:  # the hard QP gave no solution: the LMPC's softened QP and fallbacks, then the rest in C
            _, lmpc_info = lmpc.unsolved(t0, t, flag)
            step.finish()
            status, fallback = _lmpc_status(lmpc_info), lmpc_info.fallback
        o = step.out.copy()
        ok = step.ok
        if not ok:
            self.attitude_reference.failures += 1
            status = "no_thrust_solution" if status == "ok" else status
            fallback = True
        target = filled(AttitudeTarget, euler=o[3:6], omega=o[6:9], domega=o[9:12])
        cmd = filled(OuterCommand, f_z=step.f_z, u_star=o[0:3], target=target)
        elapsed = time.perf_counter() - t0
        if lmpc_info is None:
            details = StepDetails(o, lmpc, flag, lmpc.fallback_count, elapsed, ok)
        else:
            details = {
                "lmpc": lmpc_info,
                "attitude_reference": attitude_result(o, ok),
                "M_f": o[12:15],
                "f_bar": o[15:18],
            }
        return cmd, filled(LoopInfo, solve_time_s=elapsed, status=status, fallback=fallback, details=details)
