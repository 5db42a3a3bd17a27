"""Options of the plant that are not UAM parameters: disturbances and the initial rotor state.

All are frozen dataclasses; the default :class:`PlantOptions` is the undisturbed plant. Random parts
(gusts; sensor noise, whose standard deviations are ``SimParams.noise_*``) draw from the seed given to
:meth:`aeromanip.plant.Plant.reset`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["WindOptions", "PayloadOptions", "RotorFailure", "PlantOptions"]


def _vec3(x: object, name: str) -> np.ndarray:
    a = np.array(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {x!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class WindOptions:
    """Wind as a force on the UAV body at its CoM, inertial frame.

    The force is ``mean + g(t)``; each component of the gust ``g`` is a first-order Gauss-Markov process
    (a Dryden-like low-pass filtered white noise), stationary with standard deviation ``gust_std`` and
    correlation time ``gust_time_constant``. It is sampled exactly (``g <- a g + sqrt(1 - a^2) std n``,
    ``a = exp(-update_dt / gust_time_constant)``) every ``update_dt`` and held in between.

    Attributes
    ----------
    mean : numpy.ndarray
        (3,) constant force, N.
    gust_std : numpy.ndarray
        (3,) stationary standard deviation of the gust force per axis, N.
    gust_time_constant : float
        Correlation time of the gusts, s.
    update_dt : float
        Gust sample period, s (rounded to a whole number of physics steps, at least one).
    """

    mean: np.ndarray = field(default_factory=lambda: _vec3((0.0, 0.0, 0.0), "mean"))
    gust_std: np.ndarray = field(default_factory=lambda: _vec3((0.0, 0.0, 0.0), "gust_std"))
    gust_time_constant: float = 1.0
    update_dt: float = 0.01

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _vec3(self.mean, "wind.mean"))
        object.__setattr__(self, "gust_std", _vec3(self.gust_std, "wind.gust_std"))
        if np.any(self.gust_std < 0.0):
            raise ValueError(f"wind.gust_std: expected non-negative numbers (N), got {self.gust_std}")
        if not self.gust_time_constant > 0.0:
            raise ValueError(
                f"wind.gust_time_constant: expected a positive number (s), got {self.gust_time_constant}"
            )
        if not self.update_dt > 0.0:
            raise ValueError(f"wind.update_dt: expected a positive number (s), got {self.update_dt}")


@dataclass(frozen=True)
class PayloadOptions:
    """A payload grasped by the end effector (tip of the last link) at ``time``.

    Attributes
    ----------
    mass : float
        Mass, kg.
    time : float
        Grasp time, s (takes effect at the first physics step at or after it).
    radius : float
        The payload is a solid sphere of this radius centred at the tip, m (0: a point mass).
    offset : numpy.ndarray
        (3,) payload centre relative to the tip, in the last link's frame, m.
    """

    mass: float
    time: float = 0.0
    radius: float = 0.0
    offset: np.ndarray = field(default_factory=lambda: _vec3((0.0, 0.0, 0.0), "offset"))

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _vec3(self.offset, "payload.offset"))
        if not self.mass > 0.0:
            raise ValueError(f"payload.mass: expected a positive number (kg), got {self.mass}")
        if self.radius < 0.0 or self.time < 0.0:
            raise ValueError("payload.radius and payload.time: expected non-negative numbers")


@dataclass(frozen=True)
class RotorFailure:
    """Rotor ``rotor`` loses ``fraction`` of its thrust (and drag torque) from ``time`` on.

    Attributes
    ----------
    rotor : int
        Rotor index (0-based, order of ``RotorParams.positions``).
    fraction : float
        Lost fraction in [0, 1] (1: the rotor stops producing thrust).
    time : float
        Time of the failure, s (takes effect at the first physics step at or after it).
    """

    rotor: int
    fraction: float
    time: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"rotor_failure.fraction: expected a number in [0, 1], got {self.fraction}")
        if self.rotor < 0 or self.time < 0.0:
            raise ValueError("rotor_failure.rotor and rotor_failure.time: expected non-negative numbers")


@dataclass(frozen=True)
class PlantOptions:
    """Everything about the plant that is not a UAM parameter.

    Attributes
    ----------
    wind : WindOptions or None
        Wind force model, or None (no wind).
    payload : PayloadOptions or None
        A grasp, or None.
    rotor_failures : tuple of RotorFailure
        Rotor thrust losses, applied at their times.
    initial_thrust : {"hover", "zero"}
        Rotor state after :meth:`Plant.reset` when no thrusts are given: ``"hover"`` (actual and commanded
        thrust = allocation of f_z = m_total g, tau = 0, so a UAM reset at rest starts trimmed) or
        ``"zero"``.
    integrator : {"RK4", "implicitfast"} or None
        MuJoCo integrator, ``"RK4"`` (4th order) or ``"implicitfast"`` (1st order, about 3.5x faster);
        None (default): ``cfg.sim.integrator``. The motor lag is the exact discretisation under both.
    """

    wind: WindOptions | None = None
    payload: PayloadOptions | None = None
    rotor_failures: tuple[RotorFailure, ...] = ()
    initial_thrust: str = "hover"
    integrator: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotor_failures", tuple(self.rotor_failures))
        if self.initial_thrust not in ("hover", "zero"):
            raise ValueError(f"initial_thrust: expected 'hover' or 'zero', got {self.initial_thrust!r}")
        if self.integrator not in (None, "RK4", "implicitfast"):
            raise ValueError(f"integrator: expected 'RK4' or 'implicitfast', got {self.integrator!r}")
