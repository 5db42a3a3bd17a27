"""The ERTF baseline: estimate the reaction, treat it as a measured disturbance.

Same cascade, rates, horizons, weights, constraints and actuator limits as ``lpv-mpc``; only the model
differs, as the paper describes it:

- the reaction force and torque are estimated each step by recursive Newton-Euler from the measured
  q, q̇, ω, the accelerations ω̇, q̈ and the thrust f_z, and held constant over the horizon;
- the attitude MPC uses the rigid UAV model alone (u = τ + τ_rea with τ_rea the held estimate), nominal
  (no tube), without the rotor-lag state;
- the arm MPC uses the fixed-base arm model (base at rest under gravity), nominal;
- the attitude reference uses the estimated reaction force as f̄ with M_f = 0 (no dependence on f_z is
  modelled; the estimate is evaluated at the last applied thrust).

Where the paper is silent the choice is a setting (``[controller.ertf]``) fixed by the tuning rule
(:mod:`aeromanip.tuning`): the accelerations of the estimate (``"measured"``: backward
differences of the measured ω and q̇; ``"quasi-static"``: ω̇ = q̈ = 0) and whether the nominal MPCs keep
the terminal constraint. The variants not chosen are registered as ablations.
"""

from __future__ import annotations

import numpy as np

from aeromanip.controllers.arm import ArmTubeMPC, arm_design
from aeromanip.controllers.attitude import AttitudeTubeMPC, attitude_design
from aeromanip.controllers.attitude_reference import AttitudeReference
from aeromanip.controllers.cascade import Cascade
from aeromanip.controllers.contracts import AttitudeTarget, CouplingSignals, LoopInfo, ReactionForceTerms
from aeromanip.controllers.outer import OuterLoop
from aeromanip.modelling import UAMModel
from aeromanip.params import Config
from aeromanip.types import State

__all__ = ["make_ertf", "RNEReactionForce"]


class RNEReactionForce:
    """Reaction-force terms for the attitude reference: M_f = 0, f̄ = RNE estimate at the last thrust.

    Parameters
    ----------
    model : object
        The UAM model (anything with ``reaction_wrench(s, ddq, domega, f_z)``).
    f_hover : float
        The thrust assumed before the first attitude step, N.
    quasi_static : bool, default False
        Evaluate the estimate at ω̇ = q̈ = 0 instead of the accelerations passed in.

    Attributes
    ----------
    f_z : float
        The thrust the estimate is evaluated at, N: the last applied one (``f_hover`` after :meth:`reset`).
    """

    def __init__(self, model, f_hover: float, *, quasi_static: bool = False):
        self.model, self.f_hover, self.quasi_static = model, f_hover, quasi_static
        self.f_z = f_hover
        self._zeros: dict[int, np.ndarray] = {}  # read-only zero vectors by length, built once

    def _zero(self, like: np.ndarray) -> np.ndarray:
        """A read-only zero vector of ``like``'s length, built on first use and reused after."""
        z = self._zeros.get(like.size)
        if z is None:
            z = self._zeros[like.size] = np.zeros(like.size)
            z.setflags(write=False)
        return z

    def reset(self) -> None:
        """Forget the last thrust."""
        self.f_z = self.f_hover

    def __call__(self, state: State, ddq: np.ndarray, domega: np.ndarray) -> ReactionForceTerms:
        """M_f = 0 and f̄ = the RNE reaction force at the measured state and the last thrust.

        Parameters
        ----------
        state : State
            The measured state.
        ddq : numpy.ndarray
            (n_l,) joint acceleration estimate, rad/s² (zero when quasi-static).
        domega : numpy.ndarray
            (3,) body angular acceleration estimate, rad/s² (zero when quasi-static).

        Returns
        -------
        ReactionForceTerms
            ``M_f`` = 0 ((3,)) and ``f_bar`` = the reaction force ((3,), N, body frame).
        """
        if self.quasi_static:
            ddq, domega = self._zero(ddq), self._zero(domega)
        f_rea, _ = self.model.reaction_wrench(state, ddq, domega, self.f_z)
        return ReactionForceTerms(M_f=np.zeros(3), f_bar=f_rea)


class _QuasiStaticModel:
    """The model as the quasi-static attitude loop sees it: its reaction wrench at ω̇ = q̈ = 0 (the
    estimate's zero vectors, whatever accelerations the step's signals carry); all else forwarded."""

    def __init__(self, model, force: RNEReactionForce):
        self._model, self._force = model, force

    def __getattr__(self, name: str):
        return getattr(self._model, name)

    def reaction_wrench(
        self, s: State, ddq: np.ndarray, domega: np.ndarray, f_z: float
    ) -> tuple[np.ndarray, np.ndarray]:
        zero = self._force._zero
        return self._model.reaction_wrench(s, zero(ddq), zero(domega), f_z)


class _ThrustTap:
    """The attitude loop, telling the reaction-force estimate which thrust was applied."""

    def __init__(self, loop: AttitudeTubeMPC, force: RNEReactionForce):
        self.loop, self.force, self.dt = loop, force, loop.dt

    @property
    def code_path(self) -> str:
        """The wrapped loop's (:attr:`AttitudeTubeMPC.code_path`)."""
        return self.loop.code_path

    def reset(self) -> None:
        self.loop.reset()
        self.force.reset()

    def __call__(
        self, t: float, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        self.force.f_z = sig.f_z
        return self.loop(t, state, target, sig)


def make_ertf(
    cfg: Config, *, accelerations: str | None = None, terminal: bool | None = None, name: str = "ertf"
) -> Cascade:
    """Build the ERTF baseline cascade.

    Parameters
    ----------
    cfg : Config
        Configuration: ``[controller.ertf]`` and the lpv-mpc settings its MPCs share.
    accelerations : {"measured", "quasi-static"} or None, optional
        The accelerations of the reaction estimate (module docstring); None:
        ``controller.ertf.accelerations``.
    terminal : bool or None, optional
        The nominal MPCs keep the terminal constraint; None: ``controller.ertf.terminal``.
    name : str, default "ertf"
        The controller's name in records.

    Returns
    -------
    Cascade
        The controller.
    """
    e = cfg.controller.ertf
    accelerations = e.accelerations if accelerations is None else accelerations
    terminal = e.terminal if terminal is None else terminal
    model = UAMModel(cfg.uam, coupling="exact")
    force = RNEReactionForce(
        model, cfg.uam.m_total * cfg.uam.gravity, quasi_static=accelerations == "quasi-static"
    )
    reference = AttitudeReference(e.attitude_gain, feedforward=cfg.controller.rate_feedforward)
    outer = OuterLoop(cfg, force, attitude_reference=reference)
    # The rigid attitude loop takes ω̇ and q̈ only into its RNE offset: quasi-static, its model zeroes them.
    seen = _QuasiStaticModel(model, force) if force.quasi_static else model
    design = attitude_design(cfg, model, rigid=True, lag=None)
    attitude = _ThrustTap(AttitudeTubeMPC(cfg, seen, design, tube=False, terminal=terminal), force)
    arm = ArmTubeMPC(cfg, model, arm_design(cfg, model, fixed_base=True), tube=False, terminal=terminal)
    return Cascade(outer, attitude, arm, model, cfg, name=name)
