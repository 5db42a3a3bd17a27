"""Up-front checks of a run (aeromanip.validation): each check at its boundary, from closed forms.

Boundaries are probed on both sides by a relative 1e-3 (far above round-off, far below any tolerance a
user would mean), so each test fails if the check is off by more than that or missing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.controllers.registry import UnknownController
from aeromanip.experiment import run
from aeromanip.experiment.records import SIGNALS
from aeromanip.experiment.runner import DivergenceLimits
from aeromanip.params import ConfigError
from aeromanip.scenarios import get_scenario
from aeromanip.scenarios.spec import scenario_from_dict
from aeromanip.validation import (
    check_config,
    check_controllers,
    check_duration,
    check_file,
    check_inertia,
    check_record_fits,
    check_scenario,
    check_seed,
    estimate_record,
    hover_margin,
    nearest_durations,
    validate_run,
)


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


def _scenario(**tables) -> object:
    return scenario_from_dict({"name": "t", "duration": 1.0, **tables})


# ------------------------------------------------------------------------------------------------
# Inertia: principal moments of a rigid body
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "moments",
    [[0.18, 0.18, 0.3], [15e-4, 15e-4, 55e-6], [1.0, 1.0, 2.0], [2.0, 1.0, 1.0]],  # the last two: flat plates
)
def test_realisable_inertias_pass(moments):
    check_inertia(moments, "I")


@pytest.mark.parametrize(
    ("moments", "needle"),
    [
        ([0.1, 0.1, 0.3], "I_z = 0.3 exceeds I_x + I_y = 0.2"),
        ([0.5, 0.1, 0.3], "I_x = 0.5 exceeds I_y + I_z = 0.4"),
        ([1.0, 1.0, 2.0 * (1 + 1e-3)], "I_z"),
        ([0.1, -0.1, 0.1], "positive"),
    ],
)
def test_impossible_inertias_name_the_field_and_the_moment(moments, needle):
    with pytest.raises(ConfigError, match="uam.uav.inertia") as e:
        check_inertia(moments, "uam.uav.inertia")
    assert needle in str(e.value)


def test_check_config_covers_the_links(cfg):
    check_config(cfg)
    links = [dict(cfg.raw["uam"]["arm"]["links"][i]) for i in range(3)]
    links[2]["inertia"] = [1e-3, 1e-4, 1e-4]
    bad = load_config("paper", overrides={"uam": {"arm": {"links": links}}})
    with pytest.raises(ConfigError, match=r"uam\.arm\.links\[2\]\.inertia"):
        check_config(bad)


# ------------------------------------------------------------------------------------------------
# Hover thrust margin
# ------------------------------------------------------------------------------------------------
def test_hover_margin_closed_form(cfg):
    """Weight (5 + 3·0.166) kg · 9.8 m/s² = 53.8804 N; at tilt_max 0.6 rad it needs 53.8804 / cos 0.6 N."""
    h = hover_margin(cfg)
    assert h.weight_n == pytest.approx(53.8804, rel=1e-12)
    assert h.needed_n == pytest.approx(53.8804 / math.cos(0.6), rel=1e-12)
    assert h.thrust_max_n == 150.0 and h.thrust_min_n == 0.0 and h.ok
    assert h.ratio == pytest.approx(150.0 / 53.8804, rel=1e-12)
    hp = hover_margin(cfg, payload_mass=2.0)
    assert hp.weight_n == pytest.approx((5.498 + 2.0) * 9.8, rel=1e-12)


@pytest.mark.parametrize(("scale", "ok"), [(1.001, True), (0.999, False)])
def test_thrust_limit_at_the_hover_boundary(cfg, scale, ok):
    per_rotor = 53.8804 / math.cos(0.6) / 6  # 10.8805 N
    c = load_config("paper", overrides={"uam": {"uav": {"rotors": {"thrust_max": per_rotor * scale}}}})
    spec = get_scenario("hover")
    if ok:
        check_scenario(spec, c)
    else:
        with pytest.raises(ConfigError, match="uam.uav.rotors.thrust_max") as e:
            check_scenario(spec, c)
        assert "needs 65.28 N" in str(e.value)


def test_the_scenarios_payload_counts(cfg):
    """25 N per rotor holds (5.498 + m) · 9.8 / cos 0.6 <= 150 N up to m = 7.285 kg."""
    limit = 150.0 * math.cos(0.6) / 9.8 - 5.498
    check_scenario(_scenario(disturbances={"payload": {"mass": limit * 0.999, "time": 1.0}}), cfg)
    with pytest.raises(ConfigError, match="payload"):
        check_scenario(_scenario(disturbances={"payload": {"mass": limit * 1.001, "time": 1.0}}), cfg)


def test_a_minimum_thrust_above_the_weight_is_refused():
    c = load_config("paper", overrides={"uam": {"uav": {"rotors": {"thrust_min": 53.8804 / 6 * 1.001}}}})
    with pytest.raises(ConfigError, match="uam.uav.rotors.thrust_min"):
        check_scenario(get_scenario("hover"), c)


# ------------------------------------------------------------------------------------------------
# Scenario against the configuration
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("rotor", "ok"), [(5, True), (6, False), (99, False)])
def test_rotor_indices(cfg, rotor, ok):
    spec = _scenario(disturbances={"rotor_failures": [{"rotor": rotor, "fraction": 0.3, "time": 0.5}]})
    if ok:
        check_scenario(spec, cfg)
    else:
        with pytest.raises(ConfigError, match=r"rotor_failures\[0\]\.rotor: expected a rotor index 0\.\.5"):
            check_scenario(spec, cfg)


@pytest.mark.parametrize(("amplitude", "ok"), [(2.0, True), (2.002, False), (5.0, False)])
def test_joint_references_within_the_limits(cfg, amplitude, ok):
    """The paper's limits are ±2 rad; the square wave visits +amplitude and -amplitude."""
    spec = _scenario(joints={"amplitude": amplitude, "signs": [1, -1, 0], "period": 1.0})
    if ok:
        check_scenario(spec, cfg)
    else:
        with pytest.raises(ConfigError, match="scenario.joints.amplitude"):
            check_scenario(spec, cfg)


