"""Validated parameter models of the UAM, its plant, its controllers and the simulation.

Every model is a frozen dataclass whose vectors are read-only ``numpy`` arrays. Models are built
from plain dictionaries (parsed TOML) by :func:`aeromanip.config.load_config`; any wrong field raises
:class:`ConfigError`, whose message names the field and what is expected, e.g.::

    uam.arm.links[1].mass: expected a positive number (kg), got -1.0

Units are SI throughout (kg, m, s, N, N·m, rad).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

__all__ = [
    "ConfigError",
    "LinkParams",
    "ArmParams",
    "RotorParams",
    "UAVParams",
    "UAMParams",
    "TranslationMPCParams",
    "TubeMPCParams",
    "ControllerParams",
    "TubeDesignParams",
    "GeometricParams",
    "SimParams",
    "Config",
]


class ConfigError(ValueError):
    """A configuration field is wrong; the message names the field and what is expected."""

    def __init__(self, field_path: str, expected: str, got: Any = None, *, show_got: bool = True):
        self.field = field_path
        self.expected = expected
        msg = f"{field_path}: expected {expected}"
        if show_got:
            msg += f", got {got!r}"
        super().__init__(msg)


# ----------------------------------------------------------------------------------------------
# Field readers: each takes the raw mapping, the key, and the dotted path used in error messages.
# ----------------------------------------------------------------------------------------------
_MISSING = object()


def _get(d: Mapping[str, Any], key: str, path: str, default: Any = _MISSING) -> Any:
    if key in d:
        return d[key]
    if default is _MISSING:
        raise ConfigError(f"{path}.{key}" if path else key, "this field (it is required)", show_got=False)
    return default


def _number(x: Any, path: str, *, positive: bool = False, nonneg: bool = False, unit: str = "") -> float:
    what = "a positive number" if positive else "a non-negative number" if nonneg else "a finite number"
    what += f" ({unit})" if unit else ""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ConfigError(path, what, x)
    v = float(x)
    if not math.isfinite(v) or (positive and v <= 0.0) or (nonneg and v < 0.0):
        raise ConfigError(path, what, x)
    return v


def _integer(x: Any, path: str, *, minimum: int = 1) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < minimum:
        raise ConfigError(path, f"an integer >= {minimum}", x)
    return int(x)


def _vector(
    x: Any, path: str, n: int, *, positive: bool = False, nonneg: bool = False, unit: str = ""
) -> np.ndarray:
    what = f"a list of {n} {'positive ' if positive else 'non-negative ' if nonneg else ''}numbers"
    what += f" ({unit})" if unit else ""
    if not isinstance(x, Sequence) or isinstance(x, str) or len(x) != n:
        raise ConfigError(path, what, x)
    out = np.array([_number(v, f"{path}[{i}]", positive=positive, nonneg=nonneg) for i, v in enumerate(x)])
    out.setflags(write=False)
    return out


def _unit_vector(x: Any, path: str) -> np.ndarray:
    v = _vector(x, path, 3)
    norm = float(np.linalg.norm(v))
    if abs(norm - 1.0) > 1e-9:
        raise ConfigError(path, "a unit vector of 3 numbers (norm 1)", list(x))
    return v


def _diag(x: Any, path: str, n: int, *, positive: bool = True) -> np.ndarray:
    """A diagonal weight: a scalar (times identity) or a list of ``n`` entries."""
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        v = np.full(n, _number(x, path, positive=positive, nonneg=not positive))
        v.setflags(write=False)
        return v
    return _vector(x, path, n, positive=positive, nonneg=not positive)


def _reject_unknown(d: Mapping[str, Any], allowed: set[str], path: str) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise ConfigError(where, f"one of the known keys {sorted(allowed)}", unknown[0])


def _table(x: Any, path: str) -> Mapping[str, Any]:
    if not isinstance(x, Mapping):
        raise ConfigError(path, "a table", x)
    return x


def _ro(a: Any) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


# ----------------------------------------------------------------------------------------------
# UAM
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinkParams:
    """One arm link and the joint that moves it.

    Attributes
    ----------
    joint_axis : (3,) unit vector of the revolute joint in the parent frame (parent of link 1 = UAV body).
    joint_pos : (3,) joint origin in the parent frame, m (link 1: the mount point on the UAV).
    mass : kg.
    com : (3,) link CoM in the link frame, m. The link frame is the parent frame translated to
        ``joint_pos`` and rotated by q about ``joint_axis``.
    inertia : (3,) principal moments about the CoM along the link-frame axes, kg·m².
    tip : (3,) far end of the link in the link frame, m (next joint / end effector; visuals).
    torque_limit : joint motor limit, N·m.
    q_min, q_max : joint angle bounds, rad.  dq_max : joint rate bound, rad/s.
    """

    joint_axis: np.ndarray
    joint_pos: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    tip: np.ndarray
    torque_limit: float = 5.0
    q_min: float = -2.0
    q_max: float = 2.0
    dq_max: float = 6.0

    KEYS = frozenset(
        {
            "joint_axis",
            "joint_pos",
            "mass",
            "com",
            "inertia",
            "tip",
            "torque_limit",
            "q_min",
            "q_max",
            "dq_max",
        }
    )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> LinkParams:
        d = _table(d, path)
        _reject_unknown(d, set(cls.KEYS), path)
        com = _vector(_get(d, "com", path), f"{path}.com", 3, unit="m")
        q_min = _number(d.get("q_min", -2.0), f"{path}.q_min", unit="rad")
        q_max = _number(d.get("q_max", 2.0), f"{path}.q_max", unit="rad")
        if q_max <= q_min:
            raise ConfigError(f"{path}.q_max", f"a number greater than q_min = {q_min} (rad)", q_max)
        return cls(
            joint_axis=_unit_vector(_get(d, "joint_axis", path), f"{path}.joint_axis"),
            joint_pos=_vector(_get(d, "joint_pos", path), f"{path}.joint_pos", 3, unit="m"),
            mass=_number(_get(d, "mass", path), f"{path}.mass", positive=True, unit="kg"),
            com=com,
            inertia=_vector(_get(d, "inertia", path), f"{path}.inertia", 3, positive=True, unit="kg m^2"),
            tip=_vector(d["tip"], f"{path}.tip", 3, unit="m") if "tip" in d else _ro(2.0 * com),
            torque_limit=_number(
                d.get("torque_limit", 5.0), f"{path}.torque_limit", positive=True, unit="N m"
            ),
            q_min=q_min,
            q_max=q_max,
            dq_max=_number(d.get("dq_max", 6.0), f"{path}.dq_max", positive=True, unit="rad/s"),
        )


@dataclass(frozen=True)
class ArmParams:
    """The serial arm, links ordered from base to tip."""

    links: tuple[LinkParams, ...]

    @property
    def n(self) -> int:
        """Number of joints n_l."""
        return len(self.links)

    @property
    def mass(self) -> float:
        """Total arm mass, kg."""
        return float(sum(link.mass for link in self.links))

    @property
    def torque_limits(self) -> np.ndarray:
        """(n,) joint torque limits, N·m."""
        return np.array([link.torque_limit for link in self.links])

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> ArmParams:
        d = _table(d, path)
        _reject_unknown(d, {"links"}, path)
        links = _get(d, "links", path)
        if not isinstance(links, Sequence) or isinstance(links, str) or len(links) == 0:
            raise ConfigError(f"{path}.links", "a non-empty array of link tables ([[uam.arm.links]])", links)
        return cls(tuple(LinkParams.from_dict(lk, f"{path}.links[{i}]") for i, lk in enumerate(links)))


@dataclass(frozen=True)
class RotorParams:
    """Rotor layout and actuator model of the multirotor (assumed values, the paper gives none).

    Attributes
    ----------
    count : number of rotors, evenly spaced on a circle in the body x-y plane.
    arm_length : distance of each rotor from the body z axis, m.
    first_angle : azimuth of rotor 0 from body x, rad (0.0: rotor 0 on the x axis).
    height : rotor plane height above the body origin, m.
    yaw_coefficient : k_m, yaw drag torque per unit thrust, N·m/N; rotor i adds s_i·k_m·T_i about body z.
    thrust_min, thrust_max : per-rotor thrust limits, N.
    time_constant : first-order motor lag from commanded to actual thrust, s.
    """

    count: int = 6
    arm_length: float = 0.4
    first_angle: float = 0.0
    height: float = 0.05
    yaw_coefficient: float = 0.016
    thrust_min: float = 0.0
    thrust_max: float = 25.0
    time_constant: float = 0.02

    @property
    def spins(self) -> np.ndarray:
        """(count,) spin direction s_i = +1 (counter-clockwise seen from above) or -1, alternating."""
        return np.array([1.0 if i % 2 == 0 else -1.0 for i in range(self.count)])

    @property
    def positions(self) -> np.ndarray:
        """(count, 3) rotor hub positions in the body frame, m."""
        ang = self.first_angle + 2.0 * np.pi * np.arange(self.count) / self.count
        return np.column_stack(
            [self.arm_length * np.cos(ang), self.arm_length * np.sin(ang), np.full(self.count, self.height)]
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> RotorParams:
        d = _table(d, path)
        _reject_unknown(d, {f.name for f in fields(cls)}, path)
        dflt = cls()
        count = _integer(d.get("count", dflt.count), f"{path}.count", minimum=4)
        if count % 2:
            raise ConfigError(f"{path}.count", "an even number of rotors (spins alternate)", count)
        tmin = _number(d.get("thrust_min", dflt.thrust_min), f"{path}.thrust_min", nonneg=True, unit="N")
        tmax = _number(d.get("thrust_max", dflt.thrust_max), f"{path}.thrust_max", positive=True, unit="N")
        if tmax <= tmin:
            raise ConfigError(f"{path}.thrust_max", f"a number greater than thrust_min = {tmin} (N)", tmax)
        return cls(
            count=count,
            arm_length=_number(
                d.get("arm_length", dflt.arm_length), f"{path}.arm_length", positive=True, unit="m"
            ),
            first_angle=_number(d.get("first_angle", dflt.first_angle), f"{path}.first_angle", unit="rad"),
            height=_number(d.get("height", dflt.height), f"{path}.height", unit="m"),
            yaw_coefficient=_number(
                d.get("yaw_coefficient", dflt.yaw_coefficient),
                f"{path}.yaw_coefficient",
                positive=True,
                unit="N m per N",
            ),
            thrust_min=tmin,
            thrust_max=tmax,
            time_constant=_number(
                d.get("time_constant", dflt.time_constant), f"{path}.time_constant", nonneg=True, unit="s"
            ),
        )


@dataclass(frozen=True)
class UAVParams:
    """The multirotor body: mass, kg; principal inertia about its CoM (= body origin), kg·m²; rotors."""

    mass: float
    inertia: np.ndarray
    rotors: RotorParams = field(default_factory=RotorParams)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> UAVParams:
        d = _table(d, path)
        _reject_unknown(d, {"mass", "inertia", "rotors"}, path)
        return cls(
            mass=_number(_get(d, "mass", path), f"{path}.mass", positive=True, unit="kg"),
            inertia=_vector(_get(d, "inertia", path), f"{path}.inertia", 3, positive=True, unit="kg m^2"),
            rotors=RotorParams.from_dict(d.get("rotors", {}), f"{path}.rotors"),
        )


@dataclass(frozen=True)
class UAMParams:
    """The whole aerial manipulator: gravity (m/s², acts along -z of the inertial frame), UAV, arm."""

    gravity: float
    uav: UAVParams
    arm: ArmParams

    @property
    def m_uav(self) -> float:
        """UAV body mass, kg (the m of eqs. 3a, 5a, 12a and of the LMPC model)."""
        return self.uav.mass

    @property
    def m_total(self) -> float:
        """Total UAM mass, kg (the m of the paper's base acceleration f_z/m)."""
        return self.uav.mass + self.arm.mass

    @property
    def n_joints(self) -> int:
        return self.arm.n

    def structure_hash(self) -> str:
        """Hash of every number the symbolic model bakes in (cache key of generated code)."""
        payload = json.dumps(_jsonable(asdict(self.arm)) | {"m_uav": self.m_uav, "I": list(self.uav.inertia)})
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str = "uam") -> UAMParams:
        d = _table(d, path)
        _reject_unknown(d, {"gravity", "uav", "arm"}, path)
        return cls(
            gravity=_number(d.get("gravity", 9.81), f"{path}.gravity", positive=True, unit="m/s^2"),
            uav=UAVParams.from_dict(_get(d, "uav", path), f"{path}.uav"),
            arm=ArmParams.from_dict(_get(d, "arm", path), f"{path}.arm"),
        )


