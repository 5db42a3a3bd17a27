"""Tube-based LPV-MPC of the UAV's rotational dynamics, eqs. (22)-(38).

State x_η = ω = (p, q, r), input u_η = τ + τ̄ (eq. 22), model (24)-(25) built from the decomposed
reaction (10) at the measured scheduling signals. The parameters θ = [vec P1, vec P2] (18) depend on
ρ = (ω, q, q̇) (DESIGN.md §4: M_l depends on q̇ too); τ̄ depends on q̈ and f_z as well and is taken at the
measured values, held over the horizon, as part of the input coordinates.

Nominal parameters θ̃(i|k): i = 0 at the measurement; i >= 1 along the previous step's nominal ω̃ with the
arm signals held (only the ω-dependent part of P1 changes, so this costs no model evaluation).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.base import AttitudeTarget, CouplingSignals, LoopInfo
from aeromanip.controllers.design_cache import cached_design, design_key
from aeromanip.controllers.tube import TubeDesign, TubeLPVMPC, design_tube, rate_bound
from aeromanip.modelling import AttitudeParts, ReactionTerms, UAMModel, attitude_parts
from aeromanip.modelling.lpv_kernel import AttitudeHorizon
from aeromanip.params import Config, RotorParams, TubeDesignParams
from aeromanip.sets import EntryMap
from aeromanip.types import State

__all__ = ["AttitudeTubeMPC", "attitude_design", "torque_limits", "attitude_entry_map", "RateMonitor"]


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


def attitude_entry_map(dt: float) -> EntryMap:
    """A = I + dt·P1, B = dt·P2: θ_1..9 scale A's entries, θ_10..18 B's, each by dt (eq. 24)."""
    entries = [("A", r, c, dt) for r in range(3) for c in range(3)]
    entries += [("B", r, c, dt) for r in range(3) for c in range(3)]
    return EntryMap.from_entries(entries, 3, 3)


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


def envelope_state(rng: np.random.Generator, n: int, env: TubeDesignParams) -> State:
    """A state with ω, q, q̇ drawn uniformly from the design envelope (in that order), the rest zero."""
    z = np.zeros(3)
    return State(
        pos=z,
        vel=z,
        euler=z,
        omega=rng.uniform(-env.omega, env.omega, 3),
        q=rng.uniform(-env.q, env.q, n),
        dq=rng.uniform(-env.dq, env.dq, n),
    )


def attitude_design(cfg: Config, model: UAMModel, *, rigid: bool = False) -> TubeDesign:
    """Offline design of the attitude tube LPV-MPC (cached on disk).

    ``rigid=True`` designs for the rigid-UAV model of the ERTF baseline (the arm's reaction terms left
    out of the model: θ from the UAV inertia and gyroscopic terms only).
    """
    key = design_key("attitude", cfg, model, rigid=rigid)
    return cached_design(key, lambda: _attitude_design(cfg, model, rigid))


def _attitude_design(cfg: Config, model: UAMModel, rigid: bool) -> TubeDesign:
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
    tau_bar = np.array([np.abs(model.reaction(s, zero_n, zero3, f_hover).tau_bar) for s in states[:50]]).max(
        axis=0
    )
    x_env = np.full(3, env.omega)
    u_env = tau_max + (0.0 if rigid else tau_bar)
    # τ̄ is affine in q̈: its error from the q̈ estimate is |∂τ̄/∂q̈| δq̈, entering like an input error B δτ̄.
    w_offset = np.zeros(3)
    if not rigid:
        for s in states[:50]:
            base = model.reaction(s, zero_n, zero3, f_hover)
            J = np.column_stack(
                [model.reaction(s, np.eye(n)[j], zero3, f_hover).tau_bar - base.tau_bar for j in range(n)]
            )
            B = c.dt * params.parts(base).P2
            w_offset = np.maximum(w_offset, np.abs(B) @ (np.abs(J) @ np.full(n, env.ddq_error)))
    return design_tube(
        attitude_entry_map(c.dt),
        np.eye(3),
        np.zeros((3, 3)),
        thetas,
        nominal,
        rate,
        np.diag(c.Q),
        np.diag(c.R),
        np.diag(c.P),
        np.asarray(c.state_max),
        tau_max,
        x_env,
        u_env,
        env.input_fraction,
        w_offset=w_offset,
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
    """Containment of ``x`` in the previous step's one-step tube (None before the first step)."""
    if prev is None:
        return None
    lo, hi = prev.tube_lo[1], prev.tube_hi[1]
    return TubeSample(prev.nominal_x[1], lo, hi, bool((x >= lo - tol).all() and (x <= hi + tol).all()))


