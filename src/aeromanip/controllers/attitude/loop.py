"""The online attitude loop: tube LPV-MPC of eqs. (22)-(38) on a finished :class:`AttitudeDesign`.

Nominal parameters θ̃(i|k): i = 0 at the measurement; i >= 1 along the previous step's nominal ω̃ with the
arm signals held (only the ω-dependent part of P1 changes, so this costs no model evaluation).

With the rotor-lag state the actual torque τ_a is not measured: the loop runs the lag of the design on
the torques the rotors were given, its commands through the plant's allocation
(:class:`~aeromanip.plant.allocation.Allocator`, deterministic in the command): when roll, pitch and yaw
are demanded together the rotors saturate and the allocation gives up yaw torque.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from aeromanip.controllers.actuators import actuator_limits
from aeromanip.controllers.attitude.design import (
    RIGID_UAV,
    AttitudeDesign,
    attitude_weights,
)
from aeromanip.controllers.attitude.kernel import AttitudePrepare
from aeromanip.controllers.contracts import AttitudeTarget, CouplingSignals, LoopInfo
from aeromanip.controllers.monitors import OffsetMonitor, RateMonitor, TubeSample, tube_sample
from aeromanip.controllers.tube.kernel import (
    LOOP_LAG_SATURATED,
    LOOP_OFFSET,
    LOOP_OFFSET_CHECKED,
    LOOP_PLAN_RATES,
    LOOP_RATE,
    LOOP_SINGULAR,
    LOOP_TUBE_SHIFT,
)
from aeromanip.controllers.tube.mpc import TubeLPVMPC, loop_code_path, loop_info
from aeromanip.modelling import UAMModel
from aeromanip.modelling.lpv_kernel import AttitudeHorizon
from aeromanip.params import Config
from aeromanip.plant.allocation import Allocator
from aeromanip.types import State

__all__ = ["AttitudeTubeMPC"]


class AttitudeTubeMPC:
    """Attitude loop of the cascade (``AttitudeLoop``): tube LPV-MPC of eqs. (22)-(38).

    Parameters
    ----------
    cfg : Config
        Configuration; the loop reads ``controller.attitude``, ``controller.tube``,
        ``controller.exact_allocation`` and ``sim.mode``.
    model : UAMModel
        The UAM model whose reaction decomposition schedules the LPV model.
    design : AttitudeDesign
        The finished design (:func:`~aeromanip.controllers.attitude.design.attitude_design`). A rigid
        design gives the ERTF baseline's attitude MPC: the rigid-UAV model, and the arm's reaction torque
        estimated by recursive Newton-Euler from the measured signals, held over the horizon as a measured
        disturbance (u = τ + τ_rea); use it with ``tube=False``.
    tube : bool, default True
        False gives the nominal LPV-MPC (no tightening by reachable sets).
    terminal : bool, default True
        Impose the terminal constraint x̃(N) ∈ X_f (⊖ R(N) with the tube).

    Attributes
    ----------
    ddq_source : callable or None
        Where q̈ for τ̄ comes from, a callable returning (n_l,) rad/s²; None: the cascade's backward
        difference of the measured q̇ (see :mod:`aeromanip.controllers.lpv_mpc` for the choice of
        ``lpv-mpc``).
    """

    def __init__(
        self,
        cfg: Config,
        model: UAMModel,
        design: AttitudeDesign,
        *,
        tube: bool = True,
        terminal: bool = True,
    ):
        c = cfg.controller.attitude
        self.dt, self.model, self.rigid = float(c.dt), model, design.rigid
        self.lag = design.lag
        self.design = design.tube
        Q, R, _ = attitude_weights(c, self.lag)
        # State box: state_max on ω; with the lag, the input envelope on z = τ_a + τ̄ (a mean of held
        # commands, each in the actuator box of its step's input coordinates).
        x_max = np.asarray(c.state_max, float)
        if self.lag is not None:
            x_max = np.r_[x_max, self.design.u_env]
        uam = model.uam
        # The allocation of the rotor plant: the lag state runs on the torque it gives the rotors, and with
        # controller.exact_allocation the first torque must be one it gives exactly (Allocator.exact_torques).
        self._allocator = Allocator(uam.uav.rotors) if cfg.sim.mode == "rotors" else None
        self._exact = cfg.controller.exact_allocation and self._allocator is not None
        rows = self._allocator.exact_torques(0.0)[0] if self._exact else None
        self.mpc = TubeLPVMPC(
            self.design, c.horizon, Q, R, x_max, tube=tube, terminal=terminal, input_rows=rows
        )
        self.tau_max = actuator_limits(cfg).tau
        self._neg_tau_max = -self.tau_max
        N = c.horizon
        # The model along the horizon (eqs. 24-25) is written straight into the MPC kernel's input buffers:
        # its ω rows every step; with the lag, the rows of the lag state are constant (A0, B0).
        self._A, self._B = self.mpc.kernel.A, self.mpc.kernel.B
        self._A[:] = self.design.A0
        self._B[:] = self.design.B0
        self._horizon = AttitudeHorizon(
            uam.uav.inertia,
            model.uav_M_c,
            model.uav_M_s,
            self.dt,
            self._A,
            self._B,
            lag_c=None if self.lag is None else self.lag.c,
        )
        # θ's first 18 entries are the distinct parameters (the lag model repeats P2's 9).
        self.monitor = RateMonitor(self.design.rate_bound[:18])
        # The ERTF baseline evaluates its offset at measured accelerations and has no tube: nothing assumed.
        self.offsets = None if self.rigid else OffsetMonitor(cfg.controller.tube.ddq_error, self.dt)
        self._settle_gain = 1.0 if self.lag is None else 1.0 / (1.0 - self.lag.c)
        self._f_z_hover = uam.m_total * uam.gravity
        self._omegas = np.zeros((N, 3))  # scheduling rates along the horizon, ω̃(i)
        n_x = self.design.A0.shape[0]
        self._x, self._x_ref = np.zeros(n_x), np.zeros(n_x)
        self.ddq_source: Callable[[], np.ndarray] | None = None
        # Where the model, the kernels and the MPC's fused step are compiled, the step up to the plan is one
        # compiled call (AttitudePrepare); the rigid design and the exact-allocation rows keep the
        # stage-by-stage evaluation of the model, which is also the reference.
        self._native: AttitudePrepare | None = None
        if not (self.rigid or self._exact) and AttitudePrepare.supported(model, self.mpc):
            self._native = AttitudePrepare(
                model,
                self.mpc,
                self.dt,
                self.lag,
                self.design.rate_bound[:18],
                self.tau_max,
                allocator=self._allocator,
                offsets=self.offsets,
            )
        self.reset()

    @property
    def compiled(self) -> bool:
        """Whether a step runs as one compiled call (:class:`AttitudePrepare`), the solve included."""
        return self._native is not None

    @property
    def compiled_step(self) -> AttitudePrepare | None:
        """The compiled step (None without one), for the arm's call that runs the settle step."""
        return self._native

    @property
    def settle_gain(self) -> float:
        """1 / (1 − c) of the lag (1 without it): how much of a change of τ̄ the settle step's command
        carries."""
        return self._settle_gain

    def take_settled(self) -> np.ndarray:
        """The torque the arm's compiled call settled for this period (``ArmTubeMPC.settle_in_call``),
        which becomes this loop's torque, as :meth:`settle` returns it.

        Returns
        -------
        numpy.ndarray
            (3,) the torque to apply, N·m.
        """
        self._tau = tau = self._native.settled_torque()
        return tau

    @property
    def code_path(self) -> str:
        """Which implementation runs (:func:`~aeromanip.controllers.tube.mpc.loop_code_path`)."""
        return loop_code_path(self.compiled, self.mpc)

    def reset(self) -> None:
        """Forget all internal state (as after construction): the MPC's warm start, the monitors, the plan,
        the lag model's torque, and the last command (zero torque at the hover thrust)."""
        self.mpc.reset()
        self.monitor.reset()
        if self.offsets is not None:
            self.offsets.reset()
        self._prev_step = None
        self._plan_domega_in_call = False
        #: Periods whose lag step went through the allocation's saturating branch. The two paths decide on
        #: their own sums, so a command exactly at a thrust limit may count on one and not on the other
        #: (both branches give the same torque there, to round-off).
        self.lag_saturations = 0
        # The rotors' torque by the lag model of the allocated commands, N·m (the compiled step reads it).
        if self._native is not None:
            self._native.reset()
            self._tau_act = self._native.tau_act
            self._tau_act[:] = 0.0
        else:
            self._tau_act = np.zeros(3)
        self._tau = np.zeros(3)  # the torque commanded last, N·m
        self._f_z = self._f_z_hover  # the thrust commanded with it, N
        self._offset = np.zeros(3)  # the τ̄ of the last step's input coordinates, N·m

    def planned_domega(self) -> np.ndarray:
        """ω̇ over the coming period from the latest nominal plan, (ω̃(1|k) − ω̃(0|k))/dt, rad/s² (0 before)."""
        st = self._prev_step
        if st is None:
            return np.zeros(3)
        if self._plan_domega_in_call:  # the compiled call wrote it for this plan
            return self._native.plan_domega.copy()
        return (st.nominal_x[1, :3] - st.nominal_x[0, :3]) / self.dt

    def __call__(
        self, t: float, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """One attitude step: the LPV model along the horizon, the tube MPC, the torque τ = u − τ̄.

        Parameters
        ----------
        t : float
            Time, s (the attitude loop's law does not depend on it).
        state : State
            The measured state.
        target : AttitudeTarget
            What the outer loop asks of the attitude loop; the loop tracks ``target.omega`` (rad/s).
        sig : CouplingSignals
            This step's cross-coupling signals: ``sig.f_z`` (N), ``sig.domega`` (rad/s²) and, unless
            :attr:`ddq_source` is set (and always for a rigid design), ``sig.ddq`` (rad/s²).

        Returns
        -------
        tau : numpy.ndarray
            (3,) body torque τ, N·m.
        info : LoopInfo
            What the step did; ``details`` holds ``"tube"`` (the MPC step), ``"tube_now"`` (the tube sample
            of the measured ω, None without the tube), ``"rate_exceeded"`` (the rate monitor's verdict),
            ``"lpv_time_s"`` (wall time of the LPV evaluation, s; on the compiled path, which evaluates
            it inside its one call before the solve, the loop's Python before that call, the call itself
            being the tube step's ``tighten_time_s``), ``"input_offset"`` ((3,) τ̄, N·m) and,
            for a design that is not rigid, ``"offset_exceeded"`` (the offset monitor's verdict).
        """
        if self._native is not None:
            return self._compiled_call(state, target, sig)
        t0 = time.perf_counter()
        if self.rigid:
            r = RIGID_UAV
            offset = self.model.reaction_wrench(state, sig.ddq, sig.domega, sig.f_z)[1]
        else:
            offset_exceeded = self.offsets(state.dq)
            ddq = sig.ddq if self.ddq_source is None else self.ddq_source()
            self.offsets.assume(ddq)
            r = self.model.reaction(state, ddq, sig.domega, sig.f_z)
            offset = r.tau_bar
        N = self.mpc.N
        prev = self.mpc.previous_nominal
        # θ̃(i|k): i = 0 at the measured ω, i >= 1 along the previous nominal, ω̃(i+1|k-1).
        omegas = self._omegas
        omegas[0] = state.omega
        omegas[1:] = state.omega if prev is None else prev[2 : N + 1, :3]
        theta = self._horizon(r, omegas)  # writes the ω rows of A, B
        x, x_ref = self._x, self._x_ref
        x[:3], x_ref[:3] = state.omega, target.omega
        if self.lag is not None:
            self._lag_step()
            x[3:] = self._tau_act + offset
            self._f_z = sig.f_z
        rate_exceeded = self.monitor(theta)
        t_lpv = time.perf_counter() - t0
        sample = (
            tube_sample(self._prev_step, state.omega) if self.mpc.tube else None
        )  # no tube: nothing to contain
        row_lo = row_hi = None
        if self._exact:
            E, lo, hi = self._allocator.exact_torques(sig.f_z)
            # E τ = E u − E τ̄ in the input coordinates u = τ + τ̄; τ = 0 always stays allowed.
            at_zero = E @ offset
            row_lo = np.minimum(lo, 0.0) + at_zero
            row_hi = np.maximum(hi, 0.0) + at_zero
        step = self.mpc(
            x, x_ref, self._A, self._B, offset - self.tau_max, offset + self.tau_max, row_lo, row_hi
        )
        self._prev_step, self._plan_domega_in_call = step, False
        self._tau = tau = step.u - offset
        self._offset = offset
        extra = {} if self.rigid else {"offset_exceeded": offset_exceeded}
        return tau, loop_info(t0, step, sample, rate_exceeded, t_lpv, input_offset=offset, **extra)

    def _lag_step(self) -> None:
        """Advance the lag model by the period that ended: the torque commanded last through the allocation
        (0 at the start) has acted for one period."""
        a = self.lag.a
        report = self._allocator.allocate(self._f_z, self._tau)[1]
        self.lag_saturations += report.saturated
        given = self._tau - report.wrench_error[1:]
        self._tau_act[:] = a * self._tau_act + (1.0 - a) * given

    def _compiled_call(
        self, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """:meth:`__call__` as one compiled call, the solve included (same numbers)."""
        t0 = time.perf_counter()
        nat = self._native
        ddq = sig.ddq if self.ddq_source is None else self.ddq_source()
        if self.lag is not None:  # the call advances the lag model on the torque commanded last
            nat.tau_cmd[:] = self._tau
        t_python = time.perf_counter() - t0
        flags = nat(state.q, state.dq, ddq, state.omega, sig.f_z, target.omega, self._f_z)
        if self.lag is not None:
            self._f_z = sig.f_z
            self.lag_saturations += bool(flags & LOOP_LAG_SATURATED)
        offset_exceeded = self.offsets.record(bool(flags & LOOP_OFFSET_CHECKED), bool(flags & LOOP_OFFSET))
        if flags & LOOP_SINGULAR:
            raise np.linalg.LinAlgError("attitude LPV: I_t - M_d is singular")
        rate_exceeded = self.monitor.record(bool(flags & LOOP_RATE))
        sample = None
        if self.mpc.tube and self._prev_step is not None:  # the call wrote the sample's row
            sample = TubeSample.copy_of(nat.sample)
        step = self.mpc.complete(flags >> LOOP_TUBE_SHIFT, time.perf_counter() - t0 - t_python)
        final = bool(flags & LOOP_PLAN_RATES)  # the call's plan is the step's: it wrote the torque too
        self._prev_step, self._plan_domega_in_call = step, final
        self._offset = offset = nat.offset.copy()
        self._tau = tau = nat.tau_now.copy() if final else step.u - offset
        info = loop_info(
            t0, step, sample, rate_exceeded, t_python, input_offset=offset, offset_exceeded=offset_exceeded
        )
        return tau, info

    def settle(self, state: State, sig: CouplingSignals, ddq: np.ndarray) -> np.ndarray:
        """This period's torque with τ̄ at the arm's plan for the period, made after this loop ran.

        The QP used the q̈ of :attr:`ddq_source` (the arm's plan of one step earlier); the arm has since
        planned this period. The torque that gives the planned mean input u(0) under the new τ̄ is
        τ = u(0) − τ̄_old − (τ̄_new − τ̄_old)/(1 − c): τ̄ acts at once, the command through the lag (c = 0
        without it). With ``controller.exact_allocation`` the shift is shortened to the longest part that
        keeps the torque exactly allocatable. Clipped to the actuator box.

        Parameters
        ----------
        state : State
            The measured state of this period.
        sig : CouplingSignals
            This step's cross-coupling signals; ``sig.f_z`` (N) enters τ̄.
        ddq : numpy.ndarray
            (n_l,) the arm's planned joint acceleration for this period, rad/s².

        Returns
        -------
        numpy.ndarray
            (3,) the torque to apply, N·m; the torque of :meth:`__call__` unchanged for a rigid design or
            before the first step.
        """
        if self.rigid or self._prev_step is None:
            return self._tau
        if self._native is not None:  # the same numbers (the monitor's assumption too), in its workspace
            self._tau = tau = self._native.settle(ddq, self._settle_gain, self._tau)
            return tau
        new = self.model.reaction_tau_bar(state, ddq, sig.f_z)
        self.offsets.assume(ddq)
        shift = -self._settle_gain * (new - self._offset)
        if self._exact:  # the longest part of the shift that keeps the torque exactly allocatable
            E, lo, hi = self._allocator.exact_torques(sig.f_z)
            slope = E @ shift
            room = np.where(slope > 0, hi, lo) - E @ self._tau
            with np.errstate(divide="ignore", invalid="ignore"):
                reach = np.where(np.abs(slope) > 1e-12, room / slope, np.inf)
            shift = shift * float(np.clip(reach.min(), 0.0, 1.0))
        tau = self._tau + shift
        self._tau = tau = np.minimum(np.maximum(tau, self._neg_tau_max), self.tau_max)
        return tau
