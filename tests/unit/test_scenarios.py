"""Scenario registry, TOML loading and references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip.params import ConfigError
from aeromanip.scenarios import (
    ScenarioReference,
    UnknownScenario,
    get_scenario,
    load_scenario_file,
    scenario_from_dict,
    scenario_names,
)

W = 2.0 * math.pi / 20.0  # the scenario's ω


def _design_s1(t: float) -> tuple[np.ndarray, np.ndarray]:
    """paper-s1 exactly as its documented formulas (docs/running.md; the independent expected value)."""
    pos = np.array([1.5 * math.sin(W * t), 1.5 * math.cos(W * t) - 1.5, 1.0 + 0.1 * t])
    if t < 5.0:
        q = np.zeros(3)
    else:
        level = 0.33 if ((t - 5.0) % 5.0) < 2.5 else -0.33
        q = level * np.array([1.0, -1.0, 1.0])
    return pos, q


def _design_s2(t: float) -> tuple[np.ndarray, np.ndarray]:
    w = 1.5 * W
    pos = np.array([3.0 * math.sin(w * t), 3.0 * math.cos(w * t) - 3.0, 1.0 + 0.1 * t])
    period = 5.0 / 1.5
    if t < 5.0:
        q = np.zeros(3)
    else:
        level = 0.55 if ((t - 5.0) % period) < period / 2 else -0.55
        q = level * np.array([1.0, -1.0, 1.0])
    return pos, q


def test_registry_lists_the_versioned_scenarios():
    assert scenario_names() == ["hover", "paper-s1", "paper-s2", "tune"]
    for name in scenario_names():
        s = get_scenario(name)
        assert s.version >= 1 and s.key == f"{name}@{s.version}"
    assert get_scenario("paper-s1").duration == 40.0
    assert get_scenario("paper-s2").duration == 40.0


@pytest.mark.parametrize(("name", "design"), [("paper-s1", _design_s1), ("paper-s2", _design_s2)])
def test_paper_references_match_design_md(name, design):
    """Position and joint references equal the documented formulas to 1e-12 (expected: the closed forms
    above). Sample times avoid the joint switching instants by 1e-6 s (there the two sides may round
    differently)."""
    ref = ScenarioReference(get_scenario(name), 3)
    rng = np.random.default_rng(0)
    for t in np.concatenate([rng.uniform(0.0, 40.0, 500), [0.0, 4.9, 5.0 + 1e-6, 39.999]]):
        r = ref(float(t))
        pos, q = design(float(t))
        np.testing.assert_allclose(r.pos, pos, atol=1e-12, rtol=0)
        np.testing.assert_allclose(r.q, q, atol=1e-12, rtol=0)
        assert r.yaw == 0.0
        assert np.all(r.dq == 0.0) and np.all(r.ddq == 0.0)


def test_hover_moves_only_the_joints():
    ref = ScenarioReference(get_scenario("hover"), 3)
    for t in (0.0, 1.0, 2.5, 7.0, 19.0):
        r = ref(t)
        np.testing.assert_array_equal(r.pos, [0.0, 0.0, 1.0])
        np.testing.assert_array_equal(r.vel, np.zeros(3))
    assert np.all(ref(1.0).q == 0.0)
    np.testing.assert_array_equal(ref(2.5).q, [0.33, -0.33, 0.33])
    np.testing.assert_array_equal(ref(5.0).q, [-0.33, 0.33, -0.33])


@pytest.mark.parametrize("name", ["paper-s1", "paper-s2"])
def test_velocity_and_acceleration_are_the_analytic_derivatives(name):
    """vel, acc equal central differences of pos (h = 1e-4 s): truncation |p'''| h²/6 < 1e-8 plus round-off
    1e-16/h ~ 1e-12; tolerance 1e-6 m/s (m/s²)."""
    ref = ScenarioReference(get_scenario(name), 3)
    h = 1e-4
    for t in np.linspace(0.3, 39.7, 50):
        r = ref(t)
        vel_fd = (ref(t + h).pos - ref(t - h).pos) / (2 * h)
        acc_fd = (ref(t + h).vel - ref(t - h).vel) / (2 * h)
        np.testing.assert_allclose(r.vel, vel_fd, atol=1e-6)
        np.testing.assert_allclose(r.acc, acc_fd, atol=1e-6)


def test_preview_matches_pointwise_reference():
    """The LMPC's (k, 6) preview equals the pointwise reference (same formulas; exact to 1e-15)."""
    ref = ScenarioReference(get_scenario("paper-s2"), 3)
    times = np.linspace(0.0, 5.0, 17)
    prev = ref.translational(times)
    for i, t in enumerate(times):
        r = ref(float(t))
        np.testing.assert_allclose(prev[i, 0::2], r.pos, atol=1e-15)
        np.testing.assert_allclose(prev[i, 1::2], r.vel, atol=1e-15)


def test_user_toml_file_with_every_parameter(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(
        """
name = "mine"
version = 2
duration = 3.0
[initial]
pos = [1.0, 2.0, 3.0]
q = [0.1, 0.0, 0.0]
[uav]
yaw = 0.5
[uav.x]
amplitude = 0.5
frequency = 2.0
phase = 0.25
offset = 1.0
[uav.z]
offset = 3.0
ramp_start = 1.0
ramp_rate = -0.2
[joints]
amplitude = 0.2
period = 2.0
signs = [0, 1, -1]
start = 0.5
[disturbances.wind]
mean = [1.0, 0.0, 0.0]
gust_std = [0.1, 0.1, 0.0]
[disturbances.payload]
mass = 0.1
time = 1.0
[[disturbances.rotor_failures]]
rotor = 2
fraction = 0.5
time = 2.0
"""
    )
    s = get_scenario(str(p))
    assert s.name == "mine" and s.version == 2 and s.source == str(p)
    ref = ScenarioReference(s, 3)
    r = ref(2.0)
    assert r.pos[0] == pytest.approx(1.0 + 0.5 * math.sin(4.0 + 0.25), abs=1e-15)
    assert r.pos[2] == pytest.approx(3.0 - 0.2, abs=1e-15)
    assert r.vel[2] == pytest.approx(-0.2, abs=1e-15)
    assert ref(0.2).vel[2] == 0.0  # before the ramp starts
    np.testing.assert_array_equal(ref(0.7).q, [0.0, 0.2, -0.2])
    np.testing.assert_array_equal(ref(1.7).q, [0.0, -0.2, 0.2])
    assert r.yaw == 0.5
    x0 = s.initial.state(3)
    np.testing.assert_array_equal(x0.pos, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(x0.q, [0.1, 0.0, 0.0])
    opts = s.disturbances.plant_options()
    assert opts.wind is not None and opts.wind.mean[0] == 1.0
    assert opts.payload is not None and opts.payload.mass == 0.1
    assert opts.rotor_failures[0].rotor == 2


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"duration": -1.0}, "scenario.duration"),
        ({"uav": {"x": {"frequency": "fast"}}}, "scenario.uav.x.frequency"),
        ({"uav": {"w": {}}}, "scenario.uav.w"),
        ({"joints": {"signs": [1, 2, 1]}}, "scenario.joints.signs"),
        ({"joints": {"period": 0.0}}, "scenario.joints.period"),
        ({"initial": {"pos": [0.0, 1.0]}}, "scenario.initial.pos"),
        ({"disturbances": {"wind": {"mean": [0, 0]}}}, "scenario.disturbances.wind.mean"),
        (
            {"disturbances": {"rotor_failures": [{"rotor": -1}]}},
            "scenario.disturbances.rotor_failures[0].rotor",
        ),
        ({"version": 0}, "scenario.version"),
        ({"colour": "red"}, "scenario.colour"),
    ],
)
def test_bad_fields_are_named(patch, field):
    base = {"name": "x", "duration": 1.0}
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(base | patch)
    assert exc.value.field == field


def test_arm_mismatch_and_unknown_names(tmp_path):
    s = get_scenario("paper-s1")
    with pytest.raises(ConfigError) as exc:
        ScenarioReference(s, 2)
    assert exc.value.field == "scenario.joints.signs"
    with pytest.raises(UnknownScenario):
        get_scenario("paper-s3")
    with pytest.raises(ConfigError):
        load_scenario_file(tmp_path / "missing.toml")


@pytest.mark.parametrize("name", ["paper-s1", "paper-s2", "hover"])
def test_evaluate_is_the_pointwise_reference_in_one_pass(name):
    """``evaluate(times, out)`` gives, at every time, the Reference that ``ref(t)`` gives, bit for bit (the
    same scalar expressions), and the LMPC preview's rows exactly; ``out`` holds [pos, vel, acc, yaw, q,
    dq] per row. Times include 0, the ramp start (5 s) and square-wave edges (2.5 s steps)."""
    ref = ScenarioReference(get_scenario(name), 3)
    times = [k * 0.025 for k in range(0, 1601, 7)] + [5.0, 7.5, 10.0, 12.5]
    out = np.full((len(times), ref.row_width), np.nan)
    refs = ref.evaluate(times, out)
    prev = ref.translational(np.array(times))
    assert len(refs) == len(times) and ref.row_width == 16
    for i, (t, r) in enumerate(zip(times, refs, strict=True)):
        p = ref(t)
        for key in ("pos", "vel", "acc", "q", "dq", "ddq"):
            assert np.array_equal(getattr(r, key), getattr(p, key)), (t, key)
        assert r.yaw == p.yaw
        assert np.array_equal(prev[i, 0::2], r.pos) and np.array_equal(prev[i, 1::2], r.vel), t
        expected_row = np.concatenate([p.pos, p.vel, p.acc, [p.yaw], p.q, p.dq])
        assert np.array_equal(out[i], expected_row), t
        assert not r.q.flags.writeable and not r.dq.flags.writeable


def test_evaluate_matches_the_documented_formulas():
    """paper-s1 through ``evaluate``: position and joint angles equal the design formulas (an independent
    implementation) to 1e-12 (round-off of a few operations on values of order 1)."""
    ref = ScenarioReference(get_scenario("paper-s1"), 3)
    times = [k * 0.025 for k in range(0, 1601, 13)]
    for t, r in zip(times, ref.evaluate(times), strict=True):
        pos, q = _design_s1(t)
        np.testing.assert_allclose(r.pos, pos, atol=1e-12, rtol=0)
        np.testing.assert_allclose(r.q, q, atol=1e-12, rtol=0)


def test_references_of_a_batch_do_not_share_their_uav_arrays():
    """Each Reference of a batch owns its pos, vel and acc: writing one leaves the others as computed."""
    ref = ScenarioReference(get_scenario("paper-s1"), 3)
    a, b = ref.evaluate([1.0, 2.0])
    before = (b.pos.copy(), b.vel.copy(), a.vel.copy(), a.acc.copy())
    a.pos[:] = 99.0
    assert np.array_equal(b.pos, before[0]) and np.array_equal(b.vel, before[1])
    assert np.array_equal(a.vel, before[2]) and np.array_equal(a.acc, before[3])