def test_a_joint_held_at_zero_needs_zero_within_its_limits():
    """Sign 0 holds joint 1 at 0 rad, outside q in [0.1, 2]."""
    links = [dict(x) for x in load_config("paper").raw["uam"]["arm"]["links"]]
    links[0]["q_min"] = 0.1
    c = load_config("paper", overrides={"uam": {"arm": {"links": links}}})
    with pytest.raises(ConfigError, match="joint 1 would be sent to 0 rad"):
        check_scenario(_scenario(joints={"amplitude": 0.5, "signs": [0, 1, 1], "start": 1.0}), c)


@pytest.mark.parametrize(
    ("initial", "field"),
    [
        ({"q": [2.001, 0.0, 0.0]}, r"scenario.initial.q\[0\]"),
        ({"dq": [0.0, -6.01, 0.0]}, r"scenario.initial.dq\[1\]"),
        ({"euler": [1.4 * 1.001, 0.0, 0.0]}, "scenario.initial.euler"),
        ({"euler": [0.0, -1.4 * 1.001, 0.0]}, "scenario.initial.euler"),
        ({"omega": [0.0, 0.0, 30.0 * 1.001]}, "scenario.initial.omega"),
        ({"pos": [5.0 * 1.001, 0.0, 0.0]}, "scenario.initial.pos"),
    ],
)
def test_initial_state_outside_the_limits(cfg, initial, field):
    with pytest.raises(ConfigError, match=field):
        check_scenario(_scenario(initial=initial), cfg)


def test_initial_state_just_inside_the_limits_passes(cfg):
    """Tilt acos(cos φ cos θ) of (0.9, 0.9) is 1.1587 rad < 1.4; |pos - ref(0)| = 4.995 m < 5."""
    spec = _scenario(initial={"euler": [0.9, 0.9, 3.0], "pos": [4.995, 0.0, 0.0], "omega": [29.9, 0, 0]})
    check_scenario(spec, cfg)


def test_the_divergence_limits_are_the_runs(cfg):
    spec = _scenario(initial={"euler": [1.0, 0.0, 0.0]})
    check_scenario(spec, cfg)
    with pytest.raises(ConfigError, match="limit 0.9 rad"):
        check_scenario(spec, cfg, DivergenceLimits(tilt=0.9))


# ------------------------------------------------------------------------------------------------
# Duration, seed
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("duration", "steps"), [(0.025, 1), (0.3, 12), (1.0, 40), (40.0, 1600), (1e6, 40_000_000)]
)
def test_whole_numbers_of_periods(duration, steps):
    assert check_duration(duration, 0.025) == steps


@pytest.mark.parametrize(
    ("duration", "pair"),
    [(0.001, (0.025, 0.05)), (0.0, (0.025, 0.05)), (0.0333, (0.025, 0.05)), (40.01, (40.0, 40.025))],
)
def test_other_durations_name_the_two_nearest(duration, pair):
    assert nearest_durations(duration, 0.025) == pair
    with pytest.raises(ConfigError, match="--duration") as e:
        check_duration(duration, 0.025, "--duration")
    assert f"nearest valid durations: {pair[0]:g} s or {pair[1]:g} s" in str(e.value)


@pytest.mark.parametrize("duration", [-1.0, math.nan, math.inf, True, "1"])
def test_non_durations(duration):
    with pytest.raises(ConfigError, match="duration"):
        check_duration(duration, 0.025)


@pytest.mark.parametrize("seed", [0, 7, 2**63 - 1, np.int64(3)])
def test_valid_seeds(seed):
    assert check_seed(seed) == int(seed)


