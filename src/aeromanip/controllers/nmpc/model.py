"""The whole-body model the NMPC optimises over: a Pinocchio multibody and Crocoddyl thruster actuation,
both built from the same :class:`~aeromanip.params.UAMParams` as the MuJoCo plant and the symbolic model.

Multibody: a free-flyer root carrying the UAV body (mass and principal inertia at the body origin), then the
arm's revolute joints, each placed at ``joint_pos`` in its parent frame and turning about ``joint_axis``, each
link with its mass, CoM and principal inertia in its link frame. Gravity is ``-g e3``.

Actuation (Crocoddyl's ``ActuationModelFloatingBaseThrusters``): one thruster per rotor at its hub, thrust
along body z, drag torque ``s_i k_m T_i`` about body z (spin ``s_i``), thrust limits ``[thrust_min,
thrust_max]``; the joint motors act directly. The control vector is ``u = [T_1..T_N, tau_arm_1..tau_arm_n]``
(N and N·m). The rotors' first-order lag is not part of these dynamics: the controller takes the thrusts as
period means and handles the lag around them (:mod:`aeromanip.controllers.nmpc.controller`).

State conversion: Crocoddyl's state is Pinocchio's ``x = [q, v]``, ``q = [ζ, quaternion (x, y, z, w), q_arm]``
and ``v = [Rᵀ ζ̇, ω, q̇_arm]`` (base velocities in the body frame); :func:`state_to_x` and :func:`x_to_state`
map it to and from the project's :class:`~aeromanip.types.State`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aeromanip.params import UAMParams
from aeromanip.rotations import euler_to_matrix, matrix_to_euler, matrix_to_quat, quat_to_matrix
from aeromanip.types import Accelerations, State

try:  # optional dependency: the ``nmpc`` extra
    import crocoddyl
    import pinocchio as pin
except ImportError as _exc:  # pragma: no cover - exercised where the extra is missing
    crocoddyl = pin = None
    IMPORT_ERROR: ImportError | None = _exc
else:
    IMPORT_ERROR = None

__all__ = [
    "IMPORT_ERROR",
    "WholeBodyModel",
    "build_pinocchio_model",
    "build_thrusters",
    "state_to_x",
    "x_to_state",
    "hover_controls",
]


def _require() -> None:
    if IMPORT_ERROR is not None:
        raise ImportError(
            f"the NMPC needs crocoddyl and pin ({IMPORT_ERROR}); install them with: pip install -e '.[nmpc]'"
        )


def build_pinocchio_model(uam: UAMParams) -> pin.Model:
    """The UAM as a Pinocchio model: free-flyer UAV body and the arm's revolute joints (module docstring).

    The joints' position, velocity and effort limits are the links' ``q_min``/``q_max`` (rad), ``dq_max``
    (rad/s) and ``torque_limit`` (N·m).

    Parameters
    ----------
    uam : UAMParams
        The UAM parameters (the plant's and the symbolic model's source).

    Returns
    -------
    pinocchio.Model
        The multibody, gravity ``-g e3``.

    Raises
    ------
    ImportError
        ``crocoddyl`` or ``pin`` is not installed (the message gives the install command).
    """
    _require()
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -uam.gravity])
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(
        root, pin.Inertia(uam.uav.mass, np.zeros(3), np.diag(np.asarray(uam.uav.inertia))), pin.SE3.Identity()
    )
    parent = root
    for i, link in enumerate(uam.arm.links, start=1):
        axis = np.asarray(link.joint_axis, dtype=float)
        jid = model.addJoint(
            parent,
            pin.JointModelRevoluteUnaligned(axis),
            pin.SE3(np.eye(3), np.asarray(link.joint_pos, dtype=float)),
            f"q{i}",
        )
        inertia = pin.Inertia(link.mass, np.asarray(link.com, dtype=float), np.diag(np.asarray(link.inertia)))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        model.lowerPositionLimit[model.joints[jid].idx_q] = link.q_min
        model.upperPositionLimit[model.joints[jid].idx_q] = link.q_max
        model.velocityLimit[model.joints[jid].idx_v] = link.dq_max
        model.effortLimit[model.joints[jid].idx_v] = link.torque_limit
        parent = jid
    return model


def build_thrusters(uam: UAMParams) -> list:
    """One Crocoddyl ``Thruster`` per rotor: hub position, yaw drag coefficient with its spin, thrust limits.

    Crocoddyl's clockwise thruster produces ``+ctorque·T`` about body z and the counter-clockwise one
    ``-ctorque·T``; a rotor of spin ``s_i`` adds ``s_i k_m T_i``, so spin +1 maps to ``CW``.

    Parameters
    ----------
    uam : UAMParams
        The UAM parameters (the plant's and the symbolic model's source).

    Returns
    -------
    list of crocoddyl.Thruster
        One per rotor, in the rotors' order: hub position (m), yaw coefficient k_m (N·m/N), thrust limits
        ``thrust_min``, ``thrust_max`` (N).

    Raises
    ------
    ImportError
        ``crocoddyl`` or ``pin`` is not installed (the message gives the install command).
    """
    _require()
    rot = uam.uav.rotors
    out = []
    for p, s in zip(rot.positions, rot.spins):
        kind = crocoddyl.ThrusterType.CW if s > 0 else crocoddyl.ThrusterType.CCW
        out.append(
            crocoddyl.Thruster(
                pin.SE3(np.eye(3), np.asarray(p, dtype=float)),
                float(rot.yaw_coefficient),
                kind,
                float(rot.thrust_min),
                float(rot.thrust_max),
            )
        )
    return out


def state_to_x(s: State) -> np.ndarray:
    """The project's state -> Crocoddyl's ``x = [q, v]``.

    Parameters
    ----------
    s : State
        The project's state (inertial position and velocity, ZYX Euler angles, body rates, joints).

    Returns
    -------
    numpy.ndarray
        ((7 + n) + (6 + n),) ``[ζ, quaternion (x, y, z, w), q_arm, Rᵀ ζ̇, ω, q̇_arm]``; m, 1, rad, m/s,
        rad/s, rad/s.
    """
    R = euler_to_matrix(s.euler)
    w, qx, qy, qz = matrix_to_quat(R)
    return np.concatenate([s.pos, [qx, qy, qz, w], s.q, R.T @ s.vel, s.omega, s.dq])


def x_to_state(x: np.ndarray, n_joints: int) -> State:
    """Crocoddyl's ``x = [q, v]`` -> the project's state (ZYX Euler angles from the quaternion).

    Parameters
    ----------
    x : numpy.ndarray
        ((7 + n) + (6 + n),) Crocoddyl's state (:func:`state_to_x` gives its layout); the quaternion need
        not be normalised.
    n_joints : int
        Number of arm joints n.

    Returns
    -------
    State
        The project's state; the inertial velocity is R times the body-frame base velocity.
    """
    nq = 7 + n_joints
    qx, qy, qz, w = x[3:7]
    R = quat_to_matrix(np.array([w, qx, qy, qz]) / np.linalg.norm(x[3:7]))
    v = x[nq:]
    return State(
        pos=x[0:3], vel=R @ v[0:3], euler=matrix_to_euler(R), omega=v[3:6], q=x[7:nq], dq=v[6 : 6 + n_joints]
    )


def hover_controls(uam: UAMParams) -> np.ndarray:
    """``u`` of hover at q = 0: the pseudo-inverse share of ``m_total g`` per rotor, zero joint torques.

    Parameters
    ----------
    uam : UAMParams
        The UAM parameters (the plant's and the symbolic model's source).

    Returns
    -------
    numpy.ndarray
        (N_rotors + n,) ``[T_1..T_N, tau_arm]``, N and N·m.
    """
    from aeromanip.plant.allocation import allocation_matrix

    P = np.linalg.pinv(allocation_matrix(uam.uav.rotors))
    return np.concatenate([P[:, 0] * uam.m_total * uam.gravity, np.zeros(uam.n_joints)])


@dataclass(frozen=True)
class ControlBounds:
    """Box of the control vector ``u = [T_1..T_N, tau_arm]``.

    Attributes
    ----------
    lower : numpy.ndarray
        (N_rotors + n,) lower bounds, N and N·m.
    upper : numpy.ndarray
        (N_rotors + n,) upper bounds, N and N·m.
    """

    lower: np.ndarray
    upper: np.ndarray


class WholeBodyModel:
    """Pinocchio model, Crocoddyl state and thruster actuation of the UAM, and its forward dynamics.

    Parameters
    ----------
    uam : UAMParams
        The UAM parameters (the plant's and the symbolic model's source).

    Attributes
    ----------
    pin_model : pinocchio.Model
        The multibody (:func:`build_pinocchio_model`).
    state : crocoddyl.StateMultibody
        Crocoddyl's state of it.
    actuation : crocoddyl.ActuationModelFloatingBaseThrusters
        The thruster actuation (:func:`build_thrusters`) and the joint motors.
    n_rotors : int
        Number of rotors N_rotors.
    n_joints : int
        Number of arm joints n.
    nu : int
        Size of the control vector, ``n_rotors + n_joints``.
    bounds : ControlBounds
        The control box: rotor thrust limits, joint torque limits.

    Raises
    ------
    ImportError
        ``crocoddyl`` or ``pin`` is not installed (the message gives the install command).
    """

    def __init__(self, uam: UAMParams):
        _require()
        self.uam = uam
        self.n_joints = uam.n_joints
        self.n_rotors = uam.uav.rotors.count
        self.nu = self.n_rotors + self.n_joints
        self.pin_model = build_pinocchio_model(uam)
        self.state = crocoddyl.StateMultibody(self.pin_model)
        self.actuation = crocoddyl.ActuationModelFloatingBaseThrusters(self.state, build_thrusters(uam))
        if self.actuation.nu != self.nu:
            raise RuntimeError(f"thruster actuation has {self.actuation.nu} inputs, expected {self.nu}")
        rot = uam.uav.rotors
        lim = uam.arm.torque_limits
        lo = np.concatenate([np.full(self.n_rotors, rot.thrust_min), -lim])
        hi = np.concatenate([np.full(self.n_rotors, rot.thrust_max), lim])
        for a in (lo, hi):
            a.setflags(write=False)
        self.bounds = ControlBounds(lower=lo, upper=hi)
        self._dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
            self.state, self.actuation, crocoddyl.CostModelSum(self.state, self.nu)
        )
        self._dad = self._dam.createData()

    def generalized_forces(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Generalised forces at ``x`` for ``u``: body wrench [f, τ], then joint torques.

        Parameters
        ----------
        x : numpy.ndarray
            ((7 + n) + (6 + n),) Crocoddyl's state.
        u : numpy.ndarray
            (nu,) controls ``[T_1..T_N, tau_arm]``, N and N·m.

        Returns
        -------
        numpy.ndarray
            (6 + n,) ``[f, τ, tau_arm]``, N, N·m and N·m (body wrench in the body frame).
        """
        ad = self.actuation.createData()
        self.actuation.calc(ad, x, u)
        return np.array(ad.tau)

    def acceleration(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Crocoddyl's forward dynamics ``v̇`` at ``x`` under ``u``.

        Parameters
        ----------
        x : numpy.ndarray
            ((7 + n) + (6 + n),) Crocoddyl's state.
        u : numpy.ndarray
            (nu,) controls ``[T_1..T_N, tau_arm]``, N and N·m.

        Returns
        -------
        numpy.ndarray
            (6 + n,) ``v̇`` in Pinocchio's convention (base spatial acceleration in the body frame, m/s² and
            rad/s², then q̈ in rad/s²).
        """
        self._dam.calc(self._dad, x, u)
        return np.array(self._dad.xout)

    def forward_dynamics(self, s: State, thrusts: np.ndarray, tau_arm: np.ndarray) -> Accelerations:
        """Accelerations of the UAM under rotor thrusts and joint torques, through Crocoddyl's dynamics.

        Parameters
        ----------
        s : State
            The project's state.
        thrusts : numpy.ndarray
            (N_rotors,) rotor thrusts, N.
        tau_arm : numpy.ndarray
            (n,) joint torques, N·m.

        Returns
        -------
        Accelerations
            In the project's convention: ζ̈ inertial of the body origin (m/s²), ω̇ body (rad/s²), q̈ (rad/s²).
        """
        x = state_to_x(s)
        a = self.acceleration(x, np.concatenate([thrusts, tau_arm]))
        R = euler_to_matrix(s.euler)
        v_body = R.T @ s.vel
        # The spatial base acceleration's linear part plus ω × v is the classical acceleration of the origin.
        acc = R @ (a[0:3] + np.cross(s.omega, v_body))
        return Accelerations(acc=acc, domega=a[3:6], ddq=a[6:])
