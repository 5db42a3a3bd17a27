"""Offline design of the attitude tube LPV-MPC, eqs. (22)-(25): the LPV model's structure and its samples.

State x_η = ω = (p, q, r), input u_η = τ + τ̄ (eq. 22), model (24)-(25) built from the decomposed
reaction (10) at the scheduling signals. The parameters θ = [vec P1, vec P2] (18) depend on ρ = (ω, q, q̇)
(M_l depends on q̇ too, which the printed ρ leaves out); τ̄ depends on q̈ and f_z as well and is taken at
the measured values, held over the horizon, as part of the input coordinates.

Rotor lag (``controller.actuator_lag``, not in the paper): the rotors' first-order lag of time constant
T_m makes the torque a state. With z = τ_a + τ̄ (the actual torque in the input coordinates) and the
command held over dt, exactly (:class:`ActuatorLag`)::

    ω⁺ = (I + dt P1) ω + dt P2 (c z + (1 − c) u),    z⁺ = a z + (1 − a) u,

a = exp(−dt/T_m), c = (T_m/dt)(1 − a) (the share of the period's mean torque that the torque already
acting carries). The state is then x_η = (ω, z) (6) and P2 enters twice (θ = [vec P1, vec P2, vec P2]).

:func:`attitude_design` returns a frozen :class:`AttitudeDesign`; the online loop
(:mod:`aeromanip.controllers.attitude.loop`) takes it as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.actuators import ActuatorLag, hover_torque_box, rotor_lag
from aeromanip.controllers.design_cache import cached_design, design_key
from aeromanip.controllers.envelope import envelope_state
from aeromanip.controllers.tube.design import TubeDesign, design_tube, rate_bound
from aeromanip.modelling import AttitudeParts, ReactionTerms, UAMModel, attitude_parts
from aeromanip.params import AttitudeMPCParams, Config
from aeromanip.sets import EntryMap, ZonotopeHull
from aeromanip.types import State

__all__ = [
    "ActuatorLag",
    "AttitudeDesign",
    "AttitudeParameters",
    "RIGID_UAV",
    "attitude_design",
    "attitude_design_key",
    "attitude_structure",
    "attitude_weights",
    "attitude_lag",
    "attitude_entry_map",
    "lag_theta",
]


@dataclass(frozen=True)
class AttitudeDesign:
    """A finished attitude design: what the online loop needs besides the configuration.

    Attributes
    ----------
    tube : TubeDesign
        The tube LPV-MPC design (gain, terminal weight, rate bounds, terminal set).
    lag : ActuatorLag or None
        The rotor lag the model carries as a state; None: no lag state.
    rigid : bool
        Designed for the rigid-UAV model of the ERTF baseline (no arm terms in θ).
    """

    tube: TubeDesign
    lag: ActuatorLag | None
    rigid: bool


def lag_theta(theta: np.ndarray) -> np.ndarray:
    """The parameters of the lag model (:func:`attitude_entry_map`), where P2 acts on both the acting and
    the commanded torque.

    Parameters
    ----------
    theta : numpy.ndarray
        (..., 18) [vec P1, vec P2].

    Returns
    -------
    numpy.ndarray
        (..., 27) [vec P1, vec P2, vec P2].
    """
    return np.concatenate([theta, theta[..., 9:]], axis=-1)


def attitude_lag(cfg: Config, enabled: bool | None = None) -> ActuatorLag | None:
    """The rotor lag an attitude MPC models, None for none.

    None as well for a plant without rotors (``sim.mode = "wrench"``: the torque is applied exactly).

    Parameters
    ----------
    cfg : Config
        Configuration: the rotors' time constant, ``controller.attitude.dt``, ``sim.mode`` and
        ``controller.actuator_lag``.
    enabled : bool, optional
        Whether to model the lag; None: ``controller.actuator_lag``.

    Returns
    -------
    ActuatorLag or None
        The lag, or None.
    """
    return rotor_lag(cfg, float(cfg.controller.attitude.dt), enabled)


def attitude_entry_map(dt: float, lag: ActuatorLag | None = None) -> EntryMap:
    """A = I + dt·P1, B = dt·P2: θ_1..9 scale A's entries, θ_10..18 B's, each by dt (eq. 24).

    With ``lag``: the model of the module docstring; θ_10..18 scale A's (ω, z) block by dt·c and
    θ_19..27 B's ω rows by dt·(1 − c).

    Parameters
    ----------
    dt : float
        The attitude loop's period, s.
    lag : ActuatorLag, optional
        The rotor lag the model carries as a state; None: no lag state.

    Returns
    -------
    EntryMap
        18 parameters over a (3, 3) model, or 27 over a (6, 3) model with ``lag``.
    """
    entries = [("A", r, c, dt) for r in range(3) for c in range(3)]
    if lag is None:
        entries += [("B", r, c, dt) for r in range(3) for c in range(3)]
        return EntryMap.from_entries(entries, 3, 3)
    entries += [("A", r, 3 + c, dt * lag.c) for r in range(3) for c in range(3)]
    entries += [("B", r, c, dt * (1.0 - lag.c)) for r in range(3) for c in range(3)]
    return EntryMap.from_entries(entries, 6, 3)


def attitude_structure(dt: float, lag: ActuatorLag | None) -> tuple[EntryMap, np.ndarray, np.ndarray]:
    """The entry map and the parameter-free parts A0, B0 of the attitude model (with or without lag).

    Parameters
    ----------
    dt : float
        The attitude loop's period, s.
    lag : ActuatorLag or None
        The rotor lag the model carries as a state; None: no lag state.

    Returns
    -------
    entry_map : EntryMap
        See :func:`attitude_entry_map`.
    A0 : numpy.ndarray
        (n, n) parameter-free part of A, n = 3 (6 with ``lag``).
    B0 : numpy.ndarray
        (n, 3) parameter-free part of B.
    """
    entry_map = attitude_entry_map(dt, lag)
    if lag is None:
        return entry_map, np.eye(3), np.zeros((3, 3))
    A0 = np.diag(np.r_[np.ones(3), np.full(3, lag.a)])
    B0 = np.vstack([np.zeros((3, 3)), (1.0 - lag.a) * np.eye(3)])
    return entry_map, A0, B0


def attitude_weights(
    c: AttitudeMPCParams, lag: ActuatorLag | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Q, R, P (Table II) in the model's state: the actual torque z is not weighted (its cost is R's).

    Parameters
    ----------
    c : AttitudeMPCParams
        The attitude settings: the diagonals ``Q``, ``R``, ``P``.
    lag : ActuatorLag or None
        The rotor lag the model carries as a state; None: no lag state.

    Returns
    -------
    Q : numpy.ndarray
        (n, n) state weight, n = 3 (6 with ``lag``).
    R : numpy.ndarray
        (3, 3) input weight.
    P : numpy.ndarray
        (n, n) terminal weight.
    """
    Q, R, P = np.diag(c.Q), np.diag(c.R), np.diag(c.P)
    if lag is None:
        return Q, R, P
    z3 = np.zeros((3, 3))
    return np.block([[Q, z3], [z3, z3]]), R, np.block([[P, z3], [z3, z3]])


