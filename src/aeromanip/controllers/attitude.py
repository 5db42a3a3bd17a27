"""Tube-based LPV-MPC of the UAV's rotational dynamics, eqs. (22)-(38).

State x_η = ω = (p, q, r), input u_η = τ + τ̄ (eq. 22), model (24)-(25) built from the decomposed
reaction (10) at the measured scheduling signals. The parameters θ = [vec P1, vec P2] (18) depend on
ρ = (ω, q, q̇) (DESIGN.md §4: M_l depends on q̇ too); τ̄ depends on q̈ and f_z as well and is taken at the
measured values, held over the horizon, as part of the input coordinates.

Rotor lag (``controller.actuator_lag``, not in the paper): the rotors' first-order lag of time constant
T_m makes the torque a state. With z = τ_a + τ̄ (the actual torque in the input coordinates) and the
command held over dt, exactly (:class:`ActuatorLag`)::

    ω⁺ = (I + dt P1) ω + dt P2 (c z + (1 − c) u),    z⁺ = a z + (1 − a) u,

a = exp(−dt/T_m), c = (T_m/dt)(1 − a) (the share of the period's mean torque that the torque already
acting carries). The state is then x_η = (ω, z) (6) and P2 enters twice (θ = [vec P1, vec P2, vec P2]).
τ_a is not measured: the loop runs the same lag on the torques the rotors were given, its commands
through the plant's allocation (:class:`~aeromanip.plant.allocation.Allocator`, deterministic in the
command): when roll, pitch and yaw are demanded together the rotors saturate and the allocation gives
up yaw torque, by up to 0.68 N·m on ``paper-s2`` against 0.69 N·m of authority.

Nominal parameters θ̃(i|k): i = 0 at the measurement; i >= 1 along the previous step's nominal ω̃ with the
arm signals held (only the ω-dependent part of P1 changes, so this costs no model evaluation).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.base import AttitudeTarget, CouplingSignals, LoopInfo
from aeromanip.controllers.design_cache import cached_design, design_key
from aeromanip.controllers.tube import TubeDesign, TubeLPVMPC, design_tube, rate_bound
from aeromanip.modelling import AttitudeParts, ReactionTerms, UAMModel, attitude_parts
from aeromanip.modelling.lpv_kernel import AttitudeHorizon
from aeromanip.params import Config, RotorParams, TubeDesignParams, TubeMPCParams
from aeromanip.plant.allocation import Allocator
from aeromanip.sets import EntryMap, ZonotopeHull
from aeromanip.types import State

__all__ = [
    "ActuatorLag",
    "AttitudeTubeMPC",
    "attitude_design",
    "attitude_structure",
    "attitude_weights",
    "attitude_lag",
    "torque_limits",
    "attitude_entry_map",
    "RateMonitor",
    "OffsetMonitor",
]


def torque_limits(rotors: RotorParams, thrust: float, fraction: float = 0.8) -> np.ndarray:
    """Body torque the rotor layout can add at collective ``thrust`` (N), per axis, N·m.

    Each rotor may move by δ = min(T_hover − T_min, T_max − T_hover) around the even share T_hover
    without changing the collective thrust's feasibility; roll/pitch gain Σ|y_i|·δ, Σ|x_i|·δ and yaw
    k_m·count·δ. ``fraction`` keeps headroom for thrust changes within a control period.
    """
    share = thrust / rotors.count
    delta = max(0.0, min(share - rotors.thrust_min, rotors.thrust_max - share))
    pos = rotors.positions
    return (
        fraction
        * delta
        * np.array([np.abs(pos[:, 1]).sum(), np.abs(pos[:, 0]).sum(), rotors.yaw_coefficient * rotors.count])
    )


@dataclass(frozen=True)
class ActuatorLag:
    """A first-order lag over one period of a held command, exactly.

    With τ_a the actual and τ_c the commanded torque, after dt: τ_a⁺ = a τ_a + (1 − a) τ_c, and the mean
    over the period is c τ_a + (1 − c) τ_c.

    Attributes
    ----------
    a : exp(−dt/T), the share of τ_a left after one period.
    c : (T/dt)(1 − a), the share of the period's mean carried by τ_a.
    """

    a: float
    c: float

    @classmethod
    def of(cls, time_constant: float, dt: float) -> ActuatorLag | None:
        """The lag of time constant ``time_constant`` (s) over ``dt`` (s); None for no lag (0)."""
        if time_constant <= 0.0:
            return None
        a = math.exp(-dt / time_constant)
        return cls(a=a, c=time_constant / dt * (1.0 - a))

    def theta(self, theta: np.ndarray) -> np.ndarray:
        """[vec P1, vec P2] -> [vec P1, vec P2, vec P2] (the parameters of :func:`attitude_entry_map`)."""
        return np.concatenate([theta, theta[..., 9:]], axis=-1)


def attitude_lag(cfg: Config, enabled: bool | None = None) -> ActuatorLag | None:
    """The rotor lag an attitude MPC models, None for none; ``enabled`` None: ``controller.actuator_lag``.

    None as well for a plant without rotors (``sim.mode = "wrench"``: the torque is applied exactly).
    """
    if not (cfg.controller.actuator_lag if enabled is None else enabled) or cfg.sim.mode == "wrench":
        return None
    return ActuatorLag.of(cfg.uam.uav.rotors.time_constant, float(cfg.controller.attitude.dt))


def attitude_entry_map(dt: float, lag: ActuatorLag | None = None) -> EntryMap:
    """A = I + dt·P1, B = dt·P2: θ_1..9 scale A's entries, θ_10..18 B's, each by dt (eq. 24).

    With ``lag``: the model of the module docstring; θ_10..18 scale A's (ω, z) block by dt·c and
    θ_19..27 B's ω rows by dt·(1 − c).
    """
    entries = [("A", r, c, dt) for r in range(3) for c in range(3)]
    if lag is None:
        entries += [("B", r, c, dt) for r in range(3) for c in range(3)]
        return EntryMap.from_entries(entries, 3, 3)
    entries += [("A", r, 3 + c, dt * lag.c) for r in range(3) for c in range(3)]
    entries += [("B", r, c, dt * (1.0 - lag.c)) for r in range(3) for c in range(3)]
    return EntryMap.from_entries(entries, 6, 3)


def attitude_structure(dt: float, lag: ActuatorLag | None) -> tuple[EntryMap, np.ndarray, np.ndarray]:
    """The entry map and the parameter-free parts A0, B0 of the attitude model (with or without lag)."""
    emap = attitude_entry_map(dt, lag)
    if lag is None:
        return emap, np.eye(3), np.zeros((3, 3))
    A0 = np.diag(np.r_[np.ones(3), np.full(3, lag.a)])
    B0 = np.vstack([np.zeros((3, 3)), (1.0 - lag.a) * np.eye(3)])
    return emap, A0, B0


def attitude_weights(c: TubeMPCParams, lag: ActuatorLag | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Q, R, P (Table II) in the model's state: the actual torque z is not weighted (its cost is R's)."""
    Q, R, P = np.diag(c.Q), np.diag(c.R), np.diag(c.P)
    if lag is None:
        return Q, R, P
    z3 = np.zeros((3, 3))
    return np.block([[Q, z3], [z3, z3]]), R, np.block([[P, z3], [z3, z3]])


