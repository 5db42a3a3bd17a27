"""Offline design of the arm tube LPV-MPC on the moving UAV, eqs. (39)-(42): structure and samples.

State x_γ = [q, q̇], input u_γ = τ_arm − T (G = Q q + T on the left of eq. 8), model (41)-(42). In A_γ of
(41) the block that multiplies q is −M⁻¹Q and the block that multiplies q̇ is −M⁻¹C (the printed text
assigns them the other way round). The parameters φ = [vec P2, vec P1, vec P3] (3 n²) depend on
ρ = (q, q̇, ω, ω̇, f_z): the UAV's motion enters through C (ω), Q and T (ω, ω̇, f_z).

Discretisation: the symplectic form of (41) (q⁺ = q + dt q̇⁺, see :func:`aeromanip.modelling.arm_lpv`).

``fixed_base=True`` designs the ERTF baseline's arm MPC: the arm model with the base at rest (ω = ω̇ = 0,
proper acceleration g e3), no UAV coupling.

:func:`arm_design` returns a frozen :class:`ArmDesign`; the online loop
(:mod:`aeromanip.controllers.arm.loop`) takes it as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.design_cache import cached_design, design_key
from aeromanip.controllers.envelope import envelope_signals
from aeromanip.controllers.tube.design import TubeDesign, design_tube, lqr_gain, rate_bound
from aeromanip.modelling import ArmLPV, UAMModel
from aeromanip.modelling.lpv import arm_base_matrix
from aeromanip.modelling.lpv_kernel import ArmLPVKernel
from aeromanip.params import ArmMPCParams, Config
from aeromanip.sets import EntryMap, ZonotopeHull
from aeromanip.types import State

__all__ = [
    "ArmDesign",
    "ArmParameters",
    "arm_design",
    "arm_design_key",
    "arm_entry_map",
    "computed_torque_loop",
    "symplectic_parameters",
]


@dataclass(frozen=True)
class ArmDesign:
    """A finished arm design: what the online loop needs besides the configuration.

    Attributes
    ----------
    tube : TubeDesign
        The tube LPV-MPC design (gain, terminal weight, rate bounds, terminal set).
    fixed_base : bool
        Designed for the fixed-base arm model of the ERTF baseline.
    """

    tube: TubeDesign
    fixed_base: bool


def arm_entry_map(n: int, dt: float) -> EntryMap:
    """Symplectic form of (41): φ = [vec P2, vec P1, vec P3] twice.

    Once on the q̇ rows (scale dt), once on the q rows (scale dt²), so that every parameter still scales
    a single entry.

    Parameters
    ----------
    n : int
        Number of joints.
    dt : float
        The arm loop's period, s.

    Returns
    -------
    EntryMap
        6 n² parameters over a (2n, 2n) state matrix and a (2n, n) input matrix.
    """
    entries = []
    for row0, scale in ((n, dt), (0, dt * dt)):
        entries += [("A", row0 + r, c, scale) for r in range(n) for c in range(n)]
        entries += [("A", row0 + r, n + c, scale) for r in range(n) for c in range(n)]
        entries += [("B", row0 + r, c, scale) for r in range(n) for c in range(n)]
    return EntryMap.from_entries(entries, 2 * n, n)


def symplectic_parameters(phi: np.ndarray) -> np.ndarray:
    """The parameter vector of :func:`arm_entry_map` from φ: φ on the q̇ rows, then on the q rows.

    Parameters
    ----------
    phi : numpy.ndarray
        (3 n²,) φ = [vec P2, vec P1, vec P3].

    Returns
    -------
    numpy.ndarray
        (6 n²,) the parameters in the order of :func:`arm_entry_map`.
    """
    return np.concatenate([phi, phi])


class ArmParameters:
    """The arm's LPV model (41)-(42) at the scheduling signals, compiled.

    Parameters
    ----------
    model : UAMModel
        The UAM model.
    dt : float
        The arm loop's period, s.
    fixed_base : bool
        Evaluate the fixed-base model (base at rest, proper acceleration g e3) whatever the signals.
    """

    def __init__(self, model: UAMModel, dt: float, fixed_base: bool):
        self.model, self.dt, self.fixed_base = model, dt, fixed_base
        uam = model.uam
        self._f_rest = uam.m_total * uam.gravity  # with paper coupling: base proper acceleration g e3
        self._zero3 = np.zeros(3)
        self._lpv = ArmLPVKernel(model.n, dt, "symplectic")  # arm_lpv(terms, dt, "symplectic"), compiled

    def lpv(self, s: State, domega: np.ndarray, f_z: float) -> ArmLPV:
        """The arm's LPV model at the scheduling signals.

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates ω).
        domega : numpy.ndarray
            (3,) body angular acceleration ω̇, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        ArmLPV
            The discrete model (symplectic form).
        """
        if self.fixed_base:
            s = s.replace(omega=self._zero3)
            domega, f_z = self._zero3, self._f_rest
        return self._lpv(self.model.arm_terms(s, domega, f_z))


def arm_design(cfg: Config, model: UAMModel, *, fixed_base: bool = False) -> ArmDesign:
    """Offline design of the arm tube LPV-MPC (cached on disk).

    Parameters
    ----------
    cfg : Config
        Configuration; the design reads ``controller.arm`` (dt, Q, R, P, state_max, ancillary_R_scale,
        terminal_rate_weight, design_seed), ``controller.tube`` (the envelope) and the UAM.
    model : UAMModel
        The UAM model.
    fixed_base : bool, default False
        Design for the fixed-base arm model of the ERTF baseline.

    Returns
    -------
    ArmDesign
        The finished design.
    """
    key = arm_design_key(cfg, model, fixed_base=fixed_base)
    tube = cached_design(key, lambda: _arm_design(cfg, model, fixed_base))
    return ArmDesign(tube=tube, fixed_base=fixed_base)


def arm_design_key(cfg: Config, model: UAMModel, *, fixed_base: bool = False) -> dict:
    """The design cache's key of :func:`arm_design` (same arguments): what the design reads.

    Parameters
    ----------
    cfg : Config
        Configuration, as :func:`arm_design` takes it.
    model : UAMModel
        The UAM model, as :func:`arm_design` takes it.
    fixed_base : bool, default False
        As :func:`arm_design` takes it.

    Returns
    -------
    dict
        The key (see :func:`~aeromanip.controllers.design_cache.design_key`).
    """
    c = cfg.controller.arm
    read = ("dt", "Q", "R", "P", "state_max", "ancillary_R_scale", "terminal_rate_weight", "design_seed")
    return design_key(
        "arm",
        model,
        settings={"loop": {k: getattr(c, k) for k in read}, "envelope": cfg.controller.tube},
        fixed_base=fixed_base,
    )


def _arm_design(cfg: Config, model: UAMModel, fixed_base: bool) -> TubeDesign:
    c, env = cfg.controller.arm, cfg.controller.tube
    n, uam = model.n, model.uam
    dt = float(c.dt)
    params = ArmParameters(model, dt, fixed_base)
    rng = np.random.default_rng(c.design_seed)
    mg = uam.m_total * uam.gravity
    pts = [envelope_signals(rng, n, env, mg) for _ in range(env.samples)]
    thetas = np.array([symplectic_parameters(params.lpv(*p).phi) for p in pts])
    # K Schur and (49) at further samples, every other one at an envelope corner (see _attitude_design).
    rng_check = np.random.default_rng(c.design_seed + 1)
    thetas_check = np.array(
        [
            symplectic_parameters(params.lpv(*envelope_signals(rng_check, n, env, mg, k % 2 == 1)).phi)
            for k in range(env.check_samples)
        ]
    )
    nominal = symplectic_parameters(params.lpv(State.hover(n), np.zeros(3), mg).phi)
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
    rate = symplectic_parameters(rate) * env.margin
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
        terminal_loop=None if c.terminal_rate_weight is None else computed_torque_loop(c, A0, n, dt),
    )


def computed_torque_loop(c: ArmMPCParams, A0: np.ndarray, n: int, dt: float) -> np.ndarray:
    """A_cl of the arm's computed-torque terminal law.

    The symplectic double integrator q̈ = a (q⁺ = q + dt q̇⁺, q̇⁺ = q̇ + dt a) under the LQR gain of
    (diag(Q_q, terminal_rate_weight), R).

    Every sample's model reaches it by state feedback (:func:`~aeromanip.controllers.tube.matched_gain`):
    the input enters the q̇ rows through dt P3 and the q rows through dt² P3, P3 invertible.

    Parameters
    ----------
    c : ArmMPCParams
        The arm MPC's settings (Q, R, terminal_rate_weight).
    A0 : numpy.ndarray
        (2n, 2n) the parameter-free part of the arm model.
    n : int
        Number of joints.
    dt : float
        Period, s.

    Returns
    -------
    numpy.ndarray
        (2n, 2n) A_cl.
    """
    B_di = np.vstack([dt * dt * np.eye(n), dt * np.eye(n)])
    Q_f = np.diag(np.concatenate([np.asarray(c.Q)[:n], np.full(n, c.terminal_rate_weight)]))
    K_bar, _ = lqr_gain(A0, B_di, Q_f, np.diag(c.R))
    return A0 + B_di @ K_bar