# ----------------------------------------------------------------------------------------------
# Controllers and simulation
# ----------------------------------------------------------------------------------------------
def _simple_fields(cls: type, d: Mapping[str, Any], path: str, spec: dict[str, Any]) -> dict[str, Any]:
    """Read the scalar/diagonal fields of a flat controller table. ``spec`` maps name -> reader."""
    d = _table(d, path)
    _reject_unknown(d, set(spec), path)
    dflt = cls()
    return {
        name: (reader(d[name], f"{path}.{name}") if name in d else getattr(dflt, name))
        for name, reader in spec.items()
    }


@dataclass(frozen=True)
class TranslationMPCParams:
    """Translational LMPC, eqs. (13)-(18) and Table II.

    Q : (12,) diagonal state weight of the Δ-augmented state (paper: 10·I_12).
    R : (3,) diagonal weight of Δu (paper: 0.1·I_3).
    vel_max : |ẋ|,|ẏ|,|ż| bound, m/s.  tilt_max : bound on the tilt of the commanded force, rad.
    accel_max : bound on the horizontal commanded specific force |u_x|,|u_y|/m, m/s².
    """

    horizon: int = 8
    dt: float = 0.05
    Q: np.ndarray = field(default_factory=lambda: _ro(np.full(12, 10.0)))
    R: np.ndarray = field(default_factory=lambda: _ro(np.full(3, 0.1)))
    vel_max: float = 4.0
    tilt_max: float = 0.6

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> TranslationMPCParams:
        return cls(
            **_simple_fields(
                cls,
                d,
                path,
                {
                    "horizon": lambda x, p: _integer(x, p),
                    "dt": lambda x, p: _number(x, p, positive=True, unit="s"),
                    "Q": lambda x, p: _diag(x, p, 12, positive=False),
                    "R": lambda x, p: _diag(x, p, 3),
                    "vel_max": lambda x, p: _number(x, p, positive=True, unit="m/s"),
                    "tilt_max": lambda x, p: _number(x, p, positive=True, unit="rad"),
                },
            )
        )


