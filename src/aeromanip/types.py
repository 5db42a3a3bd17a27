"""Named, typed state and input of a UAM, and the one object that owns the flat-vector order.

Conventions (docs/conventions.md): ``pos``, ``vel`` inertial (m, m/s); ``euler`` ZYX (phi, theta, psi),
rad; ``omega`` body rates (p, q, r), rad/s; ``q``, ``dq`` joint angles (rad) and rates (rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

__all__ = ["State", "Inputs", "Accelerations", "Reference", "StateLayout", "filled"]

_T = TypeVar("_T")


def filled(cls: type[_T], **fields: Any) -> _T:
    """An instance of the frozen dataclass ``cls`` holding ``fields`` (every field of ``cls``), made
    without its ``__init__``.

    A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``; code that builds
    records every control period from values it has checked itself fills the instance's ``__dict__`` at
    once, in about 60 % of the time. For dataclasses without ``__post_init__`` or ``__slots__`` only.

    Parameters
    ----------
    cls : type
        The dataclass.
    **fields
        Its fields, all of them.

    Returns
    -------
    object
        The instance (still frozen: assigning a field raises).
    """
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


def _arr(x: object, n: int | None, name: str) -> np.ndarray:
    a = np.array(x, dtype=float).reshape(-1)
    if n is not None and a.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got {a.shape[0]}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class State:
    """Full UAM state. Arrays of shape (3,) except ``q``, ``dq`` of shape (n_l,).

    Parameters
    ----------
    pos : numpy.ndarray
        (3,) inertial position, m.
    vel : numpy.ndarray
        (3,) inertial velocity, m/s.
    euler : numpy.ndarray
        (3,) ZYX Euler angles (phi, theta, psi), rad.
    omega : numpy.ndarray
        (3,) body rates (p, q, r), rad/s.
    q : numpy.ndarray
        (n_l,) joint angles, rad.
    dq : numpy.ndarray
        (n_l,) joint rates, rad/s.
    """

    pos: np.ndarray
    vel: np.ndarray
    euler: np.ndarray
    omega: np.ndarray
    q: np.ndarray
    dq: np.ndarray

    def __post_init__(self) -> None:
        for name in ("pos", "vel", "euler", "omega"):
            object.__setattr__(self, name, _arr(getattr(self, name), 3, name))
        object.__setattr__(self, "q", _arr(self.q, None, "q"))
        object.__setattr__(self, "dq", _arr(self.dq, self.q.shape[0], "dq"))

    @classmethod
    def from_arrays(cls, qpos_like: np.ndarray, qvel_like: np.ndarray, euler: np.ndarray) -> State:
        """A State over one private read-only copy of the positions, the rates and the Euler angles.

        For MuJoCo's qpos/qvel layout: one copy instead of six validated conversions. The caller
        guarantees the layout; nothing is checked but the lengths.

        Parameters
        ----------
        qpos_like : numpy.ndarray
            (7 + n_l,) positions ``[pos, ·, ·, ·, ·, q]``: pos at 0:3, the joint angles from 7 on.
        qvel_like : numpy.ndarray
            (6 + n_l,) rates ``[vel, omega, dq]``.
        euler : numpy.ndarray
            (3,) ZYX Euler angles, given separately, rad.

        Returns
        -------
        State
            The state; its arrays are views of the read-only copy.

        Raises
        ------
        ValueError
            Where the lengths do not fit one another.
        """
        qp = np.asarray(qpos_like, dtype=float)
        qv = np.asarray(qvel_like, dtype=float)
        e = np.asarray(euler, dtype=float)
        if qp.ndim != 1 or qv.ndim != 1 or qp.shape[0] - 7 != qv.shape[0] - 6 or e.shape != (3,):
            raise ValueError(
                f"from_arrays: positions {qp.shape}, rates {qv.shape}, euler {e.shape} do not fit"
            )
        buf = np.concatenate((qp, qv, e))
        buf.setflags(write=False)
        return cls._over_buffer(buf, qp.shape[0])

    @classmethod
    def _over_buffer(cls, buf: np.ndarray, nq: int) -> State:
        """A State whose arrays are views of ``buf = [qpos (nq), qvel (nq - 1), euler (3)]``.

        One read-only float64 buffer that the caller owns and keeps private (nothing is copied or
        checked): the plant's read-out builds it with one allocation, and six views cost less than six
        arrays.

        Parameters
        ----------
        buf : numpy.ndarray
            (2 nq + 2,) read-only float64 buffer: ``[pos, quaternion, q, vel, omega, dq, euler]``.
        nq : int
            Length of the positions block, 7 + n_l.

        Returns
        -------
        State
            The state.
        """
        s = object.__new__(cls)
        e = 2 * nq - 1  # where the Euler angles start
        # Into the instance dict: a frozen dataclass's __setattr__ refuses, and six item assignments cost
        # less than six object.__setattr__ calls.
        d = s.__dict__
        d["pos"] = buf[0:3]
        d["vel"] = buf[nq : nq + 3]
        d["euler"] = buf[e:]
        d["omega"] = buf[nq + 3 : nq + 6]
        d["q"] = buf[7:nq]
        d["dq"] = buf[nq + 6 : e]
        return s

    @classmethod
    def hover(cls, n_joints: int, pos: np.ndarray | None = None) -> State:
        """At rest, level, arm hanging (q = 0).

        Parameters
        ----------
        n_joints : int
            Number of arm joints n_l.
        pos : numpy.ndarray, optional
            (3,) inertial position, m; the origin when None.

        Returns
        -------
        State
            The hover state.
        """
        z3 = np.zeros(3)
        return cls(
            pos=z3 if pos is None else pos,
            vel=z3,
            euler=z3,
            omega=z3,
            q=np.zeros(n_joints),
            dq=np.zeros(n_joints),
        )

    @property
    def n_joints(self) -> int:
        """Number of arm joints n_l."""
        return int(self.q.shape[0])

    def replace(self, **changes: np.ndarray) -> State:
        """A new State with the named fields replaced (validated as by the constructor).

        Parameters
        ----------
        **changes : numpy.ndarray
            New values by field name (``pos``, ``vel``, ``euler``, ``omega``, ``q``, ``dq``).

        Returns
        -------
        State
            The new state.
        """
        kw = {k: getattr(self, k) for k in ("pos", "vel", "euler", "omega", "q", "dq")} | changes
        return State(**kw)


@dataclass(frozen=True)
class Inputs:
    """Actuation.

    Parameters
    ----------
    f_z : float
        Collective thrust along body z, N.
    tau : numpy.ndarray
        (3,) body torque, N·m.
    tau_arm : numpy.ndarray
        (n_l,) joint torques, N·m.
    """

    f_z: float
    tau: np.ndarray
    tau_arm: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "f_z", float(self.f_z))
        object.__setattr__(self, "tau", _arr(self.tau, 3, "tau"))
        object.__setattr__(self, "tau_arm", _arr(self.tau_arm, None, "tau_arm"))

    @classmethod
    def owned(cls, f_z: float, tau: np.ndarray, tau_arm: np.ndarray) -> Inputs:
        """The same inputs without the copies and checks: for a caller whose float arrays have the right
        shapes and are its own (they are made read-only here, and must not be written after).

        Parameters
        ----------
        f_z : float
            Collective thrust along body z, N.
        tau : numpy.ndarray
            (3,) body torque, N·m, float.
        tau_arm : numpy.ndarray
            (n_l,) joint torques, N·m, float.

        Returns
        -------
        Inputs
            Holding ``tau`` and ``tau_arm`` themselves.
        """
        tau.setflags(write=False)
        tau_arm.setflags(write=False)
        return filled(cls, f_z=float(f_z), tau=tau, tau_arm=tau_arm)


@dataclass(frozen=True)
class Accelerations:
    """Result of forward dynamics.

    Parameters
    ----------
    acc : numpy.ndarray
        (3,) inertial acceleration ζ̈, m/s².
    domega : numpy.ndarray
        (3,) body angular acceleration ω̇, rad/s².
    ddq : numpy.ndarray
        (n_l,) joint accelerations, rad/s².
    """

    acc: np.ndarray
    domega: np.ndarray
    ddq: np.ndarray


@dataclass(frozen=True)
class Reference:
    """The scenario's reference at one time (a pure function of t).

    Attributes
    ----------
    pos : numpy.ndarray
        (3,) inertial position of the UAV, m.
    vel : numpy.ndarray
        (3,) inertial velocity of the UAV, m/s.
    acc : numpy.ndarray
        (3,) inertial acceleration of the UAV, m/s².
    yaw : float
        ψ_r, rad.
    q : numpy.ndarray
        (n_l,) joint angles, rad.
    dq : numpy.ndarray
        (n_l,) joint rates, rad/s.
    ddq : numpy.ndarray
        (n_l,) joint accelerations, rad/s².
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: float
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


