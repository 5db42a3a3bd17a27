"""Campaign files, grid expansion, refusals, the table's flattening and the report's statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip.campaigns.execute import _refusal
from aeromanip.campaigns.grid import expand, set_path
from aeromanip.campaigns.report import median_ci, paired_wins, rate_ci
from aeromanip.campaigns.spec import campaign_from_dict
from aeromanip.campaigns.table import flatten
from aeromanip.config import load_config
from aeromanip.params import ConfigError
from aeromanip.scenarios import get_scenario, scenario_from_dict


def _doc(**axes):
    return {
        "name": "t",
        "config": "paper",
        "scenarios": ["paper-s1"],
        "controllers": ["geometric", "lpv-mpc"],
        "seeds": 3,
        "duration": 1.0,
        "axes": axes,
    }


# ------------------------------------------------------------------------------------------------
# Parsing
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"name": ""}, "name"),
        ({"seeds": 0}, "seeds"),
        ({"controllers": ["nope"]}, "controllers"),
        ({"duration": -1.0}, "duration"),
        ({"colour": 1}, "colour"),
        ({"axes": {"uam.uav.mass": {"values": [5.0]}}}, 'axes."uam.uav.mass"'),
        ({"axes": {"plant.uam.uav.mass": {"values": [5.0], "uniform": [1, 2]}}}, 'axes."plant.uam.uav.mass"'),
        ({"axes": {"plant.uam.uav.mass": {"uniform": [2.0, 1.0]}}}, 'axes."plant.uam.uav.mass".uniform'),
        ({"axes": {"plant.uam.uav.mass": {"values": []}}}, 'axes."plant.uam.uav.mass".values'),
    ],
)
def test_bad_campaign_names_the_key(change, field):
    with pytest.raises(ConfigError) as exc:
        campaign_from_dict(_doc() | change)
    assert exc.value.field == field


def test_bad_axis_value_names_the_axis_before_any_run():
    # A typo in a config key and a negative mass: both rejected by Config.from_dict, blamed on the axis.
    for axes, key in (
        ({"plant.uam.uav.mas": {"values": [5.0]}}, 'axes."plant.uam.uav.mas"'),
        ({"config.uam.uav.mass": {"values": [5.0, -1.0]}}, 'axes."config.uam.uav.mass"'),
        (
            {"scenario.disturbances.payload.mass": {"values": [-0.3]}},
            'axes."scenario.disturbances.payload.mass"',
        ),
        ({"plant.uam.arm.links.5.mass": {"values": [0.1]}}, 'axes."plant.uam.arm.links.5.mass"'),
    ):
        with pytest.raises(ConfigError) as exc:
            expand(campaign_from_dict(_doc(**axes)))
        assert str(exc.value).startswith(key), str(exc.value)
        assert "\n" not in str(exc.value)


def test_set_path_creates_tables_and_appends_one_array_element():
    doc = {"a": [{"x": 1}]}
    set_path(doc, ("a", "1", "x"), 2, "w")
    set_path(doc, ("b", "0", "y"), 3, "w")
    set_path(doc, ("c", "d"), 4, "w")
    assert doc == {"a": [{"x": 1}, {"x": 2}], "b": [{"y": 3}], "c": {"d": 4}}
    with pytest.raises(ConfigError):
        set_path(doc, ("a", "3", "x"), 1, "w")  # past the end (length 2)


# ------------------------------------------------------------------------------------------------
# Expansion
# ------------------------------------------------------------------------------------------------
def test_grid_without_randomness_runs_once_per_point():
    # 2 masses x 2 noise levels: the noise-free points run once, the noisy ones 3 times (seeds = 3).
    spec = campaign_from_dict(
        _doc(
            **{"plant.uam.uav.mass": {"values": [5.0, 5.5]}, "config.sim.noise_pos": {"values": [0.0, 0.01]}}
        )
    )
    runs = expand(spec)
    assert len(runs) == 2 * (1 + 3) * 2
    quiet = [r for r in runs if r.axis_values["config.sim.noise_pos"] == 0.0]
    assert {r.seed for r in quiet} == {0} and not any(r.random for r in quiet)
    # plant. changes only the plant's config; config. both.
    r = next(r for r in runs if r.axis_values["plant.uam.uav.mass"] == 5.5)
    assert r.plant_config["uam"]["uav"]["mass"] == 5.5 and r.controller_config["uam"]["uav"]["mass"] == 5.0
    assert r.mismatch and r.plant_config["sim"]["noise_pos"] == r.controller_config["sim"]["noise_pos"]
    # Ids: distinct, and the same on a second expansion (content hashes).
    assert len({r.run_id for r in runs}) == len(runs)
    assert [r.run_id for r in expand(spec)] == [r.run_id for r in runs]


def test_common_random_numbers():
    spec = campaign_from_dict(
        _doc(
            **{
                "plant.uam.arm.links.*.mass": {"uniform": [0.14, 0.20]},
                "plant.uam.uav.mass": {"values": [5.0, 6.0]},
            }
        )
    )
    runs = expand(spec)
    assert len(runs) == 2 * 3 * 2  # a uniform axis makes every point random
    draws = {}
    for r in runs:
        masses = [link["mass"] for link in r.plant_config["uam"]["arm"]["links"]]
        assert masses == r.axis_values["plant.uam.arm.links.*.mass"]
        assert all(0.14 <= m <= 0.20 for m in masses) and len(set(masses)) == 3  # one draw per link
        draws.setdefault(r.seed, set()).add(tuple(masses))
        assert [link["mass"] for link in r.controller_config["uam"]["arm"]["links"]] == [0.166] * 3
    # Seed i: the same draws at both grid points and for both controllers; different seeds differ.
    assert all(len(v) == 1 for v in draws.values())
    assert len({next(iter(v)) for v in draws.values()}) == 3


def test_random_axis_values_change_the_run_id_with_the_seed_only():
    spec = campaign_from_dict(_doc(**{"config.sim.noise_pos": {"values": [0.01]}}))
    runs = expand(spec)
    by = {(r.controller, r.seed): r.run_id for r in runs}
    assert len(set(by.values())) == len(by) == 2 * 3


# ------------------------------------------------------------------------------------------------
# Refusals
# ------------------------------------------------------------------------------------------------
def test_refusal_thrust_against_weight():
    """The campaign refuses what the up-front checks refuse. Closed form: 6 rotors x 25 N = 150 N must hold
    the weight at the LMPC's tilt_max 0.6 rad, (m_total + payload) g / cos 0.6 with m_total = 5 + 3 x 0.166
    = 5.498 kg and g = 9.8 m/s^2: a 7.0 kg payload needs 148.4 N (runs), 7.5 kg 154.3 N (refused). A rotor
    fault is a run-time outcome, not a refusal; a rotor index the plant does not have is refused."""
    cfg = load_config("paper")
    base = dict(get_scenario("paper-s1").raw)
    ok = scenario_from_dict(base | {"disturbances": {"payload": {"mass": 7.0, "time": 1.0}}})
    heavy = scenario_from_dict(base | {"disturbances": {"payload": {"mass": 7.5, "time": 1.0}}})
    assert _refusal(cfg, ok) is None
    reason = _refusal(cfg, heavy)
    assert reason is not None and "150 N" in reason and "154.3 N" in reason
    fail = {"rotor_failures": [{"rotor": 0, "fraction": 0.3, "time": 1.0}]}
    assert (
        _refusal(cfg, scenario_from_dict(base | {"disturbances": fail | {"payload": {"mass": 7.0}}})) is None
    )
    missing = scenario_from_dict(base | {"disturbances": {"rotor_failures": [{"rotor": 6, "fraction": 0.3}]}})
    assert "rotor index 0..5" in _refusal(cfg, missing)


# ------------------------------------------------------------------------------------------------
# Table and statistics
# ------------------------------------------------------------------------------------------------
def test_flatten():
    doc = {"iae": {"x": 1.0}, "tube": {"a": {"b": 2}}, "v": [1, 2.5], "s": ["a"], "n": 3}
    assert flatten(doc) == {"iae.x": 1.0, "tube.a.b": 2, "v.0": 1.0, "v.1": 2.5, "s": '["a"]', "n": 3}


def test_rate_ci_is_wilson():
    # Wilson score interval, closed form with z = 1.959964 (two-sided 95 %).
    k, n, z = 7, 20, 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    iv = rate_ci(k, n)
    assert iv.value == pytest.approx(0.35, abs=1e-15)
    assert (iv.low, iv.high) == pytest.approx((centre - half, centre + half), abs=1e-12)


def test_median_ci_brackets_the_median_within_the_data():
    x = np.random.default_rng(3).normal(size=41)
    iv = median_ci(x)
    assert iv.value == pytest.approx(float(np.median(x)), abs=0.0) and iv.n == 41
    assert x.min() <= iv.low < iv.value < iv.high <= x.max()
    assert median_ci(x) == iv  # fixed resampling seed: the same interval every time
    single = median_ci([2.0])
    assert (single.value, single.low, single.high, single.n) == (2.0, 2.0, 2.0, 1)


def test_paired_wins():
    def row(c, seed, v, status="COMPLETE"):
        return {"controller": c, "scenario": "s", "point": 0, "seed": seed, "status": status, "iae.x": v}

    rows = [
        row("a", 0, 1.0), row("b", 0, 2.0),  # a wins
        row("a", 1, 3.0), row("b", 1, 2.0),  # b wins
        row("a", 2, 9.0), row("b", 2, 1.0, "DIVERGED"),  # a wins: b did not complete
        row("a", 3, 1.0, "DIVERGED"), row("b", 3, 1.0, "NAN"),  # neither: left out
        row("a", 4, 1.0),  # unpaired: left out
    ]  # fmt: skip
    metric = lambda r: r["iae.x"] if r["status"] == "COMPLETE" else None  # noqa: E731
    iv = paired_wins(rows, "a", "b", metric)
    assert (iv.value, iv.n) == (pytest.approx(2 / 3), 3)
    assert paired_wins(rows, "b", "a", metric).value == pytest.approx(1 / 3)


def test_run_row_columns(tmp_path):
    import json

    from aeromanip.campaigns.table import run_row

    run = {
        "run_id": "r",
        "controller": "c",
        "scenario": "s",
        "point": 0,
        "seed": 1,
        "random": True,
        "mismatch": True,
        "status": "COMPLETE",
        "message": "",
        "axis_values": {"plant.a.*.m": [0.1, 0.2], "scenario.w": [1.0, 0.5], "plant.b": 5.0},
        "random_axes": ["plant.a.*.m"],
        "loop_s": 0.5,
    }
    (tmp_path / "run.json").write_text(json.dumps(run))
    (tmp_path / "metrics.json").write_text(
        json.dumps({"status": "COMPLETE", "iae": {"x": 0.25}, "new": {"k": 1}})
    )
    row = run_row(tmp_path)
    # A drawn axis over '*': one column per element; a grid value that is a list: its JSON text.
    assert row["axis:plant.a.*.m.0"] == 0.1 and row["axis:plant.a.*.m.1"] == 0.2
    assert row["axis:scenario.w"] == "[1.0, 0.5]" and row["axis:plant.b"] == 5.0
    # Every metric, also one the table does not know of, flattened; the timing under time:.
    assert row["iae.x"] == 0.25 and row["new.k"] == 1 and row["time:loop_s"] == 0.5 and "status" in row