@dataclass(frozen=True)
class TubeMPCParams:
    """A tube-based LPV-MPC (attitude: eqs. 22-38; arm: eqs. 39-48).

    Q, R, P : diagonal weights of the state, input and terminal state (P: see DESIGN.md §4,
        the design may replace it by the DARE solution and reports which it used).
    state_max : (n_x,) symmetric state box |x_i| <= state_max_i (rad/s for rates; rad for angles).
    input_max : (n_u,) symmetric input box, N·m; ``None`` means: from the actuator limits.
    ancillary_R_scale : the ancillary gain K of the tube is the LQR gain of (Q, ancillary_R_scale·R);
        the MPC's cost keeps R (> 0; 1: Table II's weights for K too).
    terminal_rate_weight : arm only. None: the terminal set's law is the ancillary K. A number: the
        computed-torque law K_f(θ) with A(θ) + B(θ) K_f(θ) = A_cl, A_cl the symplectic double integrator
        under the LQR gain of (diag(Q_q, this weight on the joint rates), R) (> 0; docs/controllers.md).
    """

    horizon: int = 4
    dt: float = 0.025
    Q: np.ndarray = field(default_factory=lambda: _ro(np.full(3, 15.0)))
    R: np.ndarray = field(default_factory=lambda: _ro(np.full(3, 0.01)))
    P: np.ndarray = field(default_factory=lambda: _ro(np.full(3, 15.0)))
    state_max: np.ndarray = field(default_factory=lambda: _ro(np.full(3, 3.0)))
    ancillary_R_scale: float = 1.0
    terminal_rate_weight: float | None = None

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str, n_x: int, n_u: int) -> TubeMPCParams:
        return cls(
            **_simple_fields(
                cls,
                d,
                path,
                {
                    "horizon": lambda x, p: _integer(x, p),
                    "dt": lambda x, p: _number(x, p, positive=True, unit="s"),
                    "Q": lambda x, p: _diag(x, p, n_x, positive=False),
                    "R": lambda x, p: _diag(x, p, n_u),
                    "P": lambda x, p: _diag(x, p, n_x),
                    "state_max": lambda x, p: _diag(x, p, n_x),
                    "ancillary_R_scale": lambda x, p: _number(x, p, positive=True),
                    "terminal_rate_weight": lambda x, p: _number(x, p, positive=True),
                },
            )
        )


