"""The plant's compiled period (``plant.c``) against its Python path, the reference: the same states,
measurements, raw samples, controls and allocation reports, under every kind of stretch the kernel meets
(an event inside it, an allocation near or beyond a thrust limit, wrench mode, sensor noise), and the same
closed-loop record. Tolerance 1e-12 (the kernel sums the allocation's products in the order of the BLAS
kernel NumPy reaches on x86-64; elsewhere they may differ by round-off)."""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import Inputs, State, load_config, native
from aeromanip.experiment import run
from aeromanip.plant import Plant, PlantOptions, RotorCommand, RotorFailure, WindOptions
from aeromanip.plant.kernel import kernel_available
from aeromanip.plant.options import PayloadOptions
from aeromanip.plant.state_io import read_state
from aeromanip.scenarios import get_scenario
from aeromanip.scenarios.spec import scenario_from_dict

pytestmark = pytest.mark.skipif(not kernel_available(), reason="no C compiler or MuJoCo library")

CFG = load_config("paper")
TOL = 1e-12
DISTURBED = PlantOptions(
    wind=WindOptions(mean=(0.5, 0.0, 0.0), gust_std=(1.0, 1.0, 0.5), update_dt=0.01),
    payload=PayloadOptions(mass=0.3, time=0.1),
    rotor_failures=(RotorFailure(rotor=0, fraction=0.3, time=0.2),),
)


def _commands(n: int, seed: int) -> list[Inputs]:
    """Manoeuvring commands; every fourth one asks for more roll torque than the rotors give (the
    allocation saturates) and every seventh one joint torques beyond the limits (clipped)."""
    rng = np.random.default_rng(seed)
    hover = CFG.uam.m_total * CFG.uam.gravity
    out = []
    for i in range(n):
        tau = 0.3 * rng.standard_normal(3) + (np.array([40.0, 0.0, 0.0]) if i % 4 == 3 else 0.0)
        tau_arm = rng.uniform(-1, 1, 3) * (20.0 if i % 7 == 6 else 1.0)
        out.append(Inputs(hover * (1 + 0.05 * rng.standard_normal()), tau, tau_arm))
    return out


def _vec(s: State) -> np.ndarray:
    return np.concatenate([s.pos, s.vel, s.euler, s.omega, s.q, s.dq])


def _rollout(plant: Plant, commands: list, duration: float) -> tuple[np.ndarray, list]:
    """Per period: [true state, measurement, raw sample, controls, rotor thrusts], and the reports."""
    plant.reset(State.hover(3, pos=np.array([0.0, 0.0, 1.0])), seed=11)
    raw = np.empty(plant.sample_layout.width)
    rows, reports = [], []
    for u in commands:
        meas = plant.step(u, duration)
        assert plant.write_sample(raw)
        s = plant.state()
        rows.append(np.concatenate([_vec(s), _vec(meas), raw, plant.data.ctrl, plant.rotor_thrusts()]))
        reports.append(plant.last_allocation)
    return np.array(rows), reports


@pytest.mark.parametrize(
    ("mode", "options", "lag", "noise"),
    [
        ("rotors", PlantOptions(), 0.02, 0.0),
        ("rotors", DISTURBED, 0.02, 0.0),
        ("rotors", DISTURBED, 0.0, 0.01),
        ("wrench", DISTURBED, 0.02, 0.0),
    ],
    ids=["rotors", "rotors-disturbed", "rotors-no-lag-noisy", "wrench-disturbed"],
)
@pytest.mark.parametrize("duration", [0.025, 0.013, 0.0], ids=["period", "odd-stretch", "no-step"])
def test_compiled_period_equals_the_python_path(mode, options, lag, noise, duration):
    """80 periods with gusts every 10 ms, a grasp and a rotor failure inside stretches, saturating and
    clipped commands: every state, measurement, sample row, control and thrust within 1e-12, the same
    allocation reports (saturated where the Python path says so, with the same scales to 1e-12)."""
    cfg = load_config(
        "paper", {"uam": {"uav": {"rotors": {"time_constant": lag}}}, "sim": {"noise_pos": noise}}
    )
    compiled = Plant(cfg, options, mode=mode, compiled=True)
    python = Plant(cfg, options, mode=mode, compiled=False)
    assert (compiled.code_path, python.code_path) == ("compiled", "python")
    commands = _commands(80, seed=4)
    a, reports_a = _rollout(compiled, commands, duration)
    b, reports_b = _rollout(python, commands, duration)
    if duration:  # a test over a manoeuvre, not a hover
        assert np.abs(b[-1, 7:10]).max() > 0.05
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
    if mode == "rotors":
        saturated = [r.saturated for r in reports_b]
        assert 10 <= sum(saturated) < 80  # both branches ran
        assert [r.saturated for r in reports_a] == saturated
        for ra, rb in zip(reports_a, reports_b):
            assert abs(ra.rollpitch_scale - rb.rollpitch_scale) <= TOL
    else:
        assert reports_a == reports_b == [None] * 80


