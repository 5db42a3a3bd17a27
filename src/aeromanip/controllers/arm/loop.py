"""The online arm loop: tube LPV-MPC of eqs. (39)-(48) on a finished :class:`ArmDesign`.

Nominal parameters θ̃(i|k): frozen at the measurement over the horizon. Evaluating the arm terms along the
previous prediction costs one model evaluation per horizon step; the tube covers the drift through i·Δφ̄
instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from aeromanip.controllers.actuators import actuator_limits
from aeromanip.controllers.arm.design import ArmDesign, ArmParameters
from aeromanip.controllers.arm.kernel import ArmPrepare
from aeromanip.controllers.contracts import CouplingSignals, LoopInfo, Reference
from aeromanip.controllers.monitors import OffsetMonitor, RateMonitor, TubeSample, tube_sample
from aeromanip.controllers.tube.kernel import (
    LOOP_OFFSET,
    LOOP_OFFSET_CHECKED,
    LOOP_PLAN_RATES,
    LOOP_RATE,
    LOOP_SETTLED,
    LOOP_SINGULAR,
    LOOP_TUBE_SHIFT,
)
from aeromanip.controllers.tube.mpc import TubeLPVMPC, TubeStep, loop_code_path, loop_info
from aeromanip.modelling import UAMModel
from aeromanip.params import Config
from aeromanip.types import State

if TYPE_CHECKING:
    from aeromanip.controllers.attitude.loop import AttitudeTubeMPC

__all__ = ["ArmTubeMPC"]


class ArmTubeMPC:
    """Arm loop of the cascade (``ArmLoop``): tube LPV-MPC of eqs. (39)-(48).

    Parameters
    ----------
    cfg : Config
        Configuration; the loop reads ``controller.arm`` and ``controller.tube``.
    model : UAMModel
        The UAM model.
    design : ArmDesign
        The finished design (:func:`~aeromanip.controllers.arm.design.arm_design`); a fixed-base design
        gives the ERTF baseline's arm MPC.
    tube : bool, default True
        False gives the nominal LPV-MPC.
    terminal : bool, default True
        Impose the terminal constraint x̃(N) ∈ X_f (⊖ R(N) with the tube).

    Attributes
    ----------
    domega_source : callable or None
        Where ω̇ for the arm terms comes from, a callable returning (3,) rad/s²; None: the cascade's
        backward difference of the measured ω.
    settled_attitude : bool
        Whether the last call ran the cascade's settle step for the attitude loop (see
        :meth:`settle_in_call`).
    """

    def __init__(
        self, cfg: Config, model: UAMModel, design: ArmDesign, *, tube: bool = True, terminal: bool = True
    ):
        c = cfg.controller.arm
        self.dt, self.model, self.n = float(c.dt), model, model.n
        fixed_base = design.fixed_base
        self.design = design.tube
        self.mpc = TubeLPVMPC(
            self.design,
            c.horizon,
            np.diag(c.Q),
            np.diag(c.R),
            np.asarray(c.state_max),
            tube=tube,
            terminal=terminal,
        )
        self.tau_max = actuator_limits(cfg).tau_arm
        self._neg_tau_max = -self.tau_max
        self._params = ArmParameters(model, self.dt, fixed_base)
        # The model along the horizon is written straight into the MPC kernel's input buffers.
        self._A, self._B = self.mpc.kernel.A, self.mpc.kernel.B
        # φ's 3 n² entries are the distinct parameters (symplectic_parameters repeats them).
        self.monitor = RateMonitor(self.design.rate_bound[: 3 * self.n * self.n])
        # T at the assumed ω̇ (the attitude's plan); the fixed-base model assumes none.
        self.offsets = None if fixed_base else OffsetMonitor(cfg.controller.tube.domega_error, self.dt)
        n2 = 2 * self.n
        self._x, self._x_ref = np.zeros(n2), np.zeros(n2)
        self.domega_source: Callable[[], np.ndarray] | None = None
        # Where the model, the kernels and the MPC's fused step are compiled, the step up to the plan is one
        # compiled call (ArmPrepare); the stage-by-stage path is the reference.
        self._native: ArmPrepare | None = None
        if ArmPrepare.supported(model, self.mpc):
            rate_bound = self.design.rate_bound[: 3 * self.n * self.n]
            self._native = ArmPrepare(
                model, self.mpc, self.dt, fixed_base, rate_bound, self.tau_max, offsets=self.offsets
            )
        self.reset()

    @property
    def compiled(self) -> bool:
        """Whether a step runs as one compiled call (:class:`ArmPrepare`), the solve included."""
        return self._native is not None

    @property
    def code_path(self) -> str:
        """Which implementation runs (:func:`~aeromanip.controllers.tube.mpc.loop_code_path`)."""
        return loop_code_path(self.compiled, self.mpc)

    def reset(self) -> None:
        """Forget all internal state (as after construction): the MPC's warm start, the monitors, the plan."""
        self.mpc.reset()
        self.monitor.reset()
        if self.offsets is not None:
            self.offsets.reset()
        if self._native is not None:
            self._native.reset()
        self._prev_step = None
        self._plan_rates: np.ndarray | None = np.zeros((2, self.n))
        self._plan_ddq_in_call = False
        self.settled_attitude = False

    def settle_in_call(self, attitude: AttitudeTubeMPC) -> bool:
        """Run the cascade's settle step for ``attitude`` inside this loop's compiled call (the same
        numbers as :meth:`AttitudeTubeMPC.settle` at :meth:`current_ddq`, without the Python around it).

        Where it runs, a call sets :attr:`settled_attitude`, and :meth:`AttitudeTubeMPC.take_settled`
        gives the torque. It needs both loops' compiled calls and equal periods (both loops run in every
        period, the attitude's first); elsewhere nothing changes.

        Parameters
        ----------
        attitude : AttitudeTubeMPC
            The cascade's attitude loop.

        Returns
        -------
        bool
            Whether the settle step now runs in this loop's call.
        """
        partner = attitude.compiled_step
        if self._native is None or partner is None or abs(self.dt - attitude.dt) > 1e-12:
            return False
        self._native.settle_attitude(partner, attitude.settle_gain)
        return True

    def planned_ddq(self) -> np.ndarray:
        """q̈ over the period after this one from the latest nominal plan, (q̃̇(2|k) − q̃̇(1|k))/dt, rad/s²."""
        return self._plan_ddq()[1]

    def current_ddq(self) -> np.ndarray:
        """q̈ over the current period from the latest nominal plan, (q̃̇(1|k) − q̇(k))/dt, rad/s² (0 before)."""
        return self._plan_ddq()[0]

    def _plan_ddq(self) -> np.ndarray:
        """(2, n): rows i = 0, 1 of (q̃̇(i+1|k) − q̃̇(i|k))/dt of the latest nominal plan, rad/s² (0 before the
        first step), computed at the first read after the step (the cascade reads both every period), or
        taken from the compiled call that wrote them for that plan."""
        if self._plan_rates is None:
            if self._plan_ddq_in_call:
                self._plan_rates = self._native.plan_ddq.copy()
            else:
                n, X = self.n, self._prev_step.nominal_x
                self._plan_rates = (X[1:3, n:] - X[0:2, n:]) / self.dt
        return self._plan_rates

    def _keep(self, step: TubeStep, plan_ddq_in_call: bool = False) -> None:
        """Keep ``step`` as the latest plan (``plan_ddq_in_call``: the compiled call wrote its
        accelerations)."""
        self._prev_step, self._plan_rates, self._plan_ddq_in_call = step, None, plan_ddq_in_call

    def __call__(
        self, t: float, state: State, ref: Reference, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """One arm step: the LPV model at the measurement, the tube MPC, the torque clipped to ±τ_max.

        Parameters
        ----------
        t : float
            Time, s (the arm loop's law does not depend on it).
        state : State
            The measured state.
        ref : Reference
            The scenario's reference at ``t``; the loop tracks ``ref.q`` (rad) and ``ref.dq`` (rad/s).
        sig : CouplingSignals
            This step's cross-coupling signals: ``sig.f_z`` (N) and, unless :attr:`domega_source` is set,
            ``sig.domega`` (rad/s²) enter the arm's LPV model.

        Returns
        -------
        tau_arm : numpy.ndarray
            (n_l,) joint torques τ_arm = ũ + T, N·m, clipped to ±τ_max of the actuator limits.
        info : LoopInfo
            What the step did; ``details`` holds ``"tube"`` (the MPC step), ``"tube_now"`` (the tube sample
            of the measured state, None without the tube), ``"rate_exceeded"`` (the rate monitor's
            verdict), ``"lpv_time_s"`` (wall time of the LPV evaluation, s) and, on a floating base,
            ``"offset_exceeded"`` (the offset monitor's verdict).
        """
        if self._native is not None:
            return self._compiled_call(state, ref, sig)
        t0 = time.perf_counter()
        domega = sig.domega if self.domega_source is None else self.domega_source()
        details = {}
        if self.offsets is not None:
            details["offset_exceeded"] = self.offsets(state.omega)
            self.offsets.assume(domega)
        lpv = self._params.lpv(state, domega, sig.f_z)
        self._A[:] = lpv.A
        self._B[:] = lpv.B
        rate_exceeded = self.monitor(lpv.phi)
        t_lpv = time.perf_counter() - t0
        n, x, x_ref = self.n, self._x, self._x_ref
        x[:n], x[n:] = state.q, state.dq
        x_ref[:n], x_ref[n:] = ref.q, ref.dq
        sample = tube_sample(self._prev_step, x) if self.mpc.tube else None  # no tube: nothing to contain
        step = self.mpc(x, x_ref, self._A, self._B, self._neg_tau_max - lpv.T, self.tau_max - lpv.T)
        self._keep(step)
        # np.clip(v, -τ_max, τ_max): its values (max, then min) without its Python dispatch.
        tau = np.minimum(np.maximum(step.u + lpv.T, self._neg_tau_max), self.tau_max)
        return tau, loop_info(t0, step, sample, rate_exceeded, t_lpv, **details)

    def _compiled_call(
        self, state: State, ref: Reference, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """:meth:`__call__` as one compiled call, the solve included (same numbers)."""
        t0 = time.perf_counter()
        domega = sig.domega if self.domega_source is None else self.domega_source()
        t_python = time.perf_counter() - t0
        nat = self._native
        flags = nat(state.q, state.dq, state.omega, domega, sig.f_z, ref.q, ref.dq)
        details = {}
        if self.offsets is not None:  # the call ran the monitor's check
            checked, exceeded = bool(flags & LOOP_OFFSET_CHECKED), bool(flags & LOOP_OFFSET)
            details["offset_exceeded"] = self.offsets.record(checked, exceeded)
        if flags & LOOP_SINGULAR:
            raise np.linalg.LinAlgError("arm LPV: the arm's mass matrix is singular")
        rate_exceeded = self.monitor.record(bool(flags & LOOP_RATE))
        self.settled_attitude = bool(flags & LOOP_SETTLED)
        sample = None
        if self.mpc.tube and self._prev_step is not None:  # the call wrote the sample's row
            sample = TubeSample.copy_of(nat.sample)
        step = self.mpc.complete(flags >> LOOP_TUBE_SHIFT, time.perf_counter() - t0 - t_python)
        final = bool(flags & LOOP_PLAN_RATES)  # the call's plan is the step's: it wrote the torque too
        self._keep(step, final)
        tau = (
            nat.tau.copy()
            if final
            else np.minimum(np.maximum(step.u + nat.T, self._neg_tau_max), self.tau_max)
        )
        return tau, loop_info(t0, step, sample, rate_exceeded, t_python, **details)