@dataclass(frozen=True)
class GeometricParams:
    """Gains of the ``geometric`` baseline (SE(3) attitude controller, computed-torque PD arm).

    All gains are normalised by the inertia they act on, so they read as closed-loop poles:
    attitude ``τ = J(-k_R e_R - k_ω e_ω) + ...`` and arm ``τ_arm = M(q̈_r + K_d ė + K_p e) + C q̇ + G``.

    k_R : (3,) attitude stiffness per unit inertia, 1/s² (roll, pitch, yaw).
    k_omega : (3,) body-rate damping per unit inertia, 1/s.
    arm_kp : (n_l,) joint stiffness, 1/s².  arm_kd : (n_l,) joint damping, 1/s.
    attitude_gain : K_η of this cascade's attitude reference, 1/s (the MPC cascades use
        ``controller.attitude_gain``): k_R and k_ω were chosen with it (attitude poles at 9.6 rad/s,
        ζ = 0.63), and at 10 1/s this baseline diverges on ``paper-s2`` (docs/controllers.md).
    """

    k_R: np.ndarray = field(default_factory=lambda: _ro([20.0, 20.0, 20.0]))
    k_omega: np.ndarray = field(default_factory=lambda: _ro([12.0, 12.0, 12.0]))
    arm_kp: np.ndarray = field(default_factory=lambda: _ro([64.0, 64.0, 64.0]))
    arm_kd: np.ndarray = field(default_factory=lambda: _ro([16.0, 16.0, 16.0]))
    attitude_gain: float = 6.0

    @classmethod
    def default(cls, n_joints: int) -> GeometricParams:
        """The default gains for an arm of ``n_joints`` joints."""
        return cls.from_dict({}, "controller.geometric", n_joints)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str, n_joints: int) -> GeometricParams:
        d = _table(d, path)
        _reject_unknown(d, {"k_R", "k_omega", "arm_kp", "arm_kd", "attitude_gain"}, path)
        dflt = cls()

        def read(name: str, n: int, default: Any) -> np.ndarray:
            # A scalar (same gain on every axis/joint) or one positive gain per axis/joint.
            return _diag(d.get(name, default), f"{path}.{name}", n)

        return cls(
            k_R=read("k_R", 3, list(dflt.k_R)),
            k_omega=read("k_omega", 3, list(dflt.k_omega)),
            arm_kp=read("arm_kp", n_joints, float(dflt.arm_kp[0])),
            arm_kd=read("arm_kd", n_joints, float(dflt.arm_kd[0])),
            attitude_gain=_number(
                d.get("attitude_gain", dflt.attitude_gain), f"{path}.attitude_gain", positive=True, unit="1/s"
            ),
        )


