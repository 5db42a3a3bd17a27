"""The plant's cheap paths give the numbers of the direct ones, bit for bit: Euler for implicitfast where the
velocity derivative is zero, the simulation model without visual elements, and raw samples decoded in bulk
against the plant's own read-outs (expected values: the direct computation on the same run)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aeromanip import Inputs, State, load_config
from aeromanip.plant import Plant, PlantOptions, RotorFailure, WindOptions
from aeromanip.plant.mjcf import build_mjcf
from aeromanip.plant.options import PayloadOptions
from aeromanip.plant.plant import velocity_derivative_is_zero

CFG = load_config("paper")
DISTURBED = PlantOptions(
    wind=WindOptions(mean=(0.5, 0.0, 0.0), gust_std=(1.0, 1.0, 0.5), update_dt=0.01),
    payload=PayloadOptions(mass=0.3, time=0.1),
    rotor_failures=(RotorFailure(rotor=0, fraction=0.3, time=0.2),),
)


def _commands(n: int, seed: int = 3) -> list[Inputs]:
    """Commands that manoeuvre: thrust around hover, torques, joint torques of both signs."""
    rng = np.random.default_rng(seed)
    hover = CFG.uam.m_total * CFG.uam.gravity
    out = []
    for _ in range(n):
        f_z = hover * (1 + 0.05 * rng.standard_normal())
        out.append(Inputs(f_z, 0.3 * rng.standard_normal(3), rng.uniform(-1, 1, 3)))
    return out


def _trajectory(plant: Plant, commands: list[Inputs]) -> np.ndarray:
    plant.reset(State.hover(3, pos=np.array([0.0, 0.0, 1.0])), seed=5)
    rows = []
    for u in commands:
        plant.step(u, 0.025)
        d = plant.data
        rows.append(np.concatenate([d.qpos, d.qvel, d.act]))
    return np.array(rows)


@pytest.mark.parametrize("options", [PlantOptions(), DISTURBED], ids=["plain", "disturbed"])
def test_implicitfast_steps_as_euler_bit_for_bit(options):
    """Euler (what the plant compiles implicitfast to here) and MuJoCo's implicitfast give the same
    qpos, qvel and act after every one of 40 manoeuvring periods, with gusts, a grasp and a rotor failure:
    exact equality."""
    euler = Plant(CFG, options)
    assert euler.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    implicit = Plant(CFG, options)
    implicit.model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    cmds = _commands(40)
    a, b = _trajectory(euler, cmds), _trajectory(implicit, cmds)
    assert np.abs(a[-1, 7:10]).max() > 0.1  # the joints moved: a test over a manoeuvre, not a hover
    assert np.array_equal(a, b)


def test_visual_elements_leave_the_dynamics_unchanged():
    """The full model (geoms, cameras, light) and the simulation model step to the same qpos, qvel, act
    over 1000 physics steps of varying controls: exact equality; and the plant compiles the latter."""
    for integrator in ("RK4", "implicitfast"):
        full = mujoco.MjModel.from_xml_string(build_mjcf(CFG.uam, 0.001, "rotors", integrator))
        bare = mujoco.MjModel.from_xml_string(build_mjcf(CFG.uam, 0.001, "rotors", integrator, visual=False))
        assert bare.ngeom == bare.ncam == bare.nlight == 0 and full.ngeom > 0
        rng = np.random.default_rng(1)
        out = []
        for m in (full, bare):
            d = mujoco.MjData(m)
            d.qpos[2], d.act[:] = 1.0, 9.0
            for c in rng.uniform(-1, 1, (40, m.nu)):
                d.ctrl[:3], d.ctrl[3:] = c[:3], 9.2 + c[3:]
                mujoco.mj_step(m, d, 25)
            out.append(np.concatenate([d.qpos, d.qvel, d.act]))
            rng = np.random.default_rng(1)
        assert np.array_equal(out[0], out[1])


def test_velocity_derivative_test_sees_damping_and_velocity_actuators():
    """The generated models qualify; joint damping (with the damper on) or an actuator bias with a velocity
    term (a set property of implicitfast's derivative) disqualify."""
    for mode in ("rotors", "wrench"):
        assert velocity_derivative_is_zero(Plant(CFG, mode=mode).model)
    m = Plant(CFG).model
    m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_DAMPER)
    assert velocity_derivative_is_zero(m)
    m.dof_damping[6] = 0.1
    assert not velocity_derivative_is_zero(m)
    m = Plant(CFG).model
    m.actuator_biastype[0] = mujoco.mjtBias.mjBIAS_AFFINE
    m.actuator_biasprm[0, 2] = -0.5
    assert not velocity_derivative_is_zero(m)
    assert Plant(CFG, PlantOptions(integrator="RK4")).model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


