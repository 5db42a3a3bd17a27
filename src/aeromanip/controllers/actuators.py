"""The actuator model every controller imposes: thrust range, body-torque box, joint-torque box.

A multirotor's body torque and collective thrust come from the same rotors, so how much torque a
controller may ask for depends on the thrust it leaves the rotors. :func:`actuator_limits` derives, from
the rotors and the arm of a configuration, the one set of limits every registered controller imposes:

* the collective thrust range ``[count T_min, count T_max]``;
* the body-torque box :func:`hover_torque_box` at the hover thrust m_total g: what every rotor can add or
  remove around an even share of that thrust without leaving its thrust range, less 20 % headroom for the
  thrust changes within a control period. It is a box the allocation reproduces exactly about hover (so a
  command inside it is the torque the rotors give), and the tube designs certify their loops over it;
* the joint-torque box of the joint motors.

:func:`midrange_torque_box` — what the rotors reach from the middle of their thrust range, with no thrust
left for anything else — is the rotors' full authority; the report states each box against it.

:class:`ActuatorLag` is the rotors' first-order lag over a held period, which the controllers that model it
(:func:`rotor_lag`) run on their own commands: the acting thrust is not measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aeromanip.params import Config, RotorParams

__all__ = [
    "ActuatorLag",
    "ActuatorLimits",
    "actuator_limits",
    "hover_torque_box",
    "midrange_torque_box",
    "rotor_lag",
]

#: Share of the hover torque box kept (the rest is headroom for thrust changes within a period).
TORQUE_FRACTION = 0.8


def hover_torque_box(rotors: RotorParams, thrust: float, fraction: float = TORQUE_FRACTION) -> np.ndarray:
    """Body torque the rotor layout can add at collective ``thrust``, per axis.

    Each rotor may move by δ = min(T_share − T_min, T_max − T_share) around the even share T_share =
    thrust / count without changing the collective thrust's feasibility; roll and pitch gain Σ|y_i| δ and
    Σ|x_i| δ, yaw k_m · count · δ.

    Parameters
    ----------
    rotors : the rotor layout and thrust limits.
    thrust : collective thrust, N.
    fraction : share of that torque kept (the rest is headroom for thrust changes within a period).

    Returns
    -------
    numpy.ndarray : (3,) half-widths of the symmetric torque box (roll, pitch, yaw), N·m.
    """
    share = thrust / rotors.count
    delta = max(0.0, min(share - rotors.thrust_min, rotors.thrust_max - share))
    pos = rotors.positions
    return (
        fraction
        * delta
        * np.array([np.abs(pos[:, 1]).sum(), np.abs(pos[:, 0]).sum(), rotors.yaw_coefficient * rotors.count])
    )


def midrange_torque_box(rotors: RotorParams) -> np.ndarray:
    """Body torque reachable with every rotor centred in its thrust range and moved by at most half of it.

    ``½ (T_max − T_min) Σ_i |a_i|`` with a_i = (y_i, −x_i, s_i k_m) the rotor's torque per newton. Larger
    commands are not reachable at a mid-range collective; the allocator saturates what remains.

    Parameters
    ----------
    rotors : the rotor layout and thrust limits.

    Returns
    -------
    numpy.ndarray : (3,) half-widths of the symmetric torque box (roll, pitch, yaw), N·m.
    """
    P = rotors.positions
    per_newton = np.abs(np.column_stack([P[:, 1], -P[:, 0], rotors.spins * rotors.yaw_coefficient]))
    return 0.5 * (rotors.thrust_max - rotors.thrust_min) * per_newton.sum(axis=0)


@dataclass(frozen=True)
class ActuatorLimits:
    """The limits every controller imposes, and what the rotors could produce.

    Parameters
    ----------
    f_z : (min, max) collective thrust, N.
    tau : (3,) half-widths of the symmetric body-torque box (roll, pitch, yaw), N·m.
    tau_arm : (n,) half-widths of the symmetric joint-torque box, N·m.
    rotor_thrust : (min, max) thrust of one rotor, N (for controllers that command rotor thrusts).
    tau_authority : (3,) the rotors' full torque authority about mid-range thrust, N·m
        (:func:`midrange_torque_box`).
    inputs : what the controller commands: ``"wrench"`` (f_z and τ within the boxes above, allocated to the
        rotors by the plant) or ``"rotor thrusts"`` (each within ``rotor_thrust``: the torque it may ask
        for is the rotors' whole authority, less what the thrust needs).
    """

    f_z: tuple[float, float]
    tau: np.ndarray
    tau_arm: np.ndarray
    rotor_thrust: tuple[float, float]
    tau_authority: np.ndarray
    inputs: str = "wrench"

    def to_json(self) -> dict[str, list[list[float]]]:
        """The ``actuator_limits`` entry of a record's metadata: ``[min..], [max..]`` per input."""
        return {
            "f_z": [[self.f_z[0]], [self.f_z[1]]],
            "tau": [(-self.tau).tolist(), self.tau.tolist()],
            "tau_arm": [(-self.tau_arm).tolist(), self.tau_arm.tolist()],
            "rotor_thrust": [[self.rotor_thrust[0]], [self.rotor_thrust[1]]],
            "tau_authority": [(-self.tau_authority).tolist(), self.tau_authority.tolist()],
            "inputs": self.inputs,
        }


def actuator_limits(cfg: Config) -> ActuatorLimits:
    """The actuator limits of ``cfg``'s UAM (see the module docstring for the choice of box).

    Parameters
    ----------
    cfg : configuration (rotors, arm, masses, gravity).

    Returns
    -------
    ActuatorLimits : the limits.
    """
    uam = cfg.uam
    rotors = uam.uav.rotors
    return ActuatorLimits(
        f_z=(rotors.count * rotors.thrust_min, rotors.count * rotors.thrust_max),
        tau=hover_torque_box(rotors, uam.m_total * uam.gravity, TORQUE_FRACTION),
        tau_arm=np.asarray(uam.arm.torque_limits, float),
        rotor_thrust=(rotors.thrust_min, rotors.thrust_max),
        tau_authority=midrange_torque_box(rotors),
    )


@dataclass(frozen=True)
class ActuatorLag:
    """A first-order lag over one period of a held command, exactly.

    With τ_a the actual and τ_c the commanded value (a rotor's thrust, or the torque they give), after
    dt: τ_a⁺ = a τ_a + (1 − a) τ_c, and the mean over the period is c τ_a + (1 − c) τ_c.

    Attributes
    ----------
    a : float
        exp(−dt/T), the share of τ_a left after one period.
    c : float
        (T/dt)(1 − a), the share of the period's mean carried by τ_a.
    """

    a: float
    c: float

    @classmethod
    def of(cls, time_constant: float, dt: float) -> ActuatorLag | None:
        """The lag of time constant ``time_constant`` over ``dt``.

        Parameters
        ----------
        time_constant : float
            The lag's time constant T, s; 0 (or less) for no lag.
        dt : float
            The period, s.

        Returns
        -------
        ActuatorLag or None
            The lag; None for no lag.
        """
        if time_constant <= 0.0:
            return None
        a = math.exp(-dt / time_constant)
        return cls(a=a, c=time_constant / dt * (1.0 - a))

    def command_for_mean(self, mean: np.ndarray, actual: np.ndarray) -> np.ndarray:
        """The command whose period mean is ``mean`` from ``actual``: (mean − c τ_a) / (1 − c).

        Parameters
        ----------
        mean : numpy.ndarray
            The wanted mean over the period, any shape.
        actual : numpy.ndarray
            τ_a at the start of the period, the same shape.

        Returns
        -------
        numpy.ndarray
            τ_c, the same shape.
        """
        return (mean - self.c * actual) / (1.0 - self.c)

    def step(self, actual: np.ndarray, command: np.ndarray) -> np.ndarray:
        """τ_a after one period of ``command`` held from ``actual``: a τ_a + (1 − a) τ_c.

        Parameters
        ----------
        actual : numpy.ndarray
            τ_a at the start of the period, any shape.
        command : numpy.ndarray
            τ_c, the same shape.

        Returns
        -------
        numpy.ndarray
            τ_a⁺, the same shape.
        """
        return self.a * actual + (1.0 - self.a) * command


def rotor_lag(cfg: Config, dt: float, enabled: bool | None = None) -> ActuatorLag | None:
    """The rotors' lag over a held period ``dt`` that a controller models, None for none.

    None as well for a plant without rotors (``sim.mode = "wrench"``: the wrench is applied exactly).

    Parameters
    ----------
    cfg : Config
        Configuration: the rotors' time constant, ``sim.mode`` and ``controller.actuator_lag``.
    dt : float
        The period a command is held, s.
    enabled : bool, optional
        Whether to model the lag; None: ``controller.actuator_lag``.

    Returns
    -------
    ActuatorLag or None
        The lag, or None.
    """
    if not (cfg.controller.actuator_lag if enabled is None else enabled) or cfg.sim.mode == "wrench":
        return None
    return ActuatorLag.of(cfg.uam.uav.rotors.time_constant, dt)
