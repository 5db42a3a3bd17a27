"""Scenario parameters: what a scenario file (TOML) states, validated into frozen dataclasses.

A scenario file::

    name = "paper-s1"            # registered scenarios: the registry key
    version = 1                  # bump when a number changes (records store name and version)
    description = "..."
    duration = 40.0              # s

    [initial]                    # initial true state (all optional; default: at rest, level, q = 0)
    pos = [0.0, 0.0, 1.0]        # m
    vel = [0.0, 0.0, 0.0]        # m/s
    euler = [0.0, 0.0, 0.0]      # rad
    omega = [0.0, 0.0, 0.0]      # rad/s
    q = [0.0, 0.0, 0.0]          # rad (one per joint)
    dq = [0.0, 0.0, 0.0]         # rad/s

    [uav]
    yaw = 0.0                    # psi_r, rad
    [uav.x]   # p(t) = offset + amplitude sin(frequency t + phase) + ramp_rate max(0, t - ramp_start)
    amplitude = 1.5              # m
    frequency = 0.3141592653589793   # rad/s
    phase = 0.0                  # rad
    offset = 0.0                 # m
    ramp_start = 0.0             # s
    ramp_rate = 0.0              # m/s
    [uav.y] ...  [uav.z] ...

    [joints]  # q_i(t) = 0 before start, then sign_i * amplitude * square((t - start) / period)
    amplitude = 0.33             # rad
    period = 5.0                 # s (first half +, second half -)
    signs = [1, -1, 1]
    start = 5.0                  # s

    [disturbances.wind]          # optional: plant wind (N, inertial, at the UAV CoM)
    mean = [0.0, 0.0, 0.0]
    gust_std = [0.0, 0.0, 0.0]
    gust_time_constant = 1.0     # s
    [disturbances.payload]       # optional: a grasp at the end effector
    mass = 0.2                   # kg
    time = 10.0                  # s
    [[disturbances.rotor_failures]]   # optional
    rotor = 0
    fraction = 0.3
    time = 20.0

Errors raise :class:`~aeromanip.params.ConfigError` naming the field, e.g. ``scenario.uav.x.frequency``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aeromanip.params import ConfigError
from aeromanip.plant.options import PayloadOptions, PlantOptions, RotorFailure, WindOptions
from aeromanip.types import State

__all__ = ["AxisMotion", "JointSteps", "InitialState", "Disturbances", "ScenarioSpec", "scenario_from_dict"]


def _num(
    d: Mapping[str, Any], key: str, path: str, default: float, *, positive: bool = False, nonneg: bool = False
) -> float:
    x = d.get(key, default)
    ok = isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))
    if ok and positive:
        ok = float(x) > 0.0
    if ok and nonneg:
        ok = float(x) >= 0.0
    if not ok:
        what = "a positive number" if positive else "a non-negative number" if nonneg else "a finite number"
        raise ConfigError(f"{path}.{key}", what, x)
    return float(x)


def _vec(d: Mapping[str, Any], key: str, path: str, n: int | None, default: Sequence[float] | None) -> tuple:
    x = d.get(key, default)
    if x is None:
        return ()
    if (
        not isinstance(x, Sequence)
        or isinstance(x, str)
        or (n is not None and len(x) != n)
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x)
    ):
        raise ConfigError(f"{path}.{key}", f"a list of {n if n is not None else 'n'} finite numbers", x)
    return tuple(float(v) for v in x)


def _tbl(d: Mapping[str, Any], key: str, path: str) -> Mapping[str, Any]:
    x = d.get(key, {})
    if not isinstance(x, Mapping):
        raise ConfigError(f"{path}.{key}", "a table", x)
    return x


def _only(d: Mapping[str, Any], allowed: set[str], path: str) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{path}.{unknown[0]}", f"one of the known keys {sorted(allowed)}", unknown[0])


@dataclass(frozen=True)
class AxisMotion:
    """One UAV axis: ``p(t) = c + A·sin(ω·t + φ) + v·max(0, t − t_0)``.

    c = offset, A = amplitude, ω = frequency, φ = phase, t_0 = ramp_start, v = ramp_rate. Every field
    defaults to 0 (the axis rests at 0).

    Attributes
    ----------
    amplitude : float
        A, m.
    frequency : float
        ω, rad/s (>= 0).
    phase : float
        φ, rad.
    offset : float
        c, m.
    ramp_start : float
        t_0, s (>= 0).
    ramp_rate : float
        v, m/s.
    """

    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    offset: float = 0.0
    ramp_start: float = 0.0
    ramp_rate: float = 0.0

    KEYS = frozenset({"amplitude", "frequency", "phase", "offset", "ramp_start", "ramp_rate"})

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> AxisMotion:
        """Read a ``[uav.x]``, ``[uav.y]`` or ``[uav.z]`` table; absent keys are 0.

        Parameters
        ----------
        d : mapping of str to object
            The axis's table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        AxisMotion
            The axis motion.

        Raises
        ------
        ConfigError
            A key is unknown or a value wrong; the message names the field.
        """
        _only(d, set(cls.KEYS), path)
        return cls(
            amplitude=_num(d, "amplitude", path, 0.0),
            frequency=_num(d, "frequency", path, 0.0, nonneg=True),
            phase=_num(d, "phase", path, 0.0),
            offset=_num(d, "offset", path, 0.0),
            ramp_start=_num(d, "ramp_start", path, 0.0, nonneg=True),
            ramp_rate=_num(d, "ramp_rate", path, 0.0),
        )


@dataclass(frozen=True)
class JointSteps:
    """Joint references: 0 before ``start``; then ``sign_i·amplitude`` for the first half of each
    ``period`` and ``−sign_i·amplitude`` for the second half.

    Attributes
    ----------
    amplitude : float
        Step amplitude, rad (default 0).
    period : float
        Period of the square wave, s (positive; default 1).
    signs : tuple of float
        (n_l,) sign of each joint, +1, −1 or 0; empty (the default): every joint at 0.
    start : float
        Time of the first step, s (>= 0; default 0).
    """

    amplitude: float = 0.0
    period: float = 1.0
    signs: tuple[float, ...] = ()
    start: float = 0.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> JointSteps:
        """Read the ``[joints]`` table; absent keys take the defaults.

        Parameters
        ----------
        d : mapping of str to object
            The ``[joints]`` table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        JointSteps
            The joint step references.

        Raises
        ------
        ConfigError
            A key is unknown or a value wrong; the message names the field.
        """
        _only(d, {"amplitude", "period", "signs", "start"}, path)
        signs = _vec(d, "signs", path, None, ())
        if any(s not in (-1.0, 0.0, 1.0) for s in signs):
            raise ConfigError(f"{path}.signs", "a list of 1, -1 or 0 (one per joint)", list(signs))
        return cls(
            amplitude=_num(d, "amplitude", path, 0.0),
            period=_num(d, "period", path, 1.0, positive=True),
            signs=signs,
            start=_num(d, "start", path, 0.0, nonneg=True),
        )


@dataclass(frozen=True)
class InitialState:
    """Initial true state; empty ``q``, ``dq`` mean zeros for every joint. Units as :class:`State`.

    Attributes
    ----------
    pos : tuple of float
        (3,) inertial position, m (default 0).
    vel : tuple of float
        (3,) inertial velocity, m/s (default 0).
    euler : tuple of float
        (3,) ZYX Euler angles (φ, θ, ψ), rad (default level).
    omega : tuple of float
        (3,) body rates, rad/s (default 0).
    q : tuple of float
        (n_l,) joint angles, rad; empty (the default): zeros.
    dq : tuple of float
        (n_l,) joint rates, rad/s; empty (the default): zeros.
    """

    pos: tuple[float, ...] = (0.0, 0.0, 0.0)
    vel: tuple[float, ...] = (0.0, 0.0, 0.0)
    euler: tuple[float, ...] = (0.0, 0.0, 0.0)
    omega: tuple[float, ...] = (0.0, 0.0, 0.0)
    q: tuple[float, ...] = ()
    dq: tuple[float, ...] = ()

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> InitialState:
        """Read the ``[initial]`` table; absent keys take the defaults.

        Parameters
        ----------
        d : mapping of str to object
            The ``[initial]`` table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        InitialState
            The initial state (joint vectors' lengths are checked by :meth:`state`).

        Raises
        ------
        ConfigError
            A key is unknown or a value wrong; the message names the field.
        """
        _only(d, {"pos", "vel", "euler", "omega", "q", "dq"}, path)
        z3 = (0.0, 0.0, 0.0)
        return cls(
            pos=_vec(d, "pos", path, 3, z3),
            vel=_vec(d, "vel", path, 3, z3),
            euler=_vec(d, "euler", path, 3, z3),
            omega=_vec(d, "omega", path, 3, z3),
            q=_vec(d, "q", path, None, ()),
            dq=_vec(d, "dq", path, None, ()),
        )

    def state(self, n_joints: int) -> State:
        """The initial :class:`State` for an arm of ``n_joints`` joints.

        Parameters
        ----------
        n_joints : int
            Number of arm joints.

        Returns
        -------
        State
            The state, with zero joint angles and rates where ``q``, ``dq`` are empty.

        Raises
        ------
        ConfigError
            ``q`` or ``dq`` has the wrong length.
        """
        for name in ("q", "dq"):
            v = getattr(self, name)
            if v and len(v) != n_joints:
                raise ConfigError(
                    f"scenario.initial.{name}", f"a list of {n_joints} numbers (one per joint)", v
                )
        zeros = np.zeros(n_joints)
        return State(
            pos=np.array(self.pos),
            vel=np.array(self.vel),
            euler=np.array(self.euler),
            omega=np.array(self.omega),
            q=np.array(self.q) if self.q else zeros,
            dq=np.array(self.dq) if self.dq else zeros,
        )


@dataclass(frozen=True)
class Disturbances:
    """Plant disturbances of a scenario (see :mod:`aeromanip.plant.options`); the default is none.

    Attributes
    ----------
    wind : WindOptions or None
        Wind at the UAV CoM (N, inertial); None: no wind.
    payload : PayloadOptions or None
        A grasp at the end effector; None: none.
    rotor_failures : tuple of RotorFailure
        Rotor thrust losses; empty: none.
    """

    wind: WindOptions | None = None
    payload: PayloadOptions | None = None
    rotor_failures: tuple[RotorFailure, ...] = ()

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> Disturbances:
        """Read the ``[disturbances]`` table: optional ``wind``, ``payload`` and ``rotor_failures``.

        Parameters
        ----------
        d : mapping of str to object
            The ``[disturbances]`` table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        Disturbances
            The disturbances.

        Raises
        ------
        ConfigError
            A key is unknown or a value wrong (a rotor failure's ``fraction`` outside [0, 1], options the
            plant rejects); the message names the field.
        """
        _only(d, {"wind", "payload", "rotor_failures"}, path)
        wind = payload = None
        try:
            if "wind" in d:
                w = _tbl(d, "wind", path)
                p = f"{path}.wind"
                _only(w, {"mean", "gust_std", "gust_time_constant", "update_dt"}, p)
                wind = WindOptions(
                    mean=_vec(w, "mean", p, 3, (0.0, 0.0, 0.0)),
                    gust_std=_vec(w, "gust_std", p, 3, (0.0, 0.0, 0.0)),
                    gust_time_constant=_num(w, "gust_time_constant", p, 1.0, positive=True),
                    update_dt=_num(w, "update_dt", p, 0.01, positive=True),
                )
            if "payload" in d:
                pl = _tbl(d, "payload", path)
                p = f"{path}.payload"
                _only(pl, {"mass", "time", "radius", "offset"}, p)
                payload = PayloadOptions(
                    mass=_num(pl, "mass", p, 0.0, positive=True),
                    time=_num(pl, "time", p, 0.0, nonneg=True),
                    radius=_num(pl, "radius", p, 0.0, nonneg=True),
                    offset=_vec(pl, "offset", p, 3, (0.0, 0.0, 0.0)),
                )
            failures = []
            raw = d.get("rotor_failures", [])
            if not isinstance(raw, Sequence) or isinstance(raw, str):
                raise ConfigError(f"{path}.rotor_failures", "an array of tables", raw)
            for i, f in enumerate(raw):
                p = f"{path}.rotor_failures[{i}]"
                if not isinstance(f, Mapping):
                    raise ConfigError(p, "a table", f)
                _only(f, {"rotor", "fraction", "time"}, p)
                rotor = f.get("rotor")
                if isinstance(rotor, bool) or not isinstance(rotor, int) or rotor < 0:
                    raise ConfigError(f"{p}.rotor", "a rotor index (integer >= 0)", rotor)
                fraction = _num(f, "fraction", p, 1.0, nonneg=True)
                if fraction > 1.0:
                    raise ConfigError(f"{p}.fraction", "the lost fraction of thrust, in [0, 1]", fraction)
                failures.append(
                    RotorFailure(rotor=rotor, fraction=fraction, time=_num(f, "time", p, 0.0, nonneg=True))
                )
        except ValueError as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(path, f"valid disturbances ({exc})", show_got=False) from None
        return cls(wind=wind, payload=payload, rotor_failures=tuple(failures))

    def plant_options(self, integrator: str | None = None) -> PlantOptions:
        """The plant options of these disturbances.

        Parameters
        ----------
        integrator : str or None, optional
            The plant's MuJoCo integrator; None: the configuration's.

        Returns
        -------
        PlantOptions
            Wind, payload, rotor failures and the integrator.
        """
        return PlantOptions(
            wind=self.wind, payload=self.payload, rotor_failures=self.rotor_failures, integrator=integrator
        )


@dataclass(frozen=True)
class ScenarioSpec:
    """A complete scenario: reference, duration, initial state and disturbances.

    Attributes
    ----------
    name : str
        Registry key (records store it).
    version : int
        Version, >= 1 (records store it).
    description : str
        One line.
    duration : float
        Simulated time, s.
    x : AxisMotion
        UAV motion along inertial x.
    y : AxisMotion
        UAV motion along inertial y.
    z : AxisMotion
        UAV motion along inertial z.
    yaw : float
        ψ_r, rad.
    joints : JointSteps
        Joint step references.
    initial : InitialState
        Initial true state.
    disturbances : Disturbances
        Plant disturbances.
    source : str
        Where it came from (registry or file path).
    raw : mapping of str to object
        The parsed TOML (stored in records' metadata; not compared between scenarios).
    """

    name: str
    version: int
    description: str
    duration: float
    x: AxisMotion
    y: AxisMotion
    z: AxisMotion
    yaw: float
    joints: JointSteps
    initial: InitialState
    disturbances: Disturbances
    source: str = "<dict>"
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def key(self) -> str:
        """``name@version``."""
        return f"{self.name}@{self.version}"

    def digest(self) -> str:
        """Hash of the scenario's parameters (identifies a scenario file's numbers in records).

        Returns
        -------
        str
            The first 16 hex digits of the SHA-256 of ``raw`` as sorted JSON.
        """
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def check_arm(self, n_joints: int) -> None:
        """Check that the joint signs and the initial joint state fit an arm of ``n_joints`` joints.

        Parameters
        ----------
        n_joints : int
            Number of arm joints.

        Raises
        ------
        ConfigError
            The joint signs or the initial ``q``, ``dq`` have another length (empty is allowed).
        """
        if self.joints.signs and len(self.joints.signs) != n_joints:
            raise ConfigError(
                "scenario.joints.signs",
                f"a list of {n_joints} signs (one per joint)",
                list(self.joints.signs),
            )
        self.initial.state(n_joints)


def scenario_from_dict(d: Mapping[str, Any], source: str = "<dict>") -> ScenarioSpec:
    """Validate a parsed scenario file.

    Parameters
    ----------
    d : mapping of str to object
        The parsed TOML document (the format of the module docstring).
    source : str, default "<dict>"
        Where it came from (registry or file path).

    Returns
    -------
    ScenarioSpec
        The scenario, ``raw`` a copy of ``d``.

    Raises
    ------
    ConfigError
        A key is unknown, a required one missing or a value wrong; the message names the field.
    """
    path = "scenario"
    if not isinstance(d, Mapping):
        raise ConfigError(path, "a table", d)
    _only(d, {"name", "version", "description", "duration", "initial", "uav", "joints", "disturbances"}, path)
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{path}.name", "a non-empty string", name)
    version = d.get("version", 1)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ConfigError(f"{path}.version", "an integer >= 1", version)
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"{path}.description", "a string", desc)
    uav = _tbl(d, "uav", path)
    _only(uav, {"x", "y", "z", "yaw"}, f"{path}.uav")
    axes = {k: AxisMotion.from_dict(_tbl(uav, k, f"{path}.uav"), f"{path}.uav.{k}") for k in ("x", "y", "z")}
    return ScenarioSpec(
        name=name,
        version=version,
        description=desc,
        duration=_num(d, "duration", path, 0.0, positive=True),
        yaw=_num(uav, "yaw", f"{path}.uav", 0.0),
        joints=JointSteps.from_dict(_tbl(d, "joints", path), f"{path}.joints"),
        initial=InitialState.from_dict(_tbl(d, "initial", path), f"{path}.initial"),
        disturbances=Disturbances.from_dict(_tbl(d, "disturbances", path), f"{path}.disturbances"),
        source=source,
        raw=dict(d),
        **axes,
    )
