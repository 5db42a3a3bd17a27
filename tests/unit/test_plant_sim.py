"""Simulation behaviour of the plant: hover, determinism, noise, disturbances, state I/O, rendering."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aeromanip import Inputs, State, load_config
from aeromanip.plant import (
    PayloadOptions,
    Plant,
    PlantOptions,
    RenderingUnavailable,
    RotorCommand,
    RotorFailure,
    WindOptions,
)

CFG = load_config("paper")
NOISY = load_config(
    "paper",
    {
        "sim": {
            "noise_pos": 0.01,
            "noise_vel": 0.02,
            "noise_euler": 0.003,
            "noise_omega": 0.01,
            "noise_q": 0.002,
        }
    },
)
G = CFG.uam.gravity
M_TOT = CFG.uam.m_total


def hover_inputs(n: int = 3) -> Inputs:
    return Inputs(M_TOT * G, np.zeros(3), np.zeros(n))


@pytest.mark.parametrize("integrator", ["RK4", "implicitfast"])
def test_hover_stays_put_for_10_s(integrator):
    """Rotor mode, hover allocation of f_z = m_total g, arm hanging at rest, 400 control periods of 25 ms.
    Expected: the initial state (exact equilibrium of the rigid-body model); tolerance 1e-6 m, 1e-6 rad."""
    plant = Plant(CFG, PlantOptions(integrator=integrator), mode="rotors")
    s0 = State.hover(3, pos=np.array([0.3, -0.2, 1.0]))
    plant.reset(s0, seed=0)
    u = hover_inputs()
    for _ in range(400):
        plant.step(u, 0.025)
    s = plant.state()
    print(f"{integrator}: hover drift after 10 s {np.max(np.abs(s.pos - s0.pos)):.1e} m")
    assert plant.time == pytest.approx(10.0, abs=1e-12)
    assert np.max(np.abs(s.pos - s0.pos)) <= 1e-6
    assert np.max(np.abs(np.r_[s.euler, s.q])) <= 1e-6
    assert np.max(np.abs(np.r_[s.vel, s.omega, s.dq])) <= 1e-6


def test_state_round_trip_through_mujoco():
    """reset(state) then state() returns it (quaternion round trip: 1e-12)."""
    plant = Plant(CFG)
    rng = np.random.default_rng(1)
    for _ in range(50):
        s = State(
            pos=rng.normal(size=3),
            vel=rng.normal(size=3),
            euler=np.array([rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)]),
            omega=rng.normal(size=3),
            q=rng.normal(size=3),
            dq=rng.normal(size=3),
        )
        plant.reset(s)
        r = plant.state()
        for f in ("pos", "vel", "euler", "omega", "q", "dq"):
            np.testing.assert_allclose(getattr(r, f), getattr(s, f), rtol=0, atol=1e-12)


def test_wrench_mode_free_fall_and_exact_thrust():
    """Wrench mode, level, arm at rest: f_z = m_total (g + a) gives ζ̈ = (0, 0, a) exactly
    (Newton's law for the whole UAM; tolerance 1e-12 m/s²) and z(t) = a t²/2 (1e-9 m after 1 s: RK4 is
    exact for constant acceleration; semi-implicit Euler is off by a h t / 2 = 3.5e-4 m)."""
    plant = Plant(CFG, PlantOptions(integrator="RK4"), mode="wrench")
    plant.reset(State.hover(3))
    a = 0.7
    u = Inputs(M_TOT * (G + a), np.zeros(3), np.zeros(3))
    acc = plant.forward_dynamics(plant.state(), u)
    np.testing.assert_allclose(acc.acc, [0, 0, a], atol=1e-12)
    plant.step(u, 1.0)
    assert plant.state().pos[2] == pytest.approx(0.5 * a, abs=1e-9)
    w = plant.applied_wrench()
    assert w.f_z == u.f_z and np.all(w.tau == 0)


def test_step_duration_is_rounded_to_physics_steps():
    plant = Plant(CFG)
    plant.reset(State.hover(3))
    plant.step(hover_inputs(), 0.0254)
    assert plant.time == pytest.approx(0.025)
    plant.step(hover_inputs())  # default: one physics step
    assert plant.time == pytest.approx(0.026)


def test_bad_commands_are_refused_clearly():
    plant = Plant(CFG)
    with pytest.raises(ValueError, match="tau_arm: expected 3"):
        plant.step(Inputs(1.0, np.zeros(3), np.zeros(2)))
    with pytest.raises(ValueError, match="wrench mode"):
        Plant(CFG, mode="wrench").step(RotorCommand([1.0] * 6, [0.0] * 3))
    with pytest.raises(TypeError, match="Inputs or RotorCommand"):
        plant.step(np.zeros(9))


def test_joint_torques_are_clipped():
    plant = Plant(CFG)
    plant.reset(State.hover(3))
    plant.step(Inputs(M_TOT * G, np.zeros(3), np.array([100.0, -100.0, 1.0])), 0.001)
    np.testing.assert_array_equal(plant.applied_wrench().tau_arm, [5.0, -5.0, 1.0])


def run(cfg, options, seed, periods=40):
    plant = Plant(cfg, options)
    plant.reset(State.hover(3, pos=np.array([0, 0, 1.0])), seed=seed)
    rng = np.random.default_rng(5)  # the commands are the same for every run
    out = []
    for _ in range(periods):
        u = Inputs(M_TOT * G + rng.normal(), 0.05 * rng.normal(size=3), 0.1 * rng.normal(size=3))
        m = plant.step(u, 0.025)
        out.append(np.r_[m.pos, m.vel, m.euler, m.omega, m.q, m.dq, plant.state().pos])
    return np.array(out)


WINDY = PlantOptions(wind=WindOptions(mean=[0.5, 0, 0], gust_std=[1.0, 1.0, 0.5], gust_time_constant=0.5))


def test_same_seed_same_trajectory_bit_for_bit():
    a, b = run(NOISY, WINDY, seed=42), run(NOISY, WINDY, seed=42)
    assert np.array_equal(a, b)


def test_different_seeds_different_noise_and_gusts():
    a, b = run(NOISY, WINDY, seed=1), run(NOISY, WINDY, seed=2)
    assert not np.array_equal(a[:, :18], b[:, :18])  # measurements
    assert not np.array_equal(a[:, 18:], b[:, 18:])  # true positions (different gusts)


def test_noise_statistics_and_repeatable_measure():
    """Measurement minus truth has the configured std (3 sigma band of the sample std over 2000 draws)."""
    plant = Plant(NOISY)
    plant.reset(State.hover(3), seed=3)
    assert plant.measure() is plant.measure()  # one sample per physics time
    err = []
    for _ in range(2000):
        m = plant.step(hover_inputs())
        err.append(m.pos - plant.state().pos)
    std = np.std(np.array(err), axis=0)
    np.testing.assert_allclose(std, 0.01, rtol=3 * np.sqrt(1 / (2 * 2000)))
    quiet = Plant(CFG)
    m, t = quiet.measure(), quiet.state()
    for f in ("pos", "vel", "euler", "omega", "q", "dq"):  # no noise configured: the true state
        assert np.array_equal(getattr(m, f), getattr(t, f))


def test_constant_wind_accelerates_the_uam():
    """Wrench mode hover with a constant 1.6 N wind along x for 0.1 s: the horizontal momentum of the whole
    UAM grows as F t, so the CoM velocity is 1.6 t / m_total (Newton; the body origin itself moves
    differently since the arm swings). Tolerance 1e-12 m/s (RK4; measured 3e-4 m/s off under implicitfast)."""
    plant = Plant(CFG, PlantOptions(wind=WindOptions(mean=[1.6, 0, 0]), integrator="RK4"), mode="wrench")
    plant.reset(State.hover(3))
    plant.step(hover_inputs(), 0.1)
    mujoco.mj_subtreeVel(plant.model, plant.data)
    v_com = plant.data.subtree_linvel[plant._uav]
    np.testing.assert_allclose(v_com, [1.6 * 0.1 / M_TOT, 0, 0], atol=1e-12)


def test_gusts_have_the_configured_statistics():
    """The gust force is a stationary AR(1) sample of std gust_std (5 sigma band of the sample std over
    many correlation times) and lag-one correlation exp(-update_dt / T)."""
    wind = WindOptions(gust_std=[2.0, 1.0, 0.0], gust_time_constant=0.05, update_dt=0.01)
    plant = Plant(CFG, PlantOptions(wind=wind))
    plant.reset(State.hover(3), seed=9)
    f = []
    for _ in range(4000):
        plant._advance(10)  # one gust sample per 10 physics steps; disturbance only
        f.append(plant.data.xfrc_applied[plant._uav, :3].copy())
    f = np.array(f)
    np.testing.assert_allclose(np.std(f[:, :2], axis=0), [2.0, 1.0], rtol=0.08)
    assert np.all(f[:, 2] == 0.0)
    rho = np.corrcoef(f[1:, 0], f[:-1, 0])[0, 1]
    assert rho == pytest.approx(np.exp(-0.01 / 0.05), abs=0.03)


def test_payload_grasp_changes_mass_and_inertia():
    """A 0.4 kg payload grasped at t = 0.1 s: total mass grows by 0.4 kg (subtree mass), the hover thrust no
    longer holds: ζ̈_z = -0.4 g / (m_total + 0.4) at rest (Newton, 1e-9), and reset restores the model."""
    pay = PayloadOptions(mass=0.4, time=0.1, radius=0.03)
    plant = Plant(CFG, PlantOptions(payload=pay), mode="wrench")
    plant.reset(State.hover(3))
    u = hover_inputs()
    plant.step(u, 0.1)
    assert plant.state().pos[2] == pytest.approx(0.0, abs=1e-12)  # before the grasp
    assert plant.model.body_subtreemass[plant._uav] == pytest.approx(M_TOT + 0.4, abs=1e-12)
    acc = plant.forward_dynamics(State.hover(3), u)
    assert acc.acc[2] == pytest.approx(-0.4 * G / (M_TOT + 0.4), abs=1e-9)
    assert abs(acc.ddq).max() < 1e-9  # the payload hangs below the joints: no joint torque at q = 0
    plant.reset(State.hover(3))
    assert plant.model.body_subtreemass[plant._uav] == pytest.approx(M_TOT, abs=1e-12)


def test_payload_inertia_matches_a_direct_sum():
    """The combined link inertia (about the world origin at q = 0) equals link + sphere inertia summed with
    Steiner's theorem by hand. Tolerance 1e-12 kg·m²."""
    from aeromanip.plant.disturbances import combine_payload
    from aeromanip.rotations import quat_to_matrix

    pay = PayloadOptions(mass=0.5, radius=0.05, offset=[0.02, 0.01, 0.0])
    com, inertia = np.array([0.01, 0.0, -0.16]), np.array([1.5e-3, 1.4e-3, 5e-5])
    tip = np.array([0.0, 0.0, -0.33])
    m, c, q, d = combine_payload(0.166, com, np.array([1.0, 0, 0, 0]), inertia, tip, pay)
    R = quat_to_matrix(q)
    about_c = R @ np.diag(d) @ R.T

    def about_origin(mass, centre, i_c):
        return i_c + mass * (centre @ centre * np.eye(3) - np.outer(centre, centre))

    p = tip + pay.offset
    expected = about_origin(0.166, com, np.diag(inertia)) + about_origin(
        0.5, p, 0.4 * 0.5 * 0.05**2 * np.eye(3)
    )
    np.testing.assert_allclose(about_origin(m, c, about_c), expected, atol=1e-12)
    assert m == pytest.approx(0.666)