class AttitudeTubeMPC:
    """Attitude loop of the cascade (``AttitudeLoop``): tube LPV-MPC of eqs. (22)-(38).

    Parameters
    ----------
    cfg : configuration (``controller.attitude``, ``controller.tube``).
    model : the UAM model whose reaction decomposition schedules the LPV model.
    tube : False gives the nominal LPV-MPC (ablation ``lpv-mpc-notube``).
    ddq_source : (attribute) where q̈ for τ̄ comes from; None: the cascade's backward difference of the
        measured q̇ (see :mod:`aeromanip.controllers.lpv_mpc` for the choice of ``lpv-mpc``).
    rigid : the ERTF baseline's attitude MPC (DESIGN.md §5): the rigid-UAV model, and the arm's reaction
        torque estimated by recursive Newton-Euler from the measured signals, held over the horizon as a
        measured disturbance (u = τ + τ_rea). Use with ``tube=False``.
    """

    def __init__(self, cfg: Config, model: UAMModel, *, tube: bool = True, rigid: bool = False):
        c = cfg.controller.attitude
        self.dt, self.model, self.rigid = float(c.dt), model, rigid
        t0 = time.perf_counter()
        self.design = attitude_design(cfg, model, rigid=rigid)
        self.design_time_s = time.perf_counter() - t0
        self.mpc = TubeLPVMPC(
            self.design, c.horizon, np.diag(c.Q), np.diag(c.R), np.asarray(c.state_max), tube=tube
        )
        uam = model.uam
        self.tau_max = torque_limits(uam.uav.rotors, uam.m_total * uam.gravity)
        self._params = _AttitudeParameters(model)
        N = c.horizon
        # The model along the horizon (eqs. 24-25) is written straight into the MPC kernel's input buffers.
        self._A, self._B = self.mpc.kernel.A, self.mpc.kernel.B
        self._horizon = AttitudeHorizon(
            uam.uav.inertia, model.uav_M_c, model.uav_M_s, self.dt, self._A, self._B
        )
        self.monitor = RateMonitor(self.design.rate_bound)
        self._omegas = np.zeros((N, 3))  # scheduling rates along the horizon, ω̃(i)
        self.ddq_source: Callable[[], np.ndarray] | None = None
        self.reset()

    def reset(self) -> None:
        self.mpc.reset()
        self.monitor.reset()
        self._prev_step = None

    def planned_domega(self) -> np.ndarray:
        """ω̇ over the coming period from the latest nominal plan, (ω̃(1|k) − ω̃(0|k))/dt, rad/s² (0 before)."""
        st = self._prev_step
        return np.zeros(3) if st is None else (st.nominal_x[1] - st.nominal_x[0]) / self.dt

    def __call__(
        self, t: float, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        t0 = time.perf_counter()
        if self.rigid:
            r = _RIGID
            offset = self.model.reaction_wrench(state, sig.ddq, sig.domega, sig.f_z)[1]
        else:
            ddq = sig.ddq if self.ddq_source is None else self.ddq_source()
            r = self.model.reaction(state, ddq, sig.domega, sig.f_z)
            offset = r.tau_bar
        N = self.mpc.N
        prev = self.mpc.previous_nominal
        # θ̃(i|k): i = 0 at the measured ω, i >= 1 along the previous nominal, ω̃(i+1|k-1).
        omegas = self._omegas
        omegas[0] = state.omega
        omegas[1:] = state.omega if prev is None else prev[2 : N + 1]
        A, B = self._A, self._B
        theta = self._horizon(r, omegas)  # writes A, B
        rate_exceeded = self.monitor(theta)
        t_lpv = time.perf_counter() - t0
        sample = (
            tube_sample(self._prev_step, state.omega) if self.mpc.tube else None
        )  # no tube: nothing to contain
        step = self.mpc(state.omega, target.omega, A, B, offset - self.tau_max, offset + self.tau_max)
        self._prev_step = step
        tau = step.u - offset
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
            },
        )
        return tau, info