class AttitudeParameters:
    """θ(ρ) = [vec P1, vec P2] of eq. (25) for one model (:func:`aeromanip.modelling.attitude_parts`).

    Parameters
    ----------
    model : UAMModel
        The UAM model whose reaction decomposition gives θ.
    """

    def __init__(self, model: UAMModel):
        self.model = model

    def parts(self, r: ReactionTerms) -> AttitudeParts:
        """The ω-free factors of eq. (25) for the reaction terms ``r``.

        Parameters
        ----------
        r : ReactionTerms
            The arm's decomposed reaction.

        Returns
        -------
        AttitudeParts
            The factors.
        """
        m = self.model
        return attitude_parts(r, m.uam.uav.inertia, m.uav_M_c, m.uav_M_s)

    def theta(self, s: State, ddq: np.ndarray, domega: np.ndarray, f_z: float) -> np.ndarray:
        """θ = [vec P1(ω), vec P2] at the state ``s`` and the given accelerations and thrust.

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates ω).
        ddq : numpy.ndarray
            (n_l,) joint accelerations, rad/s².
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        numpy.ndarray
            (18,) θ.
        """
        parts = self.parts(self.model.reaction(s, ddq, domega, f_z))
        return np.concatenate([parts.P1(s.omega).ravel(), parts.P2.ravel()])