@dataclass(frozen=True)
class TubeDesignParams:
    """Offline design of the tube LPV-MPCs (DESIGN.md §4): the operating envelope and rate bounds.

    The envelope is the box of scheduling signals the design samples (parameter box, Schur check,
    terminal weight, rate bounds) and over which the disturbance sets W(i|k) bound the states and
    inputs. The rates bound how fast each scheduling signal may change; through sampled Jacobians
    they give the parameter-rate bounds Δθ̄ (times ``margin``).

    omega : |p|, |q|, |r| envelope, rad/s.  q : |q_i| envelope, rad (0.6 covers paper-s2's 0.55 rad
        steps; at 1.0 the arm's input gain M⁻¹ varies 4x and no single ancillary gain is Schur on all
        samples).  dq : |q̇_i| envelope, rad/s.
    domega : |ω̇| envelope, rad/s².  f_z : (min, max) thrust envelope as multiples of m_total·g.
    rate_omega : |ω̇| bound for Δω, rad/s².  rate_q : |q̇| bound for Δq, rad/s.
    rate_dq : |q̈| bound for Δq̇, rad/s².  rate_domega : |ω̈| bound for Δω̇, rad/s³.
    rate_f_z : |ḟ_z| bound, N/s.  margin : factor on the sampled rate bounds (>= 1).
    ddq_error : bound on the error of the q̈ at which the attitude's τ̄ is evaluated (the arm's plan),
        rad/s² (assumed).
    domega_error : bound on the error of the ω̇ at which the arm's T is evaluated (the attitude's plan),
        rad/s² (assumed).
    The default rates are the 99th percentiles of the measured signals of the ``geometric`` cascade on
    ``paper-s1`` (|ω̇| 16.7 rad/s², |q̇| 1.85 rad/s, |q̈| 22.7 rad/s², |ω̈| 564 rad/s³, |ḟ_z| 17.8 N/s;
    the maxima are 2-3x higher: the joint square waves are steps).
    samples : number of parameter samples of the design.  input_fraction : share of the actuator box
        the terminal set may use (the rest is left for the per-step offsets τ̄, T).
    check_samples : further envelope samples (own seed, every other one at a corner of the envelope) at
        which the ancillary gain must be Schur, the terminal weight satisfy Definition 1 (49) and the
        terminal set be invariant too; they shape nothing else (parameter box, rate bounds).
    """

    omega: float = 1.5
    q: float = 0.6
    dq: float = 3.0
    domega: float = 20.0
    f_z: tuple[float, float] = (0.6, 1.6)
    rate_omega: float = 20.0
    rate_q: float = 2.0
    rate_dq: float = 25.0
    rate_domega: float = 600.0
    rate_f_z: float = 20.0
    ddq_error: float = 10.0
    domega_error: float = 10.0
    margin: float = 1.2
    samples: int = 400
    input_fraction: float = 0.5
    check_samples: int = 4000

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> TubeDesignParams:
        d = _table(d, path)
        names = {f.name for f in fields(cls)}
        _reject_unknown(d, names, path)
        dflt = cls()
        kw: dict[str, Any] = {}
        for name in names - {"f_z", "samples", "check_samples"}:
            kw[name] = _number(d.get(name, getattr(dflt, name)), f"{path}.{name}", positive=True)
        if kw["margin"] < 1.0:
            raise ConfigError(f"{path}.margin", "a number >= 1", kw["margin"])
        if kw["input_fraction"] > 1.0:
            raise ConfigError(f"{path}.input_fraction", "a number in (0, 1]", kw["input_fraction"])
        fz = _vector(d.get("f_z", list(dflt.f_z)), f"{path}.f_z", 2, positive=True)
        if fz[1] <= fz[0]:
            raise ConfigError(f"{path}.f_z", "[min, max] with max > min (multiples of m_total g)", list(fz))
        kw["f_z"] = (float(fz[0]), float(fz[1]))
        kw["samples"] = _integer(d.get("samples", dflt.samples), f"{path}.samples", minimum=10)
        kw["check_samples"] = _integer(
            d.get("check_samples", dflt.check_samples), f"{path}.check_samples", minimum=0
        )
        return cls(**kw)