@pytest.mark.parametrize(
    ("mode", "options", "lag"),
    [("rotors", DISTURBED, 0.02), ("rotors", DISTURBED, 0.0), ("wrench", PlantOptions(), 0.02)],
    ids=["rotors-lag", "rotors-no-lag", "wrench"],
)
def test_raw_samples_decode_to_the_plant_read_outs(mode, options, lag):
    """Rows written by write_sample and decoded in one block equal, bit for bit, what state(),
    rotor_thrusts() and applied_wrench() said at each of 20 periods (before and after a rotor failure),
    and write_sample's finiteness flag is finite() (True here, False after a NaN)."""
    cfg = load_config("paper", {"uam": {"uav": {"rotors": {"time_constant": lag}}}})
    plant = Plant(cfg, options, mode=mode)
    plant.reset(State.hover(3, pos=np.array([0.0, 0.0, 1.0])), seed=2)
    layout = plant.sample_layout
    raw = np.empty((20, layout.width))
    expected, unscaled = [], []
    for k, u in enumerate(_commands(20, seed=7)):
        assert plant.write_sample(raw[k]) is True and plant.finite()
        s, w = plant.state(), plant.applied_wrench()
        expected.append((s, plant.rotor_thrusts().copy(), w.f_z, w.tau.copy(), w.tau_arm.copy()))
        unscaled.append((plant.data.act if plant.model.na else plant.data.ctrl[3:]).copy())
        plant.step(u, 0.025)
    d = layout.decode(raw)
    for k, (s, thrusts, f_z, tau, tau_arm) in enumerate(expected):
        for key in ("pos", "vel", "omega", "q", "dq"):
            assert np.array_equal(getattr(d, key)[k], getattr(s, key)), (k, key)
        assert np.array_equal(d.thrusts[k], thrusts) and d.f_z[k] == f_z
        assert np.array_equal(d.tau[k], tau) and np.array_equal(d.tau_arm[k], tau_arm)
    if mode == "rotors":  # after the failure at 0.2 s rotor 0 gives 70 % of its (lagged) command
        assert d.thrusts[-1, 0] == 0.7 * unscaled[-1][0] and d.thrusts[-1, 0] != unscaled[-1][0]
        assert np.array_equal(d.thrusts[0], unscaled[0])
    else:
        assert np.array_equal(d.thrusts, np.zeros((20, cfg.uam.uav.rotors.count)))
    plant.data.qvel[7] = np.nan
    assert plant.write_sample(raw[0]) is False and not plant.finite()


def test_read_state_is_the_validated_state_of_the_coordinates():
    """The plant's read-out equals, field by field and bit for bit, the State the validating constructor
    makes of the same coordinates (Euler angles from the normalised quaternion by
    ``matrix_to_euler(quat_to_matrix(.))`` to 1e-14 rad, a few ulps of angles up to pi: the read-out
    computes the same five matrix entries on Python floats); its arrays are read-only and private
    (writing qpos afterwards changes nothing), and ``from_arrays`` builds the same State."""
    from aeromanip.plant.state_io import read_state
    from aeromanip.rotations import matrix_to_euler, quat_to_matrix

    rng = np.random.default_rng(5)
    for i in range(200):
        qpos, qvel = rng.normal(size=10), rng.normal(size=9)
        if i % 2:
            qpos[3:7] /= np.linalg.norm(qpos[3:7])
        s = read_state(qpos, qvel)
        quat = qpos[3:7] / np.linalg.norm(qpos[3:7])
        np.testing.assert_allclose(s.euler, matrix_to_euler(quat_to_matrix(quat)), atol=1e-14, rtol=0)
        ref = State(pos=qpos[0:3], vel=qvel[0:3], euler=s.euler, omega=qvel[3:6], q=qpos[7:], dq=qvel[6:])
        made = State.from_arrays(qpos, qvel, s.euler)
        for key in ("pos", "vel", "euler", "omega", "q", "dq"):
            a = getattr(s, key)
            assert a.dtype == np.float64 and a.shape == getattr(ref, key).shape
            assert np.array_equal(a, getattr(ref, key)) and np.array_equal(getattr(made, key), a), key
            assert not a.flags.writeable and not getattr(made, key).flags.writeable
        before = [getattr(s, key).copy() for key in ("pos", "q", "vel", "dq")]
        qpos[:], qvel[:] = 7.0, 7.0
        assert all(np.array_equal(b, getattr(s, k)) for b, k in zip(before, ("pos", "q", "vel", "dq")))
    with pytest.raises(ValueError, match="do not fit"):
        State.from_arrays(np.zeros(10), np.zeros(8), np.zeros(3))
    with pytest.raises(ValueError, match="do not fit"):
        read_state(np.array([0.0, 0, 0, 1, 0, 0, 0, 0, 0, 0]), np.zeros(8))
