"""The generated MJCF is the rigid-body model of the parameters: structure checks and an independent
forward-dynamics oracle (Pinocchio's ABA) on random states and inputs, in wrench mode."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aeromanip import Inputs, State, load_config
from aeromanip.plant import Plant, PlantOptions, RotorCommand
from aeromanip.plant.mjcf import INTEGRATOR, rk4_lag_time_constant
from aeromanip.rotations import euler_to_matrix
from conftest import PLANT_OTHER_ARM, random_inputs, random_state

pin = pytest.importorskip("pinocchio")  # test-only oracle (package "pin")

# A second, non-planar arm: axes x then y, a mount offset, off-axis CoMs and a non-trivial second joint.
OTHER_ARM = PLANT_OTHER_ARM
CONFIGS = {"paper": load_config("paper"), "other": load_config("paper", OTHER_ARM)}


def pinocchio_model(cfg):
    """The same floating-base model built from the parameters in Pinocchio."""
    uam = cfg.uam
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0, 0, -uam.gravity]), np.zeros(3))
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(
        root, pin.Inertia(uam.uav.mass, np.zeros(3), np.diag(uam.uav.inertia)), pin.SE3.Identity()
    )
    parent = root
    for i, lk in enumerate(uam.arm.links):
        j = model.addJoint(
            parent,
            pin.JointModelRevoluteUnaligned(np.array(lk.joint_axis)),
            pin.SE3(np.eye(3), np.array(lk.joint_pos)),
            f"q{i + 1}",
        )
        model.appendBodyToJoint(
            j, pin.Inertia(lk.mass, np.array(lk.com), np.diag(lk.inertia)), pin.SE3.Identity()
        )
        parent = j
    return model


def pinocchio_accelerations(model, data, s: State, u: Inputs) -> np.ndarray:
    """[ζ̈ (inertial), ω̇ (body), q̈] from pin.aba (free-flyer v is local: v_lin = Rᵀ ζ̇)."""
    R = euler_to_matrix(s.euler)
    quat = pin.Quaternion(R)  # Pinocchio stores (x, y, z, w)
    qv = np.concatenate([s.pos, quat.coeffs(), s.q])
    v_lin = R.T @ s.vel
    v = np.concatenate([v_lin, s.omega, s.dq])
    tau = np.concatenate([[0.0, 0.0, u.f_z], u.tau, u.tau_arm])
    a = pin.aba(model, data, qv, v, tau)
    # Spatial -> classical acceleration of the origin, then to the inertial frame.
    acc = R @ (a[:3] + np.cross(s.omega, v_lin))
    return np.concatenate([acc, a[3:6], a[6:]])


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_wrench_mode_matches_pinocchio_aba(name):
    """MuJoCo qacc (mj_forward) vs Pinocchio ABA on 250 random states/inputs.

    Tolerance: max abs error <= 1e-8 * |acceleration| (both are O(1e-14) exact
    rigid-body algorithms, so only round-off separates them)."""
    cfg = CONFIGS[name]
    plant = Plant(cfg, mode="wrench")
    pm = pinocchio_model(cfg)
    pd = pm.createData()
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(250):
        s, u = random_state(rng, cfg.uam.n_joints), random_inputs(rng, cfg)
        a = plant.forward_dynamics(s, u)
        mj = np.concatenate([a.acc, a.domega, a.ddq])
        ref = pinocchio_accelerations(pm, pd, s, u)
        worst = max(worst, float(np.max(np.abs(mj - ref)) / np.linalg.norm(ref)))
    print(f"{name}: max |qacc_mujoco - qacc_pinocchio| / |qacc| = {worst:.2e}")
    assert worst <= 1e-8, worst


def test_model_options_leave_only_rigid_body_physics():
    """Structure of the generated model (expected values: the parameters and the documented plant)."""
    cfg = CONFIGS["other"]
    plant = Plant(cfg)
    m = plant.model
    # The config's integrator (sim.integrator) unless PlantOptions names one; the MJCF default is RK4.
    # implicitfast compiles to Euler here (no velocity derivative: the same step, test_plant_stepping.py).
    assert cfg.sim.integrator == "implicitfast" and f'integrator="{cfg.sim.integrator}"' in plant.xml
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    rk4 = Plant(cfg, PlantOptions(integrator="RK4")).model
    assert rk4.opt.integrator == getattr(mujoco.mjtIntegrator, f"mjINT_{INTEGRATOR.upper()}")
    assert m.opt.timestep == cfg.sim.physics_dt
    np.testing.assert_array_equal(m.opt.gravity, [0, 0, -cfg.uam.gravity])
    for flag in ("CONTACT", "CONSTRAINT", "LIMIT", "DAMPER", "SPRING", "FRICTIONLOSS"):
        assert m.opt.disableflags & getattr(mujoco.mjtDisableBit, f"mjDSBL_{flag}")
    assert np.all(m.dof_damping == 0) and np.all(m.dof_armature == 0) and np.all(m.dof_frictionloss == 0)
    assert m.ngeom == 0 and m.ncam == 0  # visual elements only in the rendering model (plant.xml)
    view = mujoco.MjModel.from_xml_string(plant.xml)
    assert view.ngeom > 0 and np.all(view.geom_contype == 0) and np.all(view.geom_conaffinity == 0)
    assert view.nbody == m.nbody and view.nsite == m.nsite
    uav = m.body("uav")
    assert uav.mass[0] == cfg.uam.uav.mass
    np.testing.assert_array_equal(uav.inertia, cfg.uam.uav.inertia)
    np.testing.assert_array_equal(uav.ipos, 0.0)
    for i, lk in enumerate(cfg.uam.arm.links, start=1):
        b = m.body(f"link{i}")
        assert b.mass[0] == lk.mass
        np.testing.assert_array_equal(b.pos, lk.joint_pos)
        np.testing.assert_array_equal(b.ipos, lk.com)
        np.testing.assert_array_equal(b.inertia, lk.inertia)
        np.testing.assert_array_equal(m.joint(f"q{i}").axis, lk.joint_axis)
        np.testing.assert_array_equal(m.actuator(f"tau{i}").ctrlrange, [-lk.torque_limit, lk.torque_limit])
    rot = cfg.uam.uav.rotors
    for i in range(rot.count):
        np.testing.assert_allclose(m.site(f"rotor{i}").pos, rot.positions[i], atol=1e-15)
        np.testing.assert_allclose(
            m.actuator(f"rotor{i}").gear, [0, 0, 1, 0, 0, rot.spins[i] * rot.yaw_coefficient]
        )


@pytest.mark.parametrize(
    ("tau", "integrator"), [(0.02, "RK4"), (0.005, "RK4"), (0.1, "RK4"), (0.02, "implicitfast")]
)
def test_motor_lag_is_the_exact_discretisation(tau, integrator):
    """A step of the thrust command: the actual thrust equals u (1 - exp(-t/tau)) at every physics step.
    Tolerance 1e-12 N (round-off; an unmatched RK4 filter is off by ~1e-7 relative, filterexact by 5 %)."""
    cfg = load_config("paper", {"uam": {"uav": {"rotors": {"time_constant": tau}}}})
    plant = Plant(cfg, PlantOptions(integrator=integrator), mode="rotors")
    plant.reset(State.hover(3), seed=0, thrusts=np.zeros(6))
    cmd = RotorCommand(thrusts=np.full(6, 10.0), tau_arm=np.zeros(3))
    for k in range(1, 101):
        plant.step(cmd)
        np.testing.assert_allclose(
            plant.rotor_thrusts(), 10.0 * (1 - np.exp(-k * plant.dt / tau)), rtol=0, atol=1e-12
        )
    # The matched time constant is a small correction (~(dt/tau)^4 / 120 relative), not a different lag.
    assert rk4_lag_time_constant(tau, plant.dt) == pytest.approx(tau, rel=1e-4)


def test_rotor_time_constant_shorter_than_step_is_refused():
    with pytest.raises(ValueError, match="too short"):
        rk4_lag_time_constant(0.0005, 0.001)