@dataclass(frozen=True)
class ControllerParams:
    """All controllers of the cascade (Algorithm 1).

    attitude_gain : K_η of the attitude-error feedback ω_r = T(η)(η̇_r + K_η (η_r − η)) of the MPC
        cascades, 1/s (DESIGN.md §4: the printed scheme tracks body rates only and drifts; the
        ``geometric`` baseline has its own, ``controller.geometric.attitude_gain``).
    geometric : gains of the ``geometric`` baseline (``[controller.geometric]``); None: the defaults.
    tube : offline design of the tube LPV-MPCs (``[controller.tube]``).
    rate_feedforward : include η̇_r (backward difference of successive attitude references, eq. 2) in
        ω_r. Off by default: the difference turns the outer loop's 20 Hz steps into rate spikes that a
        Table II attitude MPC follows within one period; measured on ``paper-s1`` (wrench plant), roll
        and pitch then chatter at the torque limits, without it every step solves normally.
    actuator_lag : the attitude MPCs of ``lpv-mpc`` model the rotors' first-order lag
        (``uam.uav.rotors.time_constant``) as three more states, the actual torque (not in the paper;
        with a 0.025 s period and a 0.02 s lag a command has 43 % of its effect on the period's mean
        torque). Ignored when the time constant is 0 and in ``sim.mode = "wrench"`` (no rotors). The ERTF
        baseline keeps the model without it.
    exact_allocation : the attitude MPCs constrain their first torque to the set the allocation gives
        exactly at the commanded thrust (the rotors' thrust limits through the allocation's
        pseudo-inverse, 6 rows); off: the per-axis torque box alone, and the allocator gives up yaw when
        the rotors saturate. Ignored in ``sim.mode = "wrench"``. Measured with ``lpv-mpc`` (40 s): the
        attitude tube's containment goes from 99.1 / 94.1 % to 100 / 98.2 % on ``paper-s1`` /
        ``paper-s2``, but the IAE of φ and ψ on ``paper-s2`` rise by 13 % and 18 % and that of θ on
        ``paper-s1`` by 7 % (``benchmarks/tube_diagnostics.py --only exact_allocation``), so it is off by
        default.
    nmpc : the ``[controller.nmpc]`` table as written, parsed and validated by
        :class:`aeromanip.controllers.nmpc.NMPCParams` when an NMPC is built.
    arm_rate_margin : the arm MPCs' default joint-rate box is dq_max less this, rad/s (>= 0): the arm's
        tube is clamped, so nothing keeps the actual rate inside the box between the nominal's samples;
        with the full box it passed dq_max by up to 0.89 / 1.06 rad/s after the joint-reference steps of
        paper-s1 / paper-s2 (``benchmarks/tube_diagnostics.py --only rate_margin``).
    """

    translation: TranslationMPCParams = field(default_factory=TranslationMPCParams)
    attitude: TubeMPCParams = field(default_factory=TubeMPCParams)
    arm: TubeMPCParams | None = None
    attitude_gain: float = 10.0
    geometric: GeometricParams | None = None
    tube: TubeDesignParams = field(default_factory=TubeDesignParams)
    rate_feedforward: bool = False
    actuator_lag: bool = False
    exact_allocation: bool = False
    arm_rate_margin: float = 0.0
    nmpc: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str, arm: ArmParams) -> ControllerParams:
        d = _table(d, path)
        _reject_unknown(
            d,
            {
                "translation",
                "attitude",
                "arm",
                "attitude_gain",
                "geometric",
                "tube",
                "rate_feedforward",
                "actuator_lag",
                "exact_allocation",
                "arm_rate_margin",
                "nmpc",
            },
            path,
        )
        flags = {k: d.get(k, False) for k in ("rate_feedforward", "actuator_lag", "exact_allocation")}
        for k, v in flags.items():
            if not isinstance(v, bool):
                raise ConfigError(f"{path}.{k}", "true or false", v)
        n_joints = arm.n
        n_arm = 2 * n_joints
        margin = _number(d.get("arm_rate_margin", 0.0), f"{path}.arm_rate_margin", nonneg=True, unit="rad/s")
        if any(margin >= lk.dq_max for lk in arm.links):
            raise ConfigError(f"{path}.arm_rate_margin", "less than every link's dq_max", margin)
        # The arm's state box defaults to the joint limits of the UAM (one source of truth).
        arm_default = {
            "horizon": 5,
            "dt": 0.025,
            "Q": 100.0,
            "R": 0.01,
            "P": 100.0,
            "state_max": [max(-lk.q_min, lk.q_max) for lk in arm.links]
            + [lk.dq_max - margin for lk in arm.links],
        }
        arm_raw = dict(arm_default) | dict(_table(d.get("arm", {}), f"{path}.arm"))
        if "terminal_rate_weight" in _table(d.get("attitude", {}), f"{path}.attitude"):
            raise ConfigError(
                f"{path}.attitude.terminal_rate_weight",
                "no such key for the attitude (the computed-torque terminal law is the arm's); remove it",
                d["attitude"]["terminal_rate_weight"],
            )
        return cls(
            translation=TranslationMPCParams.from_dict(d.get("translation", {}), f"{path}.translation"),
            attitude=TubeMPCParams.from_dict(d.get("attitude", {}), f"{path}.attitude", 3, 3),
            arm=TubeMPCParams.from_dict(arm_raw, f"{path}.arm", n_arm, n_joints),
            attitude_gain=_number(
                d.get("attitude_gain", 10.0), f"{path}.attitude_gain", positive=True, unit="1/s"
            ),
            geometric=GeometricParams.from_dict(d.get("geometric", {}), f"{path}.geometric", n_joints),
            tube=TubeDesignParams.from_dict(d.get("tube", {}), f"{path}.tube"),
            arm_rate_margin=margin,
            nmpc=dict(_table(d.get("nmpc", {}), f"{path}.nmpc")),
            **flags,
        )