class _AttitudeParameters:
    """θ(ρ) = [vec P1, vec P2] of eq. (25) for one model (:func:`aeromanip.modelling.attitude_parts`)."""

    def __init__(self, model: UAMModel):
        self.model = model

    def parts(self, r: ReactionTerms) -> AttitudeParts:
        m = self.model
        return attitude_parts(r, m.uam.uav.inertia, m.uav_M_c, m.uav_M_s)

    def theta(self, s: State, ddq: np.ndarray, domega: np.ndarray, f_z: float) -> np.ndarray:
        parts = self.parts(self.model.reaction(s, ddq, domega, f_z))
        return np.concatenate([parts.P1(s.omega).ravel(), parts.P2.ravel()])


def envelope_state(rng: np.random.Generator, n: int, env: TubeDesignParams, corner: bool = False) -> State:
    """A state with ω, q, q̇ drawn uniformly from the design envelope (in that order), the rest zero;
    ``corner``: each of them at ± its bound (random signs), a corner of the envelope."""
    z = np.zeros(3)

    def draw(bound: float, size: int) -> np.ndarray:
        return bound * rng.choice((-1.0, 1.0), size) if corner else rng.uniform(-bound, bound, size)

    return State(pos=z, vel=z, euler=z, omega=draw(env.omega, 3), q=draw(env.q, n), dq=draw(env.dq, n))


