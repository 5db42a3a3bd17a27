"""Receding-horizon whole-body NMPC of the UAM: Box-FDDP on Crocoddyl over the full coupled dynamics.

Each solve (every ``period``):

1. the shooting problem's initial state is the measured state; each node's state reference is the
   scenario's reference at ``t + k·node_dt`` (position, velocity, level attitude at the reference yaw,
   zero body rates, joint angles and rates);
2. the guess is the previous solution shifted by one node (its last node repeated), the first state
   replaced by the measurement; after :meth:`reset`, hover at the measured state, and that first solve
   iterates to tolerance (a real-time iteration scheme starts from a converged plan);
3. Box-FDDP runs ``iterations`` iterations (``nmpc``) or until converged (``nmpc-converged``), the rotor
   thrusts and joint torques kept inside the actuator box by the solver; quadratic barriers keep the joint
   angles and rates inside the UAM's limits and roll and pitch within ``controller.translation.tilt_max``
   (the bound the cascades' LMPC puts on the tilt of its force), weighted ``w_limits``;
4. the first control of the plan, ``u = [T_1..T_N, tau_arm]``, is commanded as rotor thrusts and joint
   torques (the thrusts through the rotor lag, below), its joint torques first passed through the joint-rate
   bound
   (:class:`~aeromanip.controllers.nmpc.rate_limit.JointRateLimit`: the rates predicted at the end of the
   hold stay within ``dq_max`` less ``controller.arm_rate_margin``, the arm MPCs' rate box). A solve that
   fails (non-finite result, a solver exception, or the regularisation at its maximum) falls back to the
   previous plan's next control (status ``fallback_shifted``), counted.

The line search of ``nmpc`` tries ``line_search_steps`` step lengths (1, 1/2, ..., halving);
``nmpc-converged`` keeps Crocoddyl's ten.

Statuses: ``converged`` (stopping criterion below the tolerance), ``budget`` (the iteration budget was
spent first), ``rejected`` (the line search accepted no step length: the plan is the warm start, the
previous plan shifted, and its first control is applied; the solve itself did not fail),
``fallback_shifted``.

Rotor lag (``controller.actuator_lag``, as for the cascades): the rotors follow their commands through a
first-order lag, and the acting thrust is not measured, so the controller runs the lag on its own commands
(:class:`~aeromanip.controllers.actuators.ActuatorLag`, from hover at reset, as the plant starts). The plan's
thrusts are then the means over each period: the first node's box is what a held command can give from the
acting thrust a, ``c a + (1 − c) [T_min, T_max]`` (exact), and the command sent is the one whose mean is the
plan's, ``(T − c a) / (1 − c)``. The later nodes keep the box ``[T_min, T_max]``, which contains every mean a
command can give: the lag's dynamics are exact over the first period and relaxed beyond it. Without the lag
(``controller.actuator_lag = false`` or ``sim.mode = "wrench"``) the plan's thrusts are commanded as they are.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from aeromanip.controllers.actuators import actuator_limits, rotor_lag
from aeromanip.controllers.cascade import loop_rates
from aeromanip.controllers.contracts import LoopInfo, Reference
from aeromanip.controllers.nmpc.model import WholeBodyModel, crocoddyl, hover_controls, state_to_x
from aeromanip.controllers.nmpc.params import NMPCParams
from aeromanip.controllers.nmpc.rate_limit import JointRateLimit
from aeromanip.params import Config, ConfigError
from aeromanip.plant.allocation import allocation_matrix
from aeromanip.plant.plant import RotorCommand
from aeromanip.scenarios import ScenarioReference
from aeromanip.types import State

__all__ = ["WholeBodyNMPC", "WholeBodyInfo", "make_nmpc", "STATUSES"]

#: Every status a step can end with.
STATUSES = ("converged", "budget", "rejected", "fallback_shifted")

_BIG = 1e10  # "no bound" in Crocoddyl's activation bounds


def _scenario_horizon(ref: ScenarioReference, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A scenario's position (k, 3) m, velocity (k, 3) m/s and joint angles (k, n) rad at ``times`` (k,),
    vectorised over the horizon (the formulas of :class:`~aeromanip.scenarios.ScenarioReference`)."""
    t = times[:, None]
    arg = ref.w * t + ref.phi
    pos = ref.c + ref.A * np.sin(arg) + ref.v * np.maximum(0.0, t - ref.t0)
    vel = ref.A * ref.w * np.cos(arg) + np.where(t >= ref.t0, ref.v, 0.0)
    phase = np.remainder((times - ref.q_start) / ref.q_period, 1.0)
    wave = np.where(times < ref.q_start, 0.0, np.where(phase < 0.5, 1.0, -1.0))
    return pos, vel, wave[:, None] * (ref.q_amp * ref.signs)


