"""The whole-body model the NMPC optimises over: a Pinocchio multibody and Crocoddyl thruster actuation,
both built from the same :class:`~aeromanip.params.UAMParams` as the MuJoCo plant and the symbolic model.

Multibody: a free-flyer root carrying the UAV body (mass and principal inertia at the body origin), then the
arm's revolute joints, each placed at ``joint_pos`` in its parent frame and turning about ``joint_axis``, each
link with its mass, CoM and principal inertia in its link frame. Gravity is ``-g e3``.

Actuation (Crocoddyl's ``ActuationModelFloatingBaseThrusters``): one thruster per rotor at its hub, thrust
along body z, drag torque ``s_i k_m T_i`` about body z (spin ``s_i``), thrust limits ``[thrust_min,
thrust_max]``; the joint motors act directly. The control vector is ``u = [T_1..T_N, tau_arm_1..tau_arm_n]``
(N and N·m). The rotors' first-order lag is not modelled (the command is taken as the acting thrust).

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
    """The UAM as a Pinocchio model: free-flyer UAV body and the arm's revolute joints (module docstring)."""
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
    """The project's state -> Crocoddyl's ``x = [q, v]`` ((7 + n) + (6 + n),)."""
    R = euler_to_matrix(s.euler)
    w, qx, qy, qz = matrix_to_quat(R)
    return np.concatenate([s.pos, [qx, qy, qz, w], s.q, R.T @ s.vel, s.omega, s.dq])


def x_to_state(x: np.ndarray, n_joints: int) -> State:
    """Crocoddyl's ``x = [q, v]`` -> the project's state (ZYX Euler angles from the quaternion)."""
    nq = 7 + n_joints
    qx, qy, qz, w = x[3:7]
    R = quat_to_matrix(np.array([w, qx, qy, qz]) / np.linalg.norm(x[3:7]))
    v = x[nq:]
    return State(
        pos=x[0:3], vel=R @ v[0:3], euler=matrix_to_euler(R), omega=v[3:6], q=x[7:nq], dq=v[6 : 6 + n_joints]
    )


def hover_controls(uam: UAMParams) -> np.ndarray:
    """``u`` of hover at q = 0: the pseudo-inverse share of ``m_total g`` per rotor, zero joint torques."""
    from aeromanip.plant.allocation import allocation_matrix

    P = np.linalg.pinv(allocation_matrix(uam.uav.rotors))
    return np.concatenate([P[:, 0] * uam.m_total * uam.gravity, np.zeros(uam.n_joints)])


@dataclass(frozen=True)
class ControlBounds:
    """Box of the control vector ``u = [T_1..T_N, tau_arm]``: lower and upper bounds, N and N·m."""

    lower: np.ndarray
    upper: np.ndarray


class WholeBodyModel:
    """Pinocchio model, Crocoddyl state and thruster actuation of the UAM, and its forward dynamics.

    Parameters
    ----------
    uam : the UAM parameters (the plant's and the symbolic model's source).

    Attributes
    ----------
    pin_model : ``pinocchio.Model``.  state : ``crocoddyl.StateMultibody``.
    actuation : ``crocoddyl.ActuationModelFloatingBaseThrusters``.
    n_rotors, n_joints : sizes; ``nu = n_rotors + n_joints``.
    bounds : the control box (:class:`ControlBounds`): rotor thrust limits, joint torque limits.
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
        """Generalised forces (6 + n,) at ``x`` for ``u``: body wrench [f, τ], then joint torques."""
        ad = self.actuation.createData()
        self.actuation.calc(ad, x, u)
        return np.array(ad.tau)

    def acceleration(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Crocoddyl's forward dynamics ``v̇`` (6 + n,) at ``x`` under ``u`` (Pinocchio's convention: base
        spatial acceleration in the body frame)."""
        self._dam.calc(self._dad, x, u)
        return np.array(self._dad.xout)

    def forward_dynamics(self, s: State, thrusts: np.ndarray, tau_arm: np.ndarray) -> Accelerations:
        """Accelerations of the UAM under rotor ``thrusts`` (N_rotors,) N and ``tau_arm`` (n,) N·m, in the
        project's convention (ζ̈ inertial of the body origin, ω̇ body, q̈), through Crocoddyl's dynamics."""
        x = state_to_x(s)
        a = self.acceleration(x, np.concatenate([thrusts, tau_arm]))
        R = euler_to_matrix(s.euler)
        v_body = R.T @ s.vel
        # The spatial base acceleration's linear part plus ω × v is the classical acceleration of the origin.
        acc = R @ (a[0:3] + np.cross(s.omega, v_body))
        return Accelerations(acc=acc, domega=a[3:6], ddq=a[6:])