@dataclass(frozen=True)
class StateLayout:
    """The flat order ``[pos, vel, euler, omega, q, dq]`` used at solver and record boundaries.

    Parameters
    ----------
    n_joints : int
        Number of arm joints n_l.

    Attributes
    ----------
    names : tuple of str
        The block names in order, ``("pos", "vel", "euler", "omega", "q", "dq")``.
    slices : dict of str to slice
        Each block's slice of the flat vector.
    """

    n_joints: int
    names: tuple[str, ...] = field(init=False)
    slices: dict[str, slice] = field(init=False)

    def __post_init__(self) -> None:
        sizes = {"pos": 3, "vel": 3, "euler": 3, "omega": 3, "q": self.n_joints, "dq": self.n_joints}
        start, sl = 0, {}
        for k, n in sizes.items():
            sl[k] = slice(start, start + n)
            start += n
        object.__setattr__(self, "slices", sl)
        object.__setattr__(self, "names", tuple(sizes))

    @property
    def size(self) -> int:
        """Length of the flat vector, 12 + 2 n_joints."""
        return 12 + 2 * self.n_joints

    def flatten(self, s: State) -> np.ndarray:
        """State -> (size,) vector.

        Parameters
        ----------
        s : State
            State with ``n_joints`` joints.

        Returns
        -------
        numpy.ndarray
            (size,) flat vector.
        """
        return np.concatenate([s.pos, s.vel, s.euler, s.omega, s.q, s.dq])

    def unflatten(self, x: np.ndarray) -> State:
        """(size,) vector -> State.

        Parameters
        ----------
        x : numpy.ndarray
            (size,) flat vector.

        Returns
        -------
        State
            The state.

        Raises
        ------
        ValueError
            Where ``x`` is not of shape (size,).
        """
        if x.shape != (self.size,):
            raise ValueError(f"state vector: expected shape ({self.size},), got {x.shape}")
        return State(**{k: x[s] for k, s in self.slices.items()})

    def labels(self) -> list[str]:
        """Per-entry names, e.g. ``x, y, z, vx, ..., q1, dq1``."""
        n = self.n_joints
        return (
            ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
            + [f"q{i + 1}" for i in range(n)]
            + [f"dq{i + 1}" for i in range(n)]
        )