@dataclass(frozen=True)
class WholeBodyInfo:
    """What one NMPC call did (the runner's view of a controller step).

    The fields from ``outer`` on are those of a cascade's step that this controller does not have; they
    are always None.

    Attributes
    ----------
    whole_body : LoopInfo or None
        The solve's :class:`~aeromanip.controllers.contracts.LoopInfo` when it solved in this call, else
        None (held); ``details``: ``iterations``, ``cost``, ``stop`` (Crocoddyl's stopping criterion).
    thrusts : numpy.ndarray
        (N_rotors,) commanded rotor thrusts, N.
    tau_arm : numpy.ndarray
        (n,) commanded joint torques, N·m.
    wrench : numpy.ndarray
        (4,) the body wrench ``[f_z, tau]`` the thrusts produce, N and N·m.
    step_time_s : float
        Wall time of the whole call, s.
    outer : None
        Always None: this controller has no outer loop.
    attitude : None
        Always None: this controller has no attitude loop.
    arm : None
        Always None: this controller has no arm loop.
    target : None
        Always None: this controller has no attitude target.
    u_star : None
        Always None: this controller has no LMPC force.
    signals : None
        Always None: this controller has no cascade coupling signals.
    """

    whole_body: LoopInfo | None
    thrusts: np.ndarray
    tau_arm: np.ndarray
    wrench: np.ndarray
    step_time_s: float
    outer: None = None
    attitude: None = None
    arm: None = None
    target: None = None
    u_star: None = None
    signals: None = None


