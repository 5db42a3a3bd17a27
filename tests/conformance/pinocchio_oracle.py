"""An independent floating-base oracle: the same UAM built in Pinocchio (test-only dependency ``pin``)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from aeromanip.params import UAMParams
from aeromanip.rotations import euler_to_matrix, matrix_to_quat
from aeromanip.types import Accelerations, Inputs, State


def build(uam: UAMParams) -> tuple[pin.Model, pin.Data]:
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -uam.gravity])
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(
        root, pin.Inertia(uam.uav.mass, np.zeros(3), np.diag(uam.uav.inertia)), pin.SE3.Identity()
    )
    parent = root
    for i, link in enumerate(uam.arm.links):
        jm = pin.JointModelRevoluteUnaligned(np.asarray(link.joint_axis, dtype=float))
        jid = model.addJoint(parent, jm, pin.SE3(np.eye(3), np.asarray(link.joint_pos, dtype=float)), f"j{i}")
        model.appendBodyToJoint(
            jid,
            pin.Inertia(link.mass, np.asarray(link.com, dtype=float), np.diag(link.inertia)),
            pin.SE3.Identity(),
        )
        parent = jid
    return model, model.createData()


def forward_dynamics(model: pin.Model, data: pin.Data, s: State, u: Inputs) -> Accelerations:
    R = euler_to_matrix(s.euler)
    w, x, y, z = matrix_to_quat(R)
    qpin = np.concatenate([s.pos, [x, y, z, w], s.q])
    v_local = R.T @ s.vel
    vpin = np.concatenate([v_local, s.omega, s.dq])
    tau = np.concatenate([[0.0, 0.0, u.f_z], u.tau, u.tau_arm])
    a = pin.aba(model, data, qpin, vpin, tau)
    # Pinocchio's base acceleration is spatial, in the body frame: the classical acceleration of the
    # origin adds omega x v.
    acc = R @ (a[:3] + np.cross(s.omega, v_local))
    return Accelerations(acc=acc, domega=a[3:6], ddq=a[6:])
