"""Tube-based LPV-MPC of the arm on the moving UAV, eqs. (39)-(48).

State x_γ = [q, q̇], input u_γ = τ_arm − T (G = Q q + T on the left of eq. 8), model (41)-(42) with the
A_γ block fix of DESIGN.md §4. The parameters φ = [vec P2, vec P1, vec P3] (3 n²) depend on
ρ = (q, q̇, ω, ω̇, f_z): the UAV's motion enters through C (ω), Q and T (ω, ω̇, f_z).

Discretisation: the symplectic form of (41) (q⁺ = q + dt q̇⁺, see :func:`aeromanip.modelling.arm_lpv`).

Nominal parameters θ̃(i|k): frozen at the measurement over the horizon. Evaluating the arm terms along the
previous prediction costs one model evaluation per horizon step (~0.1 ms each for the paper's arm in
``exact`` coupling); the tube covers the drift through i·Δφ̄ instead.

``fixed_base=True`` gives the ERTF baseline's arm MPC (DESIGN.md §5): the arm model with the base at rest
(ω = ω̇ = 0, proper acceleration g e3), no UAV coupling.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from aeromanip.controllers.attitude import OffsetMonitor, RateMonitor, envelope_state, tube_sample
from aeromanip.controllers.base import CouplingSignals, LoopInfo, Reference
from aeromanip.controllers.design_cache import cached_design, design_key
from aeromanip.controllers.tube import TubeDesign, TubeLPVMPC, design_tube, lqr_gain, rate_bound
from aeromanip.modelling import UAMModel
from aeromanip.modelling.lpv import arm_base_matrix
from aeromanip.modelling.lpv_kernel import ArmLPVKernel
from aeromanip.params import Config, TubeDesignParams
from aeromanip.sets import EntryMap, ZonotopeHull
from aeromanip.types import State

__all__ = ["ArmTubeMPC", "arm_design", "arm_entry_map", "envelope_signals"]


def arm_entry_map(n: int, dt: float) -> EntryMap:
    """Symplectic form of (41): φ = [vec P2, vec P1, vec P3] twice — once on the q̇ rows (scale dt),
    once on the q rows (scale dt²) — so that every parameter still scales a single entry."""
    entries = []
    for row0, scale in ((n, dt), (0, dt * dt)):
        entries += [("A", row0 + r, c, scale) for r in range(n) for c in range(n)]
        entries += [("A", row0 + r, n + c, scale) for r in range(n) for c in range(n)]
        entries += [("B", row0 + r, c, scale) for r in range(n) for c in range(n)]
    return EntryMap.from_entries(entries, 2 * n, n)


def _phi2(phi: np.ndarray) -> np.ndarray:
    """The parameter vector of :func:`arm_entry_map` (φ on the q̇ rows, then on the q rows)."""
    return np.concatenate([phi, phi])


class _ArmParameters:
    def __init__(self, model: UAMModel, dt: float, fixed_base: bool):
        self.model, self.dt, self.fixed_base = model, dt, fixed_base
        uam = model.uam
        self._f_rest = uam.m_total * uam.gravity  # with paper coupling: base proper acceleration g e3
        self._zero3 = np.zeros(3)
        self._lpv = ArmLPVKernel(model.n, dt, "symplectic")  # arm_lpv(terms, dt, "symplectic"), compiled

    def lpv(self, s: State, domega: np.ndarray, f_z: float):
        if self.fixed_base:
            s = s.replace(omega=self._zero3)
            domega, f_z = self._zero3, self._f_rest
        return self._lpv(self.model.arm_terms(s, domega, f_z))


def envelope_signals(
    rng: np.random.Generator, n: int, env: TubeDesignParams, f_total: float, corner: bool = False
) -> tuple[State, np.ndarray, float]:
    """The arm's scheduling signals drawn from the design envelope: a state (:func:`envelope_state`), ω̇
    (rad/s², (3,)) and f_z (N, ``env.f_z`` times ``f_total`` = m_total g), uniformly; ``corner``: each at
    ± its bound (f_z at either end)."""
    s = envelope_state(rng, n, env, corner)
    lo_f, hi_f = env.f_z[0] * f_total, env.f_z[1] * f_total
    if corner:
        return s, env.domega * rng.choice((-1.0, 1.0), 3), float(rng.choice((lo_f, hi_f)))
    return s, rng.uniform(-env.domega, env.domega, 3), float(rng.uniform(lo_f, hi_f))


def arm_design(cfg: Config, model: UAMModel, *, fixed_base: bool = False) -> TubeDesign:
    """Offline design of the arm tube LPV-MPC (cached on disk)."""
    key = design_key("arm", cfg, model, fixed_base=fixed_base)
    return cached_design(key, lambda: _arm_design(cfg, model, fixed_base))


def _arm_design(cfg: Config, model: UAMModel, fixed_base: bool) -> TubeDesign:
    c, env = cfg.controller.arm, cfg.controller.tube
    n, uam = model.n, model.uam
    dt = float(c.dt)
    params = _ArmParameters(model, dt, fixed_base)
    rng = np.random.default_rng(20240601)
    mg = uam.m_total * uam.gravity
    pts = [envelope_signals(rng, n, env, mg) for _ in range(env.samples)]
    thetas = np.array([_phi2(params.lpv(*p).phi) for p in pts])
    # K Schur and (49) at further samples, every other one at an envelope corner (see _attitude_design).
    rng_check = np.random.default_rng(20240602)
    thetas_check = np.array(
        [
            _phi2(params.lpv(*envelope_signals(rng_check, n, env, mg, k % 2 == 1)).phi)
            for k in range(env.check_samples)
        ]
    )
    nominal = _phi2(params.lpv(State.hover(n), np.zeros(3), mg).phi)
    # Rate bounds through sampled Jacobians (central differences) of φ(ρ), ρ = (q, q̇, ω, ω̇, f_z).
    rates = dt * np.concatenate(
        [
            np.full(n, env.rate_q),
            np.full(n, env.rate_dq),
            np.full(3, env.rate_omega),
            np.full(3, env.rate_domega),
            [env.rate_f_z],
        ]
    )
    steps = np.full(rates.shape, 1e-6)
    steps[-1] = 1e-3  # f_z is tens of newtons
    rate = np.zeros(thetas.shape[1] // 2)
    for s, dw, fz in pts[: max(20, env.samples // 8)]:

        def phi_at(rho: np.ndarray, s: State = s) -> np.ndarray:
            at = s.replace(q=rho[:n], dq=rho[n : 2 * n], omega=rho[2 * n : 2 * n + 3])
            return params.lpv(at, rho[2 * n + 3 : 2 * n + 6], float(rho[-1])).phi

        rho = np.concatenate([s.q, s.dq, s.omega, dw, [fz]])
        rate = np.maximum(rate, rate_bound(phi_at, rho, steps, rates))
    rate = _phi2(rate) * env.margin
    tau_max = uam.arm.torque_limits
    T_max = np.array([np.abs(params.lpv(*p).T) for p in pts[:50]]).max(axis=0)
    # T is affine in ω̇: its error from the ω̇ estimate enters like an input error B (∂T/∂ω̇) δω̇, the
    # zonotope B (∂T/∂ω̇) [−δω̇, δω̇]³ at each of 50 envelope samples. Its box |B ∂T/∂ω̇| δω̇ enters every
    # W(i|k) (|B| |∂T/∂ω̇| δω̇ would overstate it 27-65 times: M⁻¹ and ∂T/∂ω̇ cancel).
    offset = np.zeros((1, 2 * n, 3))
    if not fixed_base:
        gens = []
        for s, _dw, fz in pts[:50]:  # T is affine in ω̇: its slope is the same at ω̇ = 0
            base = params.lpv(s, np.zeros(3), fz)
            J = np.column_stack([params.lpv(s, np.eye(3)[j], fz).T - base.T for j in range(3)])
            gens.append(base.B @ J * env.domega_error)
        offset = np.array(gens)
    x_env = np.concatenate([np.full(n, env.q), np.full(n, env.dq)])
    x_env = np.minimum(x_env, np.asarray(c.state_max))
    A0 = arm_base_matrix(n, dt)
    return design_tube(
        arm_entry_map(n, dt),
        A0,
        np.zeros((2 * n, n)),
        thetas,
        nominal,
        rate,
        np.diag(c.Q),
        np.diag(c.R),
        np.diag(c.P),
        tau_max,
        x_env,
        tau_max + T_max,
        env.input_fraction,
        offset=ZonotopeHull(offset),
        R_ancillary=c.ancillary_R_scale * np.diag(c.R),
        check_samples=thetas_check,
        terminal_loop=None if c.terminal_rate_weight is None else _computed_torque_loop(c, A0, n, dt),
    )


def _computed_torque_loop(c, A0: np.ndarray, n: int, dt: float) -> np.ndarray:
    """A_cl of the arm's computed-torque terminal law: the symplectic double integrator q̈ = a
    (q⁺ = q + dt q̇⁺, q̇⁺ = q̇ + dt a) under the LQR gain of (diag(Q_q, terminal_rate_weight), R).

    Every sample's model reaches it by state feedback (:func:`~aeromanip.controllers.tube.matched_gain`):
    the input enters the q̇ rows through dt P3 and the q rows through dt² P3, P3 invertible."""
    B_di = np.vstack([dt * dt * np.eye(n), dt * np.eye(n)])
    Q_f = np.diag(np.concatenate([np.asarray(c.Q)[:n], np.full(n, c.terminal_rate_weight)]))
    K_bar, _ = lqr_gain(A0, B_di, Q_f, np.diag(c.R))
    return A0 + B_di @ K_bar


class ArmTubeMPC:
    """Arm loop of the cascade (``ArmLoop``): tube LPV-MPC of eqs. (39)-(48).

    Parameters
    ----------
    cfg : configuration (``controller.arm``, ``controller.tube``).  model : the UAM model.
    tube : False gives the nominal LPV-MPC.  fixed_base : the ERTF baseline's fixed-base arm model.
    domega_source : (attribute) where ω̇ for the arm terms comes from; None: the cascade's backward
        difference of the measured ω.
    """

    def __init__(self, cfg: Config, model: UAMModel, *, tube: bool = True, fixed_base: bool = False):
        c = cfg.controller.arm
        self.dt, self.model, self.n = float(c.dt), model, model.n
        t0 = time.perf_counter()
        self.design = arm_design(cfg, model, fixed_base=fixed_base)
        self.design_time_s = time.perf_counter() - t0
        self.mpc = TubeLPVMPC(
            self.design, c.horizon, np.diag(c.Q), np.diag(c.R), np.asarray(c.state_max), tube=tube
        )
        self.tau_max = model.uam.arm.torque_limits
        self._neg_tau_max = -self.tau_max
        self._params = _ArmParameters(model, self.dt, fixed_base)
        # The model along the horizon is written straight into the MPC kernel's input buffers.
        self._A, self._B = self.mpc.kernel.A, self.mpc.kernel.B
        # φ's 3 n² entries are the distinct parameters (the symplectic map repeats them, _phi2).
        self.monitor = RateMonitor(self.design.rate_bound[: 3 * self.n * self.n])
        # T at the assumed ω̇ (the attitude's plan); the fixed-base model assumes none.
        self.offsets = None if fixed_base else OffsetMonitor(cfg.controller.tube.domega_error, self.dt)
        n2 = 2 * self.n
        self._x, self._x_ref = np.zeros(n2), np.zeros(n2)
        self.domega_source: Callable[[], np.ndarray] | None = None
        self.reset()

    def reset(self) -> None:
        self.mpc.reset()
        self.monitor.reset()
        if self.offsets is not None:
            self.offsets.reset()
        self._prev_step = None

    def planned_ddq(self) -> np.ndarray:
        """q̈ over the period after this one from the latest nominal plan, (q̃̇(2|k) − q̃̇(1|k))/dt, rad/s²."""
        return self._plan_ddq(1)

    def current_ddq(self) -> np.ndarray:
        """q̈ over the current period from the latest nominal plan, (q̃̇(1|k) − q̇(k))/dt, rad/s² (0 before)."""
        return self._plan_ddq(0)

    def _plan_ddq(self, i: int) -> np.ndarray:
        """(q̃̇(i+1|k) − q̃̇(i|k))/dt of the latest nominal plan, rad/s² (0 before the first step)."""
        st, n = self._prev_step, self.n
        if st is None:
            return np.zeros(n)
        return (st.nominal_x[i + 1, n:] - st.nominal_x[i, n:]) / self.dt

    def __call__(
        self, t: float, state: State, ref: Reference, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        t0 = time.perf_counter()
        domega = sig.domega if self.domega_source is None else self.domega_source()
        extra = {}
        if self.offsets is not None:
            extra["offset_exceeded"] = self.offsets(state.omega)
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
        self._prev_step = step
        # np.clip(v, -τ_max, τ_max): its values (max, then min) without its Python dispatch.
        tau = np.minimum(np.maximum(step.u + lpv.T, self._neg_tau_max), self.tau_max)
        info = LoopInfo(
            solve_time_s=time.perf_counter() - t0,
            status=step.status,
            fallback=step.status.startswith("fallback"),
            extra={
                "tube": step,
                "tube_now": sample,
                "rate_exceeded": rate_exceeded,
                "lpv_time_s": t_lpv,
                **extra,
            },
        )
        return tau, info