class WholeBodyNMPC:
    """Whole-body NMPC (module docstring) with the runner's controller contract.

    Parameters
    ----------
    cfg : Config
        Configuration: the UAM, ``[controller.nmpc]``, the physics step and the cascades' base period.
    params : NMPCParams or None, optional
        NMPC settings; None: parsed from ``cfg.controller.nmpc``.
    converged : bool, default False
        Iterate to tolerance (``max_iterations``) instead of the fixed budget ``iterations``.
    name : str, default "nmpc"
        The registered name (for records).

    Raises
    ------
    ConfigError
        A wrong ``[controller.nmpc]`` field, or a period that is not a whole multiple of the base control
        period.
    ImportError
        ``crocoddyl`` or ``pin`` is not installed.
    """

    def __init__(
        self, cfg: Config, params: NMPCParams | None = None, *, converged: bool = False, name: str = "nmpc"
    ):
        n = cfg.uam.n_joints
        self.params = p = (
            params if params is not None else NMPCParams.from_dict(cfg.controller.nmpc, "controller.nmpc", n)
        )
        self.cfg = cfg
        self.name = name
        # Its inputs are the rotor thrusts (within their limits) and the joint torques: the limits and the
        # boxes they imply are the ones every controller records (actuator_limits).
        self.limits = replace(actuator_limits(cfg), inputs="rotor thrusts")
        self.converged_mode = converged
        self.dt = loop_rates(cfg).control_dt  # the runner's base period
        every = round(p.period / self.dt)
        if every < 1 or abs(every * self.dt - p.period) > 1e-9:
            raise ConfigError(
                "controller.nmpc.period", f"a whole multiple of the base control period {self.dt} s", p.period
            )
        self._every = every
        self.model = m = WholeBodyModel(cfg.uam)
        self.n_joints, self.n_rotors, self.nu = n, m.n_rotors, m.nu
        self._A = allocation_matrix(cfg.uam.uav.rotors)
        self._u_hover = hover_controls(cfg.uam)
        self._lo, self._hi = np.array(m.bounds.lower), np.array(m.bounds.upper)
        # The rotors' lag over a held period (controller.actuator_lag, as the cascades): the plan's thrusts
        # are the period means, and the command that gives that mean is sent (module docstring).
        self.lag = lag = rotor_lag(cfg, p.period)
        if lag is not None:  # the parts of the first node's box that the acting thrust does not move
            nr = m.n_rotors
            self._first_lo, self._first_hi = self._lo.copy(), self._hi.copy()
            self._held_lo = (1.0 - lag.c) * self._lo[:nr]
            self._held_hi = (1.0 - lag.c) * self._hi[:nr]
        self._build_problem()
        self._first = self.problem.runningModels[0]  # the node whose thrust box follows the acting thrust
        links = cfg.uam.arm.links
        self.rate_limit = JointRateLimit(
            m,
            np.array([lk.dq_max for lk in links]) - cfg.controller.arm_rate_margin,
            np.asarray(cfg.uam.arm.torque_limits, dtype=float),
            p.period,
        )
        self.reset()

    # ------------------------------------------------------------------------------------------
    # Problem
    # ------------------------------------------------------------------------------------------
    def _state_weights(self, factor: float) -> np.ndarray:
        p = self.params
        return factor * np.concatenate([p.w_pos, p.w_rot, p.w_q, p.w_vel, p.w_omega, p.w_dq])

    def _node(self, terminal: bool):
        """One node: free forward dynamics with thruster actuation, state, control and limit costs."""
        m, p = self.model, self.params
        state, nu = m.state, self.nu
        costs = crocoddyl.CostModelSum(state, nu)
        x_ref = state.zero()
        w_state = self._state_weights(p.terminal_weight if terminal else 1.0)
        track = crocoddyl.ResidualModelState(state, x_ref, nu)
        costs.addCost(
            "state",
            crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelWeightedQuad(w_state), track),
            1.0,
        )
        # Joint angle and rate limits: a quadratic barrier on the state difference to the neutral state.
        n, nv = self.n_joints, state.nv
        lb, ub = np.full(state.ndx, -_BIG), np.full(state.ndx, _BIG)
        links = self.cfg.uam.arm.links
        lb[6 : 6 + n] = [lk.q_min for lk in links]
        ub[6 : 6 + n] = [lk.q_max for lk in links]
        lb[nv + 6 : nv + 6 + n] = [-lk.dq_max for lk in links]
        ub[nv + 6 : nv + 6 + n] = [lk.dq_max for lk in links]
        refs = [track]
        if p.w_limits > 0.0:
            barrier = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub))
            costs.addCost(
                "limits",
                crocoddyl.CostModelResidual(
                    state, barrier, crocoddyl.ResidualModelState(state, state.zero(), nu)
                ),
                p.w_limits,
            )
            # Tilt: the same bound the cascades' LMPC puts on its force (controller.translation.tilt_max), on
            # the roll and pitch of the attitude residual to the node's level reference.
            tilt = self.cfg.controller.translation.tilt_max
            lb_t, ub_t = np.full(state.ndx, -_BIG), np.full(state.ndx, _BIG)
            lb_t[3:5], ub_t[3:5] = -tilt, tilt
            tilt_res = crocoddyl.ResidualModelState(state, state.zero(), nu)
            costs.addCost(
                "tilt",
                crocoddyl.CostModelResidual(
                    state,
                    crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb_t, ub_t)),
                    tilt_res,
                ),
                p.w_limits,
            )
            refs.append(tilt_res)
        track_u = None
        if not terminal:
            w_u = np.concatenate([np.full(self.n_rotors, p.w_thrust), np.full(n, p.w_tau_arm)])
            track_u = crocoddyl.ResidualModelControl(state, self._u_hover.copy())
            costs.addCost(
                "control",
                crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelWeightedQuad(w_u), track_u),
                1.0,
            )
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, m.actuation, costs)
        dam.u_lb = self._lo.copy()
        dam.u_ub = self._hi.copy()
        if p.integrator == "rk4":
            iam = crocoddyl.IntegratedActionModelRK(
                dam, crocoddyl.RKType.four, 0.0 if terminal else p.node_dt
            )
        else:
            iam = crocoddyl.IntegratedActionModelEuler(dam, 0.0 if terminal else p.node_dt)
        return iam, refs

    def _build_problem(self) -> None:
        p = self.params
        nodes = [self._node(terminal=False) for _ in range(p.horizon)]
        terminal, terminal_track = self._node(terminal=True)
        self._tracks = [[*r] for _, r in nodes] + [terminal_track]  # per node, the residuals to the reference
        x0 = self.model.state.zero()
        self.problem = crocoddyl.ShootingProblem(x0, [iam for iam, _ in nodes], terminal)
        # One thread: the nodes are small, and OpenMP's threads wait on cores the plant and other runs share
        # (measured: median solve 0.8 ms with one thread, 1 to 8 ms with two on a loaded 2-core machine).
        self.problem.nthreads = 1
        self.solver = crocoddyl.SolverBoxFDDP(self.problem)
        self.solver.th_stop = p.tolerance
        if not self.converged_mode:
            # With one iteration a short step barely moves the plan, so a step length below 2^-(n-1) is as
            # good as a rejection; each one tried costs a rollout of the horizon (docs/nmpc.md, timing).
            self.solver.alphas = [0.5**i for i in range(p.line_search_steps)]
        self._maxiter = p.max_iterations if self.converged_mode else p.iterations
        self._node_times = np.arange(p.horizon + 1) * p.node_dt
        self._X = np.zeros((p.horizon + 1, self.model.state.nx))  # node references, rows of x

    @property
    def planned(self) -> np.ndarray:
        """The plan's first control ``[T_1..T_N, tau_arm]`` of the latest solve, after the joint-rate bound:
        the thrusts (N) are period means, which the commanded thrusts give through the rotor lag; (nu,)."""
        return self._u

    # ------------------------------------------------------------------------------------------
    # Controller contract
    # ------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the previous plan; the next call starts from hover at the measured state."""
        self._xs: list[np.ndarray] | None = None
        self._us: list[np.ndarray] | None = None
        self._k = 0
        self._u = self._u_hover.copy()
        self._cmd = self._u_hover.copy()
        # The acting thrusts the lag model starts from: hover, as the plant starts (and the cascades assume).
        self._acting = self._u_hover[: self.n_rotors].copy()
        self._fallbacks = 0

    def _references(self, t: float, ref: Reference, preview: Any) -> None:
        """Write each node's state reference (the scenario's reference at t + k·node_dt)."""
        nq = 7 + self.n_joints
        times = t + self._node_times
        X = self._X
        if isinstance(preview, ScenarioReference):
            pos, vel, X[:, 7:nq] = _scenario_horizon(preview, times)
            X[:, nq + 6 :] = 0.0
        elif preview is not None and hasattr(preview, "translational") and hasattr(preview, "joints"):
            tr = preview.translational(times)  # [x, ẋ, y, ẏ, z, ż]
            pos, vel = tr[:, 0::2], tr[:, 1::2]
            X[:, 7:nq] = [preview.joints(tk) for tk in times.tolist()]
            X[:, nq + 6 :] = 0.0
        else:  # no preview: the reference at t held over the horizon
            pos, vel = ref.pos, np.broadcast_to(ref.vel, (times.size, 3))
            X[:, 7:nq] = ref.q
            X[:, nq + 6 :] = ref.dq
        yaw = float(ref.yaw)
        cy, sy = math.cos(yaw), math.sin(yaw)
        X[:, 0:3] = pos
        X[:, 5], X[:, 6] = math.sin(0.5 * yaw), math.cos(0.5 * yaw)  # level at the yaw, quaternion xyzw
        X[:, nq] = cy * vel[:, 0] + sy * vel[:, 1]  # Rz(ψ)ᵀ ζ̇_r
        X[:, nq + 1] = -sy * vel[:, 0] + cy * vel[:, 1]
        X[:, nq + 2] = vel[:, 2]
        for residuals, x in zip(self._tracks, X):
            for residual in residuals:
                residual.reference = x

    def _solve(self, t: float, s: State, ref: Reference, preview: Any) -> LoopInfo:
        t0 = time.perf_counter()
        x0 = state_to_x(s)
        self._references(t, ref, preview)
        self.problem.x0 = x0
        N, nr = self.params.horizon, self.n_rotors
        lag, lo, hi = self.lag, self._lo, self._hi
        if lag is not None:
            # The mean thrust a held command can give from the acting thrust: c a + (1 − c) [T_min, T_max].
            lo, hi, carried = self._first_lo, self._first_hi, lag.c * self._acting
            np.add(carried, self._held_lo, out=lo[:nr])
            np.add(carried, self._held_hi, out=hi[:nr])
            self._first.u_lb, self._first.u_ub = lo, hi  # Crocoddyl copies them
        if self._xs is None:
            xs = [x0] * (N + 1)
            us = [self._u_hover] * N
        else:
            xs = [x0, *self._xs[2:], self._xs[-1]]
            us = [*self._us[1:], self._us[-1]]
        status, fallback, limited = "budget", False, False
        # After a reset the first solve has no previous plan to start from: it iterates to tolerance (as a
        # real-time iteration scheme is started from a converged solution), later ones spend the budget.
        maxiter = self.params.max_iterations if self._xs is None else self._maxiter
        try:
            converged = self.solver.solve(xs, us, maxiter, False)
            u0 = np.array(self.solver.us[0])
            ok = bool(np.isfinite(u0).all()) and math.isfinite(self.solver.cost)
            ok = ok and self.solver.preg < self.solver.reg_max
        except Exception:  # noqa: BLE001 - any solver failure falls back to the shifted plan
            converged, ok = False, False
        if ok:
            # One copy each (the solver's arrays alias its own storage, which the next solve overwrites).
            self._xs, self._us = np.array(self.solver.xs), np.array(self.solver.us)
            # Box-FDDP clamps the steps it takes; a warm start it keeps (no step length accepted) may still
            # leave the first node's box, which moves with the acting thrust.
            self._u = np.minimum(np.maximum(self._us[0], lo), hi)
            if converged:
                status = "converged"
            elif np.array_equal(self._us, us):  # no step length accepted: the warm start kept
                status = "rejected"
            else:
                status = "budget"
        else:
            fallback = True
            self._fallbacks += 1
            status = "fallback_shifted"
            if self._us is not None:
                self._us = np.vstack([self._us[1:], self._us[-1:]])
                self._xs = np.vstack([self._xs[1:], self._xs[-1:]])
                self._u = np.minimum(np.maximum(self._us[0], lo), hi)
            else:
                self._u = self._u_hover.copy()
        limit = self.rate_limit(x0, self._u)
        if limit.active:
            limited = True
            self._u = np.concatenate([self._u[:nr], limit.tau_arm])
        self._cmd = self._u.copy()
        if lag is not None:
            thrust = lag.command_for_mean(self._u[:nr], self._acting)
            self._cmd[:nr] = np.minimum(np.maximum(thrust, self._lo[:nr]), self._hi[:nr])
            self._acting = lag.step(self._acting, self._cmd[:nr])
        extra = {
            "rate_limited": limited,
            "iterations": int(self.solver.iter) if ok else 0,
            "cost": float(self.solver.cost) if ok else math.nan,
            "stop": float(self.solver.stop) if ok else math.nan,
        }
        return LoopInfo(
            solve_time_s=time.perf_counter() - t0, status=status, fallback=fallback, details=extra
        )

    def __call__(
        self, t: float, measurement: State, ref: Reference, preview: Any = None
    ) -> tuple[RotorCommand, WholeBodyInfo]:
        """One base control period: solve when due, else hold the last command.

        Parameters
        ----------
        t : float
            Time, s.
        measurement : State
            The measured state.
        ref : Reference
            The reference at ``t``.
        preview : object, optional
            The scenario's reference (``translational(times)`` and ``joints(t)``); None: ``ref`` is held over
            the horizon.

        Returns
        -------
        cmd : RotorCommand
            Rotor thrusts (N_rotors,) N and joint torques (n,) N·m to hold.
        info : WholeBodyInfo
            What the call did.
        """
        t0 = time.perf_counter()
        info = None
        if self._k % self._every == 0:
            info = self._solve(t, measurement, ref, preview)
        self._k += 1
        u = self._cmd
        thrusts, tau_arm = u[: self.n_rotors], u[self.n_rotors :]
        cmd = RotorCommand(thrusts=thrusts, tau_arm=tau_arm)
        return cmd, WholeBodyInfo(
            whole_body=info,
            thrusts=cmd.thrusts,
            tau_arm=cmd.tau_arm,
            wrench=self._A @ cmd.thrusts,
            step_time_s=time.perf_counter() - t0,
        )


def make_nmpc(cfg: Config, *, converged: bool = False, name: str = "nmpc") -> WholeBodyNMPC:
    """The registered ``nmpc`` (fixed iteration budget) or ``nmpc-converged`` (iterate to tolerance).

    Parameters
    ----------
    cfg : Config
        Configuration; the NMPC settings are parsed from ``cfg.controller.nmpc``.
    converged : bool, default False
        Iterate to tolerance (``nmpc-converged``) instead of the fixed budget (``nmpc``).
    name : str, default "nmpc"
        The registered name (for records).

    Returns
    -------
    WholeBodyNMPC
        The controller.
    """
    return WholeBodyNMPC(cfg, converged=converged, name=name)
