"""The contracts of the cascade (Algorithm 1): the data its loops exchange and the protocols they implement.

Data that flows between the loops, each a frozen dataclass:

* :class:`Reference` — what the scenario asks for at time t (a pure function of t);
* :class:`CouplingSignals` — the cross-coupling signals measured or estimated each control step, in the
  order of Algorithm 1 (the outer loop's thrust is known before the attitude and arm problems are solved);
* :class:`AttitudeTarget` — what the outer loop asks of the attitude loop;
* :class:`LoopInfo` — what one loop did in one step (solve time, status, fallback, loop-specific details);
* :class:`OuterCommand` — the outer loop's output: thrust, planned force, attitude target.

Loops: :class:`AttitudeLoop` and :class:`ArmLoop` are protocols (the tube LPV-MPC, the ERTF baseline and the
geometric baseline implement them). :data:`ReactionForceFn` is where an outer loop's reaction-force terms
``M_f, f̄`` of eq. (11) come from.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from aeromanip.types import Reference, State

__all__ = [
    "Reference",
    "ReferencePreview",
    "CouplingSignals",
    "AttitudeTarget",
    "LoopInfo",
    "OuterCommand",
    "AttitudeLoop",
    "ArmLoop",
    "ReactionForceTerms",
    "ReactionForceFn",
]


@runtime_checkable
class ReferencePreview(Protocol):
    """A reference that can be sampled ahead of time (the LMPC's horizon)."""

    def translational(self, times: np.ndarray) -> np.ndarray:
        """The translational reference at each of ``times``.

        Parameters
        ----------
        times : numpy.ndarray
            (k,) times, s.

        Returns
        -------
        numpy.ndarray
            (k, 6) ``[x, ẋ, y, ẏ, z, ż]``, m and m/s (the LMPC state order).
        """
        ...


@dataclass(frozen=True)
class CouplingSignals:
    """Cross-coupling signals of one control step, in the order of Algorithm 1.

    Attributes
    ----------
    f_z : float
        Collective thrust of the outer loop, N (known before the attitude and arm problems).
    domega : numpy.ndarray
        (3,) body angular acceleration estimate, rad/s² (backward difference of measured ω).
    ddq : numpy.ndarray
        (n_l,) joint acceleration estimate, rad/s² (backward difference of measured q̇).
    ddq_ref : numpy.ndarray
        (n_l,) reference joint acceleration, rad/s².
    """

    f_z: float
    domega: np.ndarray
    ddq: np.ndarray
    ddq_ref: np.ndarray


@dataclass(frozen=True)
class AttitudeTarget:
    """What the outer loop asks of the attitude loop.

    Attributes
    ----------
    euler : numpy.ndarray
        (3,) η_r = (φ_r, θ_r, ψ_r), rad.
    omega : numpy.ndarray
        (3,) body-rate reference ω_r = T(η)(η̇_r + K_η(η_r − η)), rad/s, in the current body frame.
    domega : numpy.ndarray
        (3,) its rate of change, rad/s² (backward difference over outer-loop steps; may be 0).
    """

    euler: np.ndarray
    omega: np.ndarray
    domega: np.ndarray


@dataclass(frozen=True)
class LoopInfo:
    """What one loop did in one step.

    Attributes
    ----------
    solve_time_s : float
        Wall time of the step, s.
    status : str
        ``"ok"`` for a normal solve; anything else marks a degraded step, e.g. ``"soft"`` (solved after
        softening state constraints), ``"fallback_shifted"``, ``"fallback_lqr"``, ``"fallback_hold"``.
        Metrics count every status other than ``"ok"`` as infeasible.
    fallback : bool
        True when the command did not come from the loop's regular solution.
    details : mapping of str to object
        Loop-specific data (e.g. tube data, the LMPC's :class:`~aeromanip.controllers.lmpc.LMPCInfo`).
    """

    solve_time_s: float
    status: str
    fallback: bool
    details: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class OuterCommand:
    """Output of :class:`OuterLoop`.

    Attributes
    ----------
    f_z : float
        Collective thrust, N.
    u_star : numpy.ndarray
        (3,) inertial force planned by the LMPC, N (eq. 14: u* = R F(f_z)).
    target : AttitudeTarget
        The attitude loop's target.
    """

    f_z: float
    u_star: np.ndarray
    target: AttitudeTarget


class AttitudeLoop(Protocol):
    """An attitude controller of the cascade, called every ``dt`` seconds."""

    dt: float

    def reset(self) -> None:
        """Forget all internal state (as after construction)."""
        ...

    def __call__(
        self, t: float, state: State, target: AttitudeTarget, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """One attitude step.

        Parameters
        ----------
        t : float
            Time, s.
        state : State
            The measured state.
        target : AttitudeTarget
            What the outer loop asks of the attitude loop.
        sig : CouplingSignals
            This step's cross-coupling signals.

        Returns
        -------
        tau : numpy.ndarray
            (3,) body torque τ, N·m.
        info : LoopInfo
            What the step did.
        """
        ...


class ArmLoop(Protocol):
    """A joint controller of the cascade, called every ``dt`` seconds."""

    dt: float

    def reset(self) -> None:
        """Forget all internal state (as after construction)."""
        ...

    def __call__(
        self, t: float, state: State, ref: Reference, sig: CouplingSignals
    ) -> tuple[np.ndarray, LoopInfo]:
        """One arm step.

        Parameters
        ----------
        t : float
            Time, s.
        state : State
            The measured state.
        ref : Reference
            The scenario's reference at ``t``.
        sig : CouplingSignals
            This step's cross-coupling signals.

        Returns
        -------
        tau_arm : numpy.ndarray
            (n_l,) joint torques τ_arm, N·m.
        info : LoopInfo
            What the step did.
        """
        ...


class ReactionForceTerms(NamedTuple):
    """Reaction-force terms of eq. (11), body frame: f_rea = M_f f_z + f̄.

    Parameters
    ----------
    M_f : numpy.ndarray
        (3,) coefficient of f_z, dimensionless.
    f_bar : numpy.ndarray
        (3,) remaining force f̄, N.
    """

    M_f: np.ndarray
    f_bar: np.ndarray


#: ``(state, ddq, domega) -> (M_f, f_bar)``: where the outer loop's reaction-force terms come from.
ReactionForceFn = Callable[[State, np.ndarray, np.ndarray], ReactionForceTerms]