@pytest.mark.parametrize("seed", [-3, 2**63, 1.5, True, "1"])
def test_invalid_seeds(seed):
    with pytest.raises(ConfigError, match="--seed: expected an integer from 0"):
        check_seed(seed, "--seed")


# ------------------------------------------------------------------------------------------------
# Record size
# ------------------------------------------------------------------------------------------------
def test_record_estimate_counts_every_signal():
    """Independent count from the signal catalogue: float64 8 B per value, status strings 32 UCS-4
    characters (128 B), fallback flags 1 B; 3 joints, 6 rotors (token ``r``)."""

    def size_of(s: str) -> int:
        return 6 if s == "r" else 3 * int(s[:-1] or 1) if s.endswith("n") else int(s)

    def width(shape):
        return int(np.prod([size_of(s) for s in shape]))

    row = 0
    for name, (shape, _, _) in SIGNALS.items():
        size = 128 if name.startswith("status.") else 1 if name.startswith("fallback.") else 8
        row += size * width(shape)
    est = estimate_record(1600, 3)
    assert est.row_bytes == row and est.samples == 1601
    assert est.disk_bytes == row * 1601 and est.memory_bytes == 2 * row * 1601


def test_a_record_larger_than_memory_or_disk_is_refused_with_the_estimate():
    est = estimate_record(40_000_000, 3)  # 1e6 s at 0.025 s
    with pytest.raises(ConfigError, match="fits in memory") as e:
        check_record_fits(est, available_memory=10**9, field_path="--duration")
    assert str(e.value).startswith("--duration:") and "40000001 samples" in str(e.value)
    with pytest.raises(ConfigError, match="fits on the disk"):
        check_record_fits(est, "x", available_memory=10**15, free_disk=10**9)
    check_record_fits(est, "x", available_memory=10**15, free_disk=10**12)


def test_validate_run_of_the_paper_scenarios(cfg):
    plan = validate_run(cfg, get_scenario("paper-s1"))
    assert (plan.steps, plan.duration_s, plan.control_dt_s, plan.seed) == (1600, 40.0, 0.025, 0)
    with pytest.raises(ConfigError, match="scenario.duration"):
        validate_run(cfg, scenario_from_dict({"name": "t", "duration": 0.0333}))


def test_run_refuses_what_validation_refuses(cfg):
    with pytest.raises(ConfigError, match="nearest valid durations: 0.025 s or 0.05 s"):
        run("hover", "geometric", cfg, duration=0.0333)
    with pytest.raises(ConfigError, match="seed"):
        run("hover", "geometric", cfg, duration=0.05, seed=-3)
    with pytest.raises(ConfigError, match="rotor_failures"):
        run(_scenario(disturbances={"rotor_failures": [{"rotor": 6}]}), "geometric", cfg, duration=0.05)


# ------------------------------------------------------------------------------------------------
# Controllers, files
# ------------------------------------------------------------------------------------------------
def test_controller_names(monkeypatch):
    sel = check_controllers(["lpv-mpc", "geometric", "lpv-mpc"], "--controllers")
    assert sel.run == ("lpv-mpc", "geometric") and sel.skipped == {}
    with pytest.raises(
        UnknownController, match="--controllers: unknown controller 'foo'; registered: ertf, ertf-fd"
    ):
        check_controllers(["lpv-mpc", "foo"], "--controllers")
    import aeromanip.controllers.registry as registry

    monkeypatch.setattr(registry, "unavailable_reason", lambda n: "pip install x" if n == "lpv-mpc" else None)
    sel = check_controllers(["lpv-mpc", "geometric"])
    assert sel.run == ("geometric",) and sel.skipped == {"lpv-mpc": "not available: pip install x"}


def test_check_file_kinds(tmp_path):
    assert check_file("paper-s1").kind == "scenario" and check_file("paper-s1").ok
    assert check_file("paper").kind == "config" and check_file("paper").ok
    both = tmp_path / "both.toml"
    both.write_text('name = "x"\n[uam]\ngravity = 9.8\n')
    r = check_file(both)
    assert not r.ok and "a config (tables uam, controller, sim) or a scenario" in r.error
    weak = tmp_path / "weak.toml"
    weak.write_text('base = "paper"\n[uam.uav.rotors]\nthrust_max = 5.0\n')
    r = check_file(weak)
    assert (r.kind, r.ok) == ("config", False) and r.error.startswith("uam.uav.rotors.thrust_max")
    r = check_file(tmp_path / "missing.toml")
    assert not r.ok and r.error.startswith("file:")


def test_absurdly_long_duration_is_one_line_not_an_overflow():
    """A duration beyond 2**53 control periods (found by the CLI fuzz test: 1.387e303 s) is refused with
    the bound, before any size estimate can overflow."""
    with pytest.raises(ConfigError, match=r"at most 2\.2517998\d*e\+14 s \(2\*\*53 control periods"):
        check_duration(1.3871089003567253e303, 0.025, "--duration")
    assert check_duration(2**53 * 0.025, 0.025) == 2**53