def test_rotor_commands_and_bad_torques_take_the_python_path_unchanged():
    """A RotorCommand steps as on the Python path (within 1e-12), and a wrong number of joint torques is
    refused with the same message on both paths."""
    compiled, python = Plant(CFG, compiled=True), Plant(CFG, compiled=False)
    u = RotorCommand(thrusts=np.full(6, 9.0), tau_arm=np.array([0.1, -0.2, 0.3]))
    for plant in (compiled, python):
        plant.reset(State.hover(3, pos=np.array([0.0, 0.0, 1.0])), seed=0)
    np.testing.assert_allclose(_vec(compiled.step(u, 0.05)), _vec(python.step(u, 0.05)), rtol=0, atol=TOL)
    bad = Inputs(30.0, np.zeros(3), np.zeros(2))
    for plant in (compiled, python):
        with pytest.raises(ValueError, match="tau_arm: expected 3 joint torques, got 2"):
            plant.step(bad, 0.025)


def test_compiled_read_out_is_the_python_read_out_of_any_quaternion():
    """The kernel's Euler angles of 500 random (unnormalised) quaternions, 50 of them at the ±90° pitch
    singularity, equal read_state's within 1e-12 rad (both compute the same five matrix entries of the
    normalised quaternion and clamp the pitch's sine to [-1, 1])."""
    plant = Plant(CFG, compiled=True)
    rng = np.random.default_rng(8)
    hold = Inputs(0.0, np.zeros(3), np.zeros(3))
    for i in range(500):
        quat = rng.standard_normal(4) * rng.uniform(0.5, 2.0)
        if i < 50:  # pitch ∓90°: 2 (x z − w y) = ±|q|² for w = 1, y = ∓1, x = ∓z
            s = 1.0 if i < 25 else -1.0
            quat = np.array([1.0, -s * 0.3, s, 0.3]) * rng.uniform(0.5, 2.0)
        plant.data.qpos[3:7] = quat
        plant.data.qpos[7:] = rng.uniform(-1, 1, 3)
        plant.data.qvel[:] = rng.standard_normal(9)
        got = plant.step(hold, 0.0)  # no physics step: the command and the read-out
        want = read_state(plant.data.qpos, plant.data.qvel)
        np.testing.assert_allclose(_vec(got), _vec(want), rtol=0, atol=TOL)


def test_compiled_sample_flags_a_non_finite_state():
    """write_sample on the compiled path says False for a NaN or an infinity in qpos or qvel, True
    otherwise (as the Python path)."""
    raw = np.empty(Plant(CFG).sample_layout.width)
    for compiled in (True, False):
        plant = Plant(CFG, compiled=compiled)
        assert plant.write_sample(raw) is True
        plant.data.qvel[7] = np.nan
        assert plant.write_sample(raw) is False
        plant.data.qvel[7] = 0.0
        plant.data.qpos[0] = np.inf
        assert plant.write_sample(raw) is False


@pytest.mark.skipif(not native.native_enabled(), reason="the runner's plant takes the Python path")
def test_closed_loop_record_is_the_same_on_both_plant_paths(monkeypatch):
    """5 s of paper-s1 with a 0.3 kg grasp at 2 s, gusts and a 30 % thrust loss at 3 s, under the tube
    LPV-MPC: every recorded signal but the timings within 1e-12 and the same statuses, whichever path the
    plant runs; the record says which."""
    raw = dict(get_scenario("paper-s1").raw, name="paper-s1-disturbed")
    raw["disturbances"] = {
        "payload": {"mass": 0.3, "time": 2.0},
        "wind": {"mean": [0.5, 0.0, 0.0], "gust_std": [1.0, 1.0, 0.5]},
        "rotor_failures": [{"rotor": 0, "fraction": 0.3, "time": 3.0}],
    }
    spec = scenario_from_dict(raw)
    compiled = run(spec, "lpv-mpc", CFG, duration=5.0)
    monkeypatch.setattr("aeromanip.plant.plant.kernel_available", lambda: False)
    python = run(spec, "lpv-mpc", CFG, duration=5.0)
    assert (compiled.meta.code_path["plant"], python.meta.code_path["plant"]) == ("compiled", "python")
    assert compiled.meta.status == python.meta.status == "COMPLETE"
    for key, x in python.signals.items():
        if key.startswith("time."):
            continue
        y = compiled.signals[key]
        if np.asarray(x).dtype.kind == "f":
            np.testing.assert_allclose(y, x, rtol=0, atol=TOL, err_msg=key)
        else:
            assert np.array_equal(y, x), key