def attitude_design(
    cfg: Config, model: UAMModel, *, rigid: bool = False, lag: ActuatorLag | None = None
) -> AttitudeDesign:
    """Offline design of the attitude tube LPV-MPC (cached on disk).

    Parameters
    ----------
    cfg : Config
        Configuration; the design reads ``controller.attitude`` (dt, Q, R, P, ancillary_R_scale,
        design_seed), ``controller.tube`` (the envelope) and the UAM.
    model : UAMModel
        The UAM model whose reaction decomposition gives θ.
    rigid : bool, default False
        Design for the rigid-UAV model of the ERTF baseline (the arm's reaction terms left out of the
        model: θ from the UAV inertia and gyroscopic terms only).
    lag : ActuatorLag, optional
        The rotor lag the model carries as a state (:func:`attitude_lag`), None for none.

    Returns
    -------
    AttitudeDesign
        The finished design.
    """
    key = attitude_design_key(cfg, model, rigid=rigid, lag=lag)
    tube = cached_design(key, lambda: _attitude_design(cfg, model, rigid, lag))
    return AttitudeDesign(tube=tube, lag=lag, rigid=rigid)


def attitude_design_key(
    cfg: Config, model: UAMModel, *, rigid: bool = False, lag: ActuatorLag | None = None
) -> dict:
    """The design cache's key of :func:`attitude_design` (same arguments): what the design reads.

    Parameters
    ----------
    cfg : Config
        Configuration, as :func:`attitude_design` takes it.
    model : UAMModel
        The UAM model, as :func:`attitude_design` takes it.
    rigid : bool, default False
        As :func:`attitude_design` takes it.
    lag : ActuatorLag, optional
        As :func:`attitude_design` takes it.

    Returns
    -------
    dict
        The key (see :func:`~aeromanip.controllers.design_cache.design_key`).
    """
    c = cfg.controller.attitude
    return design_key(
        "attitude",
        model,
        settings={
            "loop": {k: getattr(c, k) for k in ("dt", "Q", "R", "P", "ancillary_R_scale", "design_seed")},
            "envelope": cfg.controller.tube,
        },
        rigid=rigid,
        lag=None if lag is None else [lag.a, lag.c],
    )


def _attitude_design(cfg: Config, model: UAMModel, rigid: bool, lag: ActuatorLag | None) -> TubeDesign:
    c, env = cfg.controller.attitude, cfg.controller.tube
    n = model.n
    uam = model.uam
    params = AttitudeParameters(model)
    rng = np.random.default_rng(c.design_seed)
    f_hover = uam.m_total * uam.gravity
    zero_n, zero3 = np.zeros(n), np.zeros(3)

    def theta_of(s: State) -> np.ndarray:
        if not rigid:
            return params.theta(s, zero_n, zero3, f_hover)
        parts = params.parts(RIGID_UAV)  # the rigid UAV: θ depends on ω alone
        return np.concatenate([parts.P1(s.omega).ravel(), parts.P2.ravel()])

    states = [envelope_state(rng, n, env) for _ in range(env.samples)]
    thetas = np.array([theta_of(s) for s in states])
    # K Schur and (49) at further samples, every other one at a corner of the envelope (where the least stable
    # closed loops are, and where uniform samples in this many dimensions seldom go).
    rng_check = np.random.default_rng(c.design_seed + 1)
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
    tau_max = hover_torque_box(uam.uav.rotors, f_hover)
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
    entry_map, A0, B0 = attitude_structure(c.dt, lag)
    Q, R, P = attitude_weights(c, lag)
    if lag is not None:
        thetas, nominal, rate = lag_theta(thetas), lag_theta(nominal), lag_theta(rate)
        thetas_check = lag_theta(thetas_check)
        x_env = np.r_[x_env, u_env]
        offset = np.concatenate([offset, np.zeros_like(offset)], axis=1)  # no error on the lag state
    return design_tube(
        entry_map,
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
RIGID_UAV = ReactionTerms(
    M_d=_Z3, M_c=_Z3, M_s=_Z3, M_l=_Z3, tau_bar=np.zeros(3), M_f=np.zeros(3), f_bar=np.zeros(3)
)
