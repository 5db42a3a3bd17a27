"""The multi-rate cascade of Algorithm 1: outer loop (20 Hz), then attitude and arm (40 Hz), zero-order hold.

:class:`Cascade` is called by the runner every base control period ``dt`` — the greatest common divisor of
the loop periods (0.025 s for the paper's 0.05 / 0.025 / 0.025 s). At each call, in the order of
Algorithm 1:

1. the coupling estimators are updated from the measurement: ω̇ and q̈ by backward differences of the
   measured ω and q̇ over the last base period;
2. the outer loop runs when t is on its grid; it fixes f_z and the attitude target;
3. the attitude loop runs on its grid with the coupling signals (f_z of this step);
4. the arm loop runs on its grid with the same signals;
5. when both ran and the cascade has a ``settle`` step, the attitude torque is re-evaluated with what the
   arm has just planned for this period (``lpv-mpc``: τ̄ at the arm's planned q̈).

A loop that does not run holds its last command (zero-order hold). Grids are counted in base periods from
t = 0 (the time of the first call after :meth:`Cascade.reset`), so they stay exact for any run length.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from aeromanip.controllers.actuators import actuator_limits
from aeromanip.controllers.contracts import (
    ArmLoop,
    AttitudeLoop,
    AttitudeTarget,
    CouplingSignals,
    LoopInfo,
    Reference,
    ReferencePreview,
)
from aeromanip.controllers.outer import OuterLoop
from aeromanip.params import Config, ConfigError
from aeromanip.types import Inputs, State, filled

__all__ = ["Cascade", "CascadeInfo", "LoopRates", "code_path", "loop_rates"]


@dataclass(frozen=True)
class LoopRates:
    """Periods of the loops as whole numbers of physics steps.

    Attributes
    ----------
    physics_dt : float
        Plant step, s.
    outer : int
        Period of the outer loop, physics steps.
    attitude : int
        Period of the attitude loop, physics steps.
    arm : int
        Period of the arm loop, physics steps.
    base : int
        Their greatest common divisor (the runner's control period), physics steps.
    """

    physics_dt: float
    outer: int
    attitude: int
    arm: int
    base: int

    @property
    def control_dt(self) -> float:
        """The base control period, s."""
        return self.base * self.physics_dt

    def every(self, loop: str) -> int:
        """How many base periods lie between two runs of ``loop``.

        Parameters
        ----------
        loop : {"outer", "attitude", "arm"}
            The loop.

        Returns
        -------
        int
            Its period in base periods.
        """
        return getattr(self, loop) // self.base


def _steps(dt: float, physics_dt: float, field_path: str) -> int:
    n = round(dt / physics_dt)
    if n < 1 or abs(n * physics_dt - dt) > 1e-9 * max(1.0, dt):
        raise ConfigError(field_path, f"a whole multiple of sim.physics_dt = {physics_dt} s", dt)
    return int(n)


def code_path(controller: object) -> dict[str, str]:
    """Which implementation each loop of ``controller`` runs, for a record's metadata.

    Parameters
    ----------
    controller : object
        A cascade, or any controller (loops it lacks are left out).

    Returns
    -------
    dict of str to str
        ``"outer"``: the outer loop's ``code_path`` (``"compiled"``: the period one compiled call;
        ``"compiled-lmpc"``: the LMPC's numbers in C, the attitude reference in Python; ``"numpy"``);
        ``"attitude"`` and ``"arm"``: a tube loop's ``code_path`` (``"compiled"``,
        ``"compiled-mpc"``, ``"stages-c"``, ``"numpy"``), ``"python"`` for a loop without tube kernels;
        ``"model"``: the backend of the model's generated functions (``"c"`` or ``"python"``).
    """
    out = {}
    outer = getattr(controller, "outer", None)
    if getattr(outer, "code_path", None) is not None:
        out["outer"] = outer.code_path
    for name in ("attitude", "arm"):
        loop = getattr(controller, name, None)
        if loop is not None:
            out[name] = getattr(loop, "code_path", "python")
    attitude = getattr(controller, "attitude", None)
    model = getattr(attitude, "model", None) or getattr(controller, "model", None)
    backend = getattr(model, "backend", None)
    if backend is not None:
        out["model"] = backend
    return out


def loop_rates(cfg: Config) -> LoopRates:
    """Loop periods of ``cfg`` in physics steps.

    Parameters
    ----------
    cfg : Config
        Configuration: ``sim.physics_dt`` and ``controller.{translation,attitude,arm}.dt`` (the arm takes
        the attitude's period when ``controller.arm`` is None).

    Returns
    -------
    LoopRates
        The periods.

    Raises
    ------
    ConfigError
        A loop period (``controller.{translation,attitude,arm}.dt``) is not a whole multiple of
        ``sim.physics_dt``; the message names the field.
    """
    h = float(cfg.sim.physics_dt)
    c = cfg.controller
    outer = _steps(c.translation.dt, h, "controller.translation.dt")
    att = _steps(c.attitude.dt, h, "controller.attitude.dt")
    arm_dt = c.arm.dt if c.arm is not None else c.attitude.dt
    arm = _steps(arm_dt, h, "controller.arm.dt")
    return LoopRates(physics_dt=h, outer=outer, attitude=att, arm=arm, base=math.gcd(outer, att, arm))


@dataclass(frozen=True)
class CascadeInfo:
    """What one cascade call did.

    Attributes
    ----------
    outer : LoopInfo or None
        The outer loop's info when it ran in this call, else None (held).
    attitude : LoopInfo or None
        The attitude loop's info when it ran in this call, else None (held).
    arm : LoopInfo or None
        The arm loop's info when it ran in this call, else None (held).
    f_z : float
        Thrust applied, N.
    u_star : numpy.ndarray
        (3,) the LMPC force held, N.
    target : AttitudeTarget
        The attitude target held.
    signals : CouplingSignals
        The coupling signals of this call.
    step_time_s : float
        Wall time of the whole call, s.
    """

    outer: LoopInfo | None
    attitude: LoopInfo | None
    arm: LoopInfo | None
    f_z: float
    u_star: np.ndarray
    target: AttitudeTarget
    signals: CouplingSignals
    step_time_s: float


class _BackwardDifference:
    """Backward difference of a sampled signal; zero on the first sample and for repeated times."""

    def __init__(self, n: int):
        self._prev = np.zeros(n)
        self._t: float | None = None
        self.value = np.zeros(n)

    def reset(self) -> None:
        self._t = None
        self.value = np.zeros_like(self.value)

    def update(self, t: float, x: np.ndarray) -> np.ndarray:
        if self._t is not None and t > self._t:
            # A new array each time: the value is handed out inside frozen records.
            self.value = (x - self._prev) / (t - self._t)
        self._prev[:] = x
        self._t = t
        return self.value


class Cascade:
    """Algorithm 1: multi-rate outer, attitude and arm loops with zero-order hold.

    Parameters
    ----------
    outer : OuterLoop
        The outer loop (LMPC + attitude reference).
    attitude : AttitudeLoop
        An :class:`~aeromanip.controllers.contracts.AttitudeLoop`.
    arm : ArmLoop
        An :class:`~aeromanip.controllers.contracts.ArmLoop`.
    model : UAMModel
        The UAM model, for the recorded reaction estimate: ``reaction_wrench_rows`` (a block of samples)
        or ``reaction_wrench`` (one sample).
    cfg : Config
        Configuration (loop periods and the physics step).
    name : str, default ""
        The controller's registered name (for records).
    settle : callable, optional
        Step 5 of the module docstring, ``settle(measurement, signals) -> tau`` (N·m, (3,)); None: none.

    Raises
    ------
    ConfigError
        A loop period is not a whole multiple of the physics step, or a loop's ``dt`` differs from its
        configured period.
    """

    def __init__(
        self,
        outer: OuterLoop,
        attitude: AttitudeLoop,
        arm: ArmLoop,
        model: Any,
        cfg: Config,
        name: str = "",
        settle: Callable[[State, CouplingSignals], np.ndarray] | None = None,
    ):
        self.outer, self.attitude, self.arm = outer, attitude, arm
        self.settle = settle
        self.model = model
        if hasattr(model, "load"):  # generate and compile now: the first control step must not
            model.load()
        self.cfg = cfg
        self.name = name
        self.limits = actuator_limits(cfg)
        self.rates = rates = loop_rates(cfg)
        for loop, path, period in (
            (outer, "controller.translation.dt", rates.outer),
            (attitude, "controller.attitude.dt", rates.attitude),
            (arm, "controller.arm.dt", rates.arm),
        ):
            if abs(loop.dt - period * rates.physics_dt) > 1e-9:
                raise ConfigError(path, f"the period of the {type(loop).__name__} ({loop.dt} s)", period)
        self.dt = rates.control_dt
        self._every = tuple(rates.every(k) for k in ("outer", "attitude", "arm"))  # base periods per call
        n = cfg.uam.n_joints
        self.n_joints = n
        self._d_omega = _BackwardDifference(3)
        self._d_dq = _BackwardDifference(n)
        self.reset()

    def reset(self) -> None:
        """Reset every loop, the estimators and the held commands (hover thrust, zero torques)."""
        self.outer.reset()
        self.attitude.reset()
        self.arm.reset()
        self._d_omega.reset()
        self._d_dq.reset()
        uam = self.cfg.uam
        self._f_z = uam.m_total * uam.gravity
        self._u_star = np.array([0.0, 0.0, uam.m_uav * uam.gravity])
        z3 = np.zeros(3)
        self._target = AttitudeTarget(euler=z3, omega=z3, domega=z3)
        self._tau = np.zeros(3)
        self._tau_arm = np.zeros(self.n_joints)

    def reaction_rows(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        ddq: np.ndarray,
        omega: np.ndarray,
        domega: np.ndarray,
        f_z: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The reaction wrench on the UAV estimated by recursive Newton-Euler, for a block of recorded
        samples (the arguments of ``UAMModel.reaction_wrench_rows``): the measured state with the
        cascade's signals and thrust of each sample.

        A record's ``reaction.*`` signals come from here, a block of samples at a time, rather than from
        each call: the estimate is recorded, never used by the loops. A model with only the
        single-sample ``reaction_wrench`` is evaluated one sample at a time.

        Parameters
        ----------
        q : numpy.ndarray
            (rows, n_l) measured joint angles, rad.
        dq : numpy.ndarray
            (rows, n_l) measured joint rates, rad/s.
        ddq : numpy.ndarray
            (rows, n_l) the signals' q̈ (:attr:`CascadeInfo.signals`), rad/s².
        omega : numpy.ndarray
            (rows, 3) measured body rates, rad/s.
        domega : numpy.ndarray
            (rows, 3) the signals' ω̇, rad/s².
        f_z : numpy.ndarray
            (rows,) the thrust of each call, N.

        Returns
        -------
        force : numpy.ndarray
            (rows, 3) reaction force, body frame, N.
        torque : numpy.ndarray
            (rows, 3) reaction torque, body frame, N·m.
        """
        rows_of = getattr(self.model, "reaction_wrench_rows", None)
        if rows_of is not None:
            return rows_of(q, dq, ddq, omega, domega, f_z)
        z3 = np.zeros(3)
        force, torque = np.empty((len(f_z), 3)), np.empty((len(f_z), 3))
        for i in range(len(f_z)):
            s = State(pos=z3, vel=z3, euler=z3, omega=omega[i], q=q[i], dq=dq[i])
            force[i], torque[i] = self.model.reaction_wrench(s, ddq[i], domega[i], float(f_z[i]))
        return force, torque

    def __call__(
        self, t: float, measurement: State, ref: Reference, preview: ReferencePreview | None = None
    ) -> tuple[Inputs, CascadeInfo]:
        """One base control period of Algorithm 1.

        Parameters
        ----------
        t : float
            Time, s (a whole multiple of :attr:`dt`).
        measurement : State
            The measured state.
        ref : Reference
            The reference at t.
        preview : ReferencePreview, optional
            The reference over the outer loop's horizon (the scenario's reference object).

        Returns
        -------
        inputs : Inputs
            The command to hold over the next base period.
        info : CascadeInfo
            What each loop did.
        """
        t0 = time.perf_counter()
        k = round(t / self.dt)
        s = measurement
        domega = self._d_omega.update(t, s.omega)
        ddq = self._d_dq.update(t, s.dq)
        outer_info = att_info = arm_info = None
        every_outer, every_attitude, every_arm = self._every
        if k % every_outer == 0:
            cmd, outer_info = self.outer(t, s, ref, domega=domega, ddq=ddq, preview=preview)
            self._f_z, self._u_star, self._target = cmd.f_z, cmd.u_star, cmd.target
        sig = filled(CouplingSignals, f_z=self._f_z, domega=domega, ddq=ddq, ddq_ref=ref.ddq)
        if k % every_attitude == 0:
            self._tau, att_info = self.attitude(t, s, self._target, sig)
        if k % every_arm == 0:
            self._tau_arm, arm_info = self.arm(t, s, ref, sig)
            if att_info is not None and self.settle is not None:
                self._tau = self.settle(s, sig)
        # The loops hand out a new array with each torque they compute: the inputs can hold them.
        inputs = Inputs.owned(self._f_z, self._tau, self._tau_arm)
        info = filled(
            CascadeInfo,
            outer=outer_info,
            attitude=att_info,
            arm=arm_info,
            f_z=self._f_z,
            u_star=self._u_star,
            target=self._target,
            signals=sig,
            step_time_s=time.perf_counter() - t0,
        )
        return inputs, info