def attitude_design(
    cfg: Config, model: UAMModel, *, rigid: bool = False, lag: ActuatorLag | None = None
) -> TubeDesign:
    """Offline design of the attitude tube LPV-MPC (cached on disk).

    ``rigid=True`` designs for the rigid-UAV model of the ERTF baseline (the arm's reaction terms left
    out of the model: θ from the UAV inertia and gyroscopic terms only). ``lag``: the rotor lag the
    model carries as a state (:func:`attitude_lag`), None for none.
    """
    key = design_key("attitude", cfg, model, rigid=rigid, lag=None if lag is None else [lag.a, lag.c])
    return cached_design(key, lambda: _attitude_design(cfg, model, rigid, lag))


def _attitude_design(cfg: Config, model: UAMModel, rigid: bool, lag: ActuatorLag | None) -> TubeDesign:
    c, env = cfg.controller.attitude, cfg.controller.tube
    n = model.n
    uam = model.uam
    params = _AttitudeParameters(model)
    rng = np.random.default_rng(20240531)
    f_hover = uam.m_total * uam.gravity
    zero_n, zero3 = np.zeros(n), np.zeros(3)

    def theta_of(s: State) -> np.ndarray:
        if not rigid:
            return params.theta(s, zero_n, zero3, f_hover)
        parts = params.parts(_RIGID)  # the rigid UAV: θ depends on ω alone
        return np.concatenate([parts.P1(s.omega).ravel(), parts.P2.ravel()])

    states = [envelope_state(rng, n, env) for _ in range(env.samples)]
    thetas = np.array([theta_of(s) for s in states])
    # K Schur and (49) at further samples, every other one at a corner of the envelope (where the least stable
    # closed loops are, and where uniform samples in this many dimensions seldom go).
    rng_check = np.random.default_rng(20240532)
    thetas_check = np.array(
        [theta_of(envelope_state(rng_check, n, env, corner=k % 2 == 1)) for k in range(env.check_samples)]
    )
    nominal = theta_of(State.hover(n))
    # Rate bounds: |Δθ| <= Σ_k |∂θ/∂ρ_k| Δρ̄_k over samples, ρ = (ω, q, q̇), times the margin.
    rates = (
        np.concatenate([np.full(3, env.rate_omega), np.full(n, env.rate_q), np.full(n, env.rate_dq)]) * c.dt
    )
    steps = np.full(rates.shape, 1e-6)
    rate = np.zeros(18)
    for s in states[: max(20, env.samples // 8)]:

        def theta_at(rho: np.ndarray, s: State = s) -> np.ndarray:
            return theta_of(s.replace(omega=rho[:3], q=rho[3 : 3 + n], dq=rho[3 + n :]))

        rho = np.concatenate([s.omega, s.q, s.dq])
        rate = np.maximum(rate, rate_bound(theta_at, rho, steps, rates))
    rate *= env.margin
    tau_max = torque_limits(uam.uav.rotors, f_hover)
    # Inputs in W: u = τ + τ̄; τ̄ over the envelope (arm weight offset and inertial terms at rest).
    tau_bar = np.array([np.abs(model.reaction_tau_bar(s, zero_n, f_hover)) for s in states[:50]]).max(axis=0)
    x_env = np.full(3, env.omega)
    u_env = tau_max + (0.0 if rigid else tau_bar)
    # τ̄ is affine in q̈: its error from the q̈ estimate is (∂τ̄/∂q̈) δq̈, a torque error acting at once (not
    # through the rotors' lag), like an input error B δτ̄ in the model without lag: the zonotope
    # B (∂τ̄/∂q̈) [−δq̈, δq̈]^n at each of 50 envelope samples (its box |B ∂τ̄/∂q̈| δq̈ enters every W(i|k)).
    offset = np.zeros((1, 3, n))
    if not rigid:
        gens = []
        for s in states[:50]:
            base = model.reaction(s, zero_n, zero3, f_hover)
            J = np.column_stack(
                [model.reaction_tau_bar(s, np.eye(n)[j], f_hover) - base.tau_bar for j in range(n)]
            )
            gens.append(c.dt * params.parts(base).P2 @ J * env.ddq_error)
        offset = np.array(gens)
    emap, A0, B0 = attitude_structure(c.dt, lag)
    Q, R, P = attitude_weights(c, lag)
    if lag is not None:
        thetas, nominal, rate = lag.theta(thetas), lag.theta(nominal), lag.theta(rate)
        thetas_check = lag.theta(thetas_check)
        x_env = np.r_[x_env, u_env]
        offset = np.concatenate([offset, np.zeros_like(offset)], axis=1)  # no error on the lag state
    return design_tube(
        emap,
        A0,
        B0,
        thetas,
        nominal,
        rate,
        Q,
        R,
        P,
        tau_max,
        x_env,
        u_env,
        env.input_fraction,
        offset=ZonotopeHull(offset),
        R_ancillary=c.ancillary_R_scale * R,
        check_samples=thetas_check,
    )


# The rigid UAV of the ERTF baseline: no arm terms in the model.
_Z3 = np.zeros((3, 3))
_RIGID = ReactionTerms(
    M_d=_Z3, M_c=_Z3, M_s=_Z3, M_l=_Z3, tau_bar=np.zeros(3), M_f=np.zeros(3), f_bar=np.zeros(3)
)


class RateMonitor:
    """Counts steps whose measured parameter change left the assumed bounds |Δθ| <= Δθ̄."""

    def __init__(self, bound: np.ndarray):
        self.bound = bound
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self.exceeded = 0
        self.steps = 0

    def __call__(self, theta: np.ndarray) -> bool:
        out = False
        if self._prev is not None:
            self.steps += 1
            out = bool((np.abs(theta - self._prev) > self.bound).any())
            self.exceeded += out
        self._prev = theta
        return out


class OffsetMonitor:
    """Counts periods whose actual mean acceleration was off the one the input offset assumed by more than
    ``bound``: the error bound of W's offset term (``ddq_error``, ``domega_error``), rad/s².

    :meth:`assume` records the acceleration this period's offset is evaluated at (again if it is
    re-evaluated, as the settle step does); calling the monitor with the next period's measured velocity
    checks the period that just ended against the velocities' difference over ``dt``.
    """

    def __init__(self, bound: float, dt: float):
        self.bound, self.dt = bound, dt
        # Buffers of the assumed acceleration, the last velocity and their check, made at the first use
        # (their size is the caller's) and reused after.
        self._assumed: np.ndarray | None = None
        self._velocity: np.ndarray | None = None
        self._work: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        self._has_assumed = self._has_velocity = False
        self.exceeded = 0
        self.steps = 0

    def assume(self, acceleration: np.ndarray) -> None:
        if self._assumed is None:
            self._assumed = np.array(acceleration, dtype=float)
        else:
            np.copyto(self._assumed, acceleration)
        self._has_assumed = True

    def __call__(self, velocity: np.ndarray) -> bool:
        out = False
        if self._has_assumed and self._has_velocity:
            self.steps += 1
            d = self._work  # |(v − v_prev)/dt − assumed|
            np.subtract(velocity, self._velocity, out=d)
            d /= self.dt
            d -= self._assumed
            np.abs(d, out=d)
            out = bool(d.max() > self.bound)
            self.exceeded += out
        if self._velocity is None:
            self._velocity = np.array(velocity, dtype=float)
            self._work = np.empty_like(self._velocity)
        else:
            np.copyto(self._velocity, velocity)
        self._has_velocity, self._has_assumed = True, False
        return out


@dataclass(frozen=True)
class TubeSample:
    """The tube's cross-section for the current sample, predicted one step earlier.

    nominal, lo, hi : (n,) x̃(1|k−1) and the interval hull of x̃(1|k−1) ⊕ R(1|k−1).
    inside : the measured state lies in [lo, hi].
    """

    nominal: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    inside: bool


def tube_sample(prev, x: np.ndarray, tol: float = 1e-9) -> TubeSample | None:
    """Containment of ``x`` in the previous step's one-step tube (None before the first step).

    ``x`` may be the leading part of the MPC's state (the measured ω of the lag-augmented attitude state).
    """
    if prev is None:
        return None
    n = x.shape[0]
    lo, hi = prev.tube_lo[1, :n], prev.tube_hi[1, :n]
    return TubeSample(prev.nominal_x[1, :n], lo, hi, bool((x >= lo - tol).all() and (x <= hi + tol).all()))


class AttitudeTubeMPC:
    """Attitude loop of the cascade (``AttitudeLoop``): tube LPV-MPC of eqs. (22)-(38).

    Parameters
    ----------
    cfg : configuration (``controller.attitude``, ``controller.tube``, ``controller.actuator_lag``).
    model : the UAM model whose reaction decomposition schedules the LPV model.
    tube : False gives the nominal LPV-MPC (ablation ``lpv-mpc-notube``).
    actuator_lag : model the rotor lag (module docstring); None: ``controller.actuator_lag``.
    ddq_source : (attribute) where q̈ for τ̄ comes from; None: the cascade's backward difference of the
        measured q̇ (see :mod:`aeromanip.controllers.lpv_mpc` for the choice of ``lpv-mpc``).
    rigid : the ERTF baseline's attitude MPC (DESIGN.md §5): the rigid-UAV model, and the arm's reaction
        torque estimated by recursive Newton-Euler from the measured signals, held over the horizon as a
        measured disturbance (u = τ + τ_rea). Use with ``tube=False``.
    """

    def __init__(
        self,
        cfg: Config,
        model: UAMModel,
        *,
        tube: bool = True,
        rigid: bool = False,
        actuator_lag: bool | None = None,
    ):
        c = cfg.controller.attitude
        self.dt, self.model, self.rigid = float(c.dt), model, rigid
        self.lag = attitude_lag(cfg, actuator_lag)
        t0 = time.perf_counter()
        self.design = attitude_design(cfg, model, rigid=rigid, lag=self.lag)
        self.design_time_s = time.perf_counter() - t0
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
        self.mpc = TubeLPVMPC(self.design, c.horizon, Q, R, x_max, tube=tube, input_rows=rows)
        self.tau_max = torque_limits(uam.uav.rotors, uam.m_total * uam.gravity)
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
        self.offsets = None if rigid else OffsetMonitor(cfg.controller.tube.ddq_error, self.dt)
        self._settle_gain = 1.0 if self.lag is None else 1.0 / (1.0 - self.lag.c)
        self._f_z_hover = uam.m_total * uam.gravity
        self._omegas = np.zeros((N, 3))  # scheduling rates along the horizon, ω̃(i)
        n_x = self.design.A0.shape[0]
        self._x, self._x_ref = np.zeros(n_x), np.zeros(n_x)
        self.ddq_source: Callable[[], np.ndarray] | None = None
        self.reset()

    def reset(self) -> None:
        self.mpc.reset()
        self.monitor.reset()
        if self.offsets is not None:
            self.offsets.reset()
        self._prev_step = None
        self._tau_act = np.zeros(3)  # the rotors' torque by the lag model of the allocated commands, N·m
        self._tau = np.zeros(3)  # the torque commanded last, N·m
        self._f_z = self._f_z_hover  # the thrust commanded with it, N
        self._offset = np.zeros(3)  # the τ̄ of the last step's input coordinates, N·m

    def planned_domega(self) -> np.ndarray:
        """ω̇ over the coming period from the latest nominal plan, (ω̃(1|k) − ω̃(0|k))/dt, rad/s² (0 before)."""
        st = self._prev_step
        return np.zeros(3) if st is None else (st.nominal_x[1, :3] - st.nominal_x[0, :3]) / self.dt

    def __call__(
        self, t: float, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        t0 = time.perf_counter()
        if self.rigid:
            r = _RIGID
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
        if self.lag is not None:  # the torque commanded last has acted for one period (0 at the start)
            a = self.lag.a
            given = self._tau - self._allocator.allocate(self._f_z, self._tau)[1].wrench_error[1:]
            self._tau_act = a * self._tau_act + (1.0 - a) * given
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
        self._prev_step = step
        self._tau = tau = step.u - offset
        self._offset = offset
        info = LoopInfo(
            solve_time_s=time.perf_counter() - t0,
            status=step.status,
            fallback=step.status.startswith("fallback"),
            extra={
                "tube": step,
                "tube_now": sample,
                "rate_exceeded": rate_exceeded,
                "lpv_time_s": t_lpv,
                "input_offset": offset,
                **({} if self.rigid else {"offset_exceeded": offset_exceeded}),
            },
        )
        return tau, info

    def settle(self, state: State, sig: CouplingSignals, ddq: np.ndarray) -> np.ndarray:
        """This period's torque with τ̄ at the arm's plan for the period, made after this loop ran.

        The QP used the q̈ of :attr:`ddq_source` (the arm's plan of one step earlier); the arm has since
        planned this period. The torque that gives the planned mean input u(0) under the new τ̄ is
        τ = u(0) − τ̄_old − (τ̄_new − τ̄_old)/(1 − c): τ̄ acts at once, the command through the lag (c = 0
        without it). Clipped to the actuator box. Returns the torque to apply, N·m (3,).
        """
        if self.rigid or self._prev_step is None:
            return self._tau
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