def test_rotor_failure_cuts_thrust_at_its_time():
    """Rotor 2 loses 60 % at t = 0.05 s: its actual thrust drops by that fraction from then on and the
    applied wrench is A @ (actual thrusts) (1e-12)."""
    plant = Plant(CFG, PlantOptions(rotor_failures=(RotorFailure(rotor=2, fraction=0.6, time=0.05),)))
    plant.reset(State.hover(3, pos=np.array([0, 0, 5.0])))
    hover = plant.rotor_thrusts().copy()
    cmd = RotorCommand(hover, np.zeros(3))
    plant.step(cmd, 0.049)
    np.testing.assert_allclose(plant.rotor_thrusts(), hover, atol=1e-12)
    plant.step(cmd, 0.002)
    expected = hover.copy()
    expected[2] *= 0.4
    np.testing.assert_allclose(plant.rotor_thrusts(), expected, atol=1e-12)
    w = plant.applied_wrench()
    np.testing.assert_allclose(np.r_[w.f_z, w.tau], plant.allocator.A @ expected, atol=1e-12)
    assert w.f_z < M_TOT * G - 0.5 * hover[2]


def test_render_and_png(tmp_path):
    """A rendered frame written and read back by imageio is the same image (PNG is lossless)."""
    import imageio.v3 as iio

    plant = Plant(CFG)
    plant.reset(State.hover(3, pos=np.array([0, 0, 1.0])))
    try:
        img = plant.render("chase", width=160, height=120)
    except RenderingUnavailable as exc:
        pytest.skip(str(exc))
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 0
    path = tmp_path / "uam.png"
    iio.imwrite(path, img)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_array_equal(iio.imread(path), img)
    plant.close()