@dataclass(frozen=True)
class SimParams:
    """Simulation settings: physics step, s; plant mode ("rotors" or "wrench"); sensor noise std devs;
    ``integrator``: the plant's MuJoCo integrator of closed-loop runs, "implicitfast" (default; semi-implicit
    Euler, ~3.5x faster per step) or "RK4" (4th order; the plant's accuracy reference). See docs/plant.md
    for what the choice changes in closed loop. ``compute_delay``: each command takes effect this long after
    its measurement, for every controller: "none" (0, default), "measured" (the controller call's wall
    time) or a number of seconds (>= 0); rounded up to whole physics steps, at most one control period."""

    physics_dt: float = 0.001
    mode: str = "rotors"
    noise_pos: float = 0.0
    noise_vel: float = 0.0
    noise_euler: float = 0.0
    noise_omega: float = 0.0
    noise_q: float = 0.0
    noise_dq: float = 0.0
    integrator: str = "implicitfast"
    compute_delay: str | float = "none"

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> SimParams:
        spec: dict[str, Any] = {"physics_dt": lambda x, p: _number(x, p, positive=True, unit="s")}
        for name in ("noise_pos", "noise_vel", "noise_euler", "noise_omega", "noise_q", "noise_dq"):
            spec[name] = lambda x, p: _number(x, p, nonneg=True)

        def mode(x: Any, p: str) -> str:
            if x not in ("rotors", "wrench"):
                raise ConfigError(p, "'rotors' or 'wrench'", x)
            return str(x)

        spec["mode"] = mode

        def integrator(x: Any, p: str) -> str:
            if x not in ("RK4", "implicitfast"):
                raise ConfigError(p, "'RK4' or 'implicitfast'", x)
            return str(x)

        spec["integrator"] = integrator

        def compute_delay(x: Any, p: str) -> str | float:
            if x in ("none", "measured"):
                return str(x)
            return _number(x, p, nonneg=True, unit="s; or 'none' or 'measured'")

        spec["compute_delay"] = compute_delay
        return cls(**_simple_fields(cls, d, path, spec))


@dataclass(frozen=True)
class Config:
    """A complete configuration: the UAM, its controllers and the simulation. ``source`` names its origin."""

    uam: UAMParams
    controller: ControllerParams
    sim: SimParams
    source: str = "<dict>"
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> Config:
        _reject_unknown(d, {"uam", "controller", "sim"}, "")
        uam = UAMParams.from_dict(_get(d, "uam", ""), "uam")
        return cls(
            uam=uam,
            controller=ControllerParams.from_dict(d.get("controller", {}), "controller", uam.arm),
            sim=SimParams.from_dict(d.get("sim", {}), "sim"),
            source=source,
            raw=d,
        )


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [float(v) for v in x.ravel()]
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x
