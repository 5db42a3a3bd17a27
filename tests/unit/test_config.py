"""Configuration errors: each bad field raises one ConfigError naming the field
and what is expected; ``base = "paper"`` inherits; the CLI turns a bad config into one stderr line, exit 2."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import aeromanip
from aeromanip import ConfigError, load_config
from aeromanip.params import Context, choice, flag, integer

AXIS_Y = "[0.0, 1.0, 0.0]"


def _link(**over: str) -> str:
    """One [[uam.arm.links]] table of the paper arm (TOML text), fields replaced by ``over``."""
    fields = {
        "joint_axis": AXIS_Y,
        "joint_pos": "[0.0, 0.0, -0.33]",
        "mass": "0.166",
        "com": "[0.0, 0.0, -0.165]",
        "inertia": "[15e-4, 15e-4, 55e-6]",
    } | over
    return "[[uam.arm.links]]\n" + "".join(f"{k} = {v}\n" for k, v in fields.items())


def _arm(i: int, **over: str) -> str:
    """The paper's three links with link ``i`` changed (arrays of tables replace the base's whole array)."""
    return "".join(
        _link(**(over if j == i else {}), **({"joint_pos": "[0.0, 0.0, 0.0]"} if j == 0 else {}))
        for j in range(3)
    )


# (TOML text after `base = "paper"`, the field the message must name, words of what is expected)
BAD = {
    "negative link mass": (_arm(1, mass="-0.1"), "uam.arm.links[1].mass", "positive number"),
    "zero uav mass": ("[uam.uav]\nmass = 0.0\n", "uam.uav.mass", "positive number"),
    "non-unit axis": (_arm(0, joint_axis="[0.0, 2.0, 0.0]"), "uam.arm.links[0].joint_axis", "unit vector"),
    "zero axis": (_arm(2, joint_axis="[0.0, 0.0, 0.0]"), "uam.arm.links[2].joint_axis", "unit vector"),
    "short vector": ("[uam.uav]\ninertia = [0.18, 0.18]\n", "uam.uav.inertia", "list of 3"),
    "long vector": (_arm(1, com="[0.0, 0.0, -0.165, 0.0]"), "uam.arm.links[1].com", "list of 3"),
    "nan scalar": ("[uam.uav]\nmass = nan\n", "uam.uav.mass", "positive number"),
    "nan in vector": (_arm(0, com="[0.0, nan, -0.165]"), "uam.arm.links[0].com[1]", "finite number"),
    "inf gravity": ("[uam]\ngravity = inf\n", "uam.gravity", "positive number"),
    "unknown key": ("[uam.uav]\nmasss = 5.0\n", "uam.uav.masss", "known keys"),
    "unknown link key": (_arm(1, lenght="0.33"), "uam.arm.links[1].lenght", "known keys"),
    "unknown top-level key": ("[plant]\nx = 1\n", "plant", "known keys"),
    "string for number": ('[uam.uav]\nmass = "5"\n', "uam.uav.mass", "positive number"),
    "lag flag not a bool": ("[controller]\nactuator_lag = 1\n", "controller.actuator_lag", "true or false"),
    "rate margin past dq_max": (
        "[controller]\narm_rate_margin = 6.0\n",
        "controller.arm_rate_margin",
        "less than every link's dq_max",
    ),
    "zero ancillary scale": (
        "[controller.attitude]\nancillary_R_scale = 0.0\n",
        "controller.attitude.ancillary_R_scale",
        "positive number",
    ),
    "zero terminal rate weight": (
        "[controller.arm]\nterminal_rate_weight = 0.0\n",
        "controller.arm.terminal_rate_weight",
        "positive number",
    ),
    "terminal rate weight on the attitude": (
        "[controller.attitude]\nterminal_rate_weight = 1.0\n",
        "controller.attitude.terminal_rate_weight",
        "the computed-torque terminal law is the arm's",
    ),
    "negative check samples": (
        "[controller.tube]\ncheck_samples = -1\n",
        "controller.tube.check_samples",
        ">= 0",
    ),
    "bad base": (None, "base", "config name"),
    "base not a string": (None, "base", "config name"),
}


def _write(tmp_path, name: str) -> str:
    path = tmp_path / "bad.toml"
    if name == "bad base":
        path.write_text('base = "no-such-config"\n[uam.uav]\nmass = 6.0\n')
    elif name == "base not a string":
        path.write_text("base = 3\n")
    else:
        path.write_text('base = "paper"\n' + BAD[name][0])
    return str(path)


def _check_message(exc: ConfigError, field: str, expected: str) -> None:
    msg = str(exc)
    assert "\n" not in msg
    assert exc.field == field, msg
    assert msg.startswith(f"{field}: expected "), msg
    assert expected in msg, msg


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_field_names_field_and_expectation(tmp_path, name):
    _, field, expected = BAD[name]
    with pytest.raises(ConfigError) as err:
        load_config(_write(tmp_path, name))
    _check_message(err.value, field, expected)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_config(tmp_path / "nope.toml")
    _check_message(err.value, "config", "an existing TOML file")
    with pytest.raises(ConfigError):
        load_config("no-such-registered-name")


def test_malformed_toml(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[uam.uav\nmass = 5.0\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    _check_message(err.value, "config", "valid TOML")


def test_base_cycle(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ConfigError) as err:
        load_config(tmp_path / "a.toml")
    _check_message(err.value, "base", "without cycles")


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError) and aeromanip.ConfigError is ConfigError


def test_base_paper_inherits_everything_not_stated(tmp_path):
    p = tmp_path / "heavier.toml"
    p.write_text('base = "paper"\n[uam.uav]\nmass = 6.5\n')
    cfg, paper = load_config(p), load_config("paper")
    assert cfg.uam.uav.mass == 6.5 and paper.uam.uav.mass == 5.0
    np.testing.assert_array_equal(cfg.uam.uav.inertia, paper.uam.uav.inertia)
    assert all(
        np.array_equal(getattr(a, f), getattr(b, f))
        for a, b in zip(cfg.uam.arm.links, paper.uam.arm.links, strict=True)
        for f in (fl.name for fl in dataclasses.fields(a))
    )
    assert cfg.uam.arm.n == 3 and math.isclose(cfg.uam.m_total, 6.5 + 3 * 0.166)
    assert cfg.uam.gravity == paper.uam.gravity and cfg.sim == paper.sim
    assert cfg.controller.translation.horizon == paper.controller.translation.horizon


def test_relative_base_is_resolved_next_to_the_file(tmp_path, monkeypatch):
    sub = tmp_path / "cfgs"
    sub.mkdir()
    (sub / "mid.toml").write_text('base = "paper"\n[uam]\ngravity = 9.81\n')
    (sub / "top.toml").write_text('base = "mid.toml"\n[uam.uav]\nmass = 4.0\n')
    monkeypatch.chdir(tmp_path)  # not the folder of top.toml
    cfg = load_config(sub / "top.toml")
    assert cfg.uam.gravity == 9.81 and cfg.uam.uav.mass == 4.0 and cfg.uam.arm.n == 3


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "aeromanip", *args],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        timeout=300,
    )


@pytest.mark.parametrize(
    ("name", "field"),
    [
        ("negative link mass", "uam.arm.links[1].mass"),
        ("zero axis", "uam.arm.links[2].joint_axis"),
        ("short vector", "uam.uav.inertia"),
        ("nan scalar", "uam.uav.mass"),
        ("unknown key", "uam.uav.masss"),
        ("bad base", "base"),
        ("missing file", "config"),
        ("malformed", "config"),
    ],
)
def test_cli_bad_config_one_line_exit_2(tmp_path, name, field):
    if name == "missing file":
        cfg = str(tmp_path / "absent.toml")
    elif name == "malformed":
        cfg = str(tmp_path / "broken.toml")
        (tmp_path / "broken.toml").write_text("mass = = 1\n")
    else:
        cfg = _write(tmp_path, name)
    out = tmp_path / "out"
    r = _cli(
        "run", "hover", "--controller", "geometric", "--config", cfg, "--duration", "0.1", "--out", str(out)
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert field in lines[0] and "expected" in lines[0], lines[0]
    assert not (out / "record.npz").exists()


def test_readers_return_the_value_or_say_what_was_expected():
    """The exact messages: ``<path>: expected <what>, got <repr>`` (the form :class:`ConfigError` gives)."""
    ctx = Context()
    assert flag(False, "a.b", ctx) is False and choice("x", "y")("y", "a.b", ctx) == "y"
    assert integer(2)(3, "a.b", ctx) == 3
    cases = [
        (flag, 1, "a.b: expected true or false, got 1"),
        (integer(2), True, "a.b: expected an integer >= 2, got True"),
        (integer(2), 1, "a.b: expected an integer >= 2, got 1"),
        (integer(2), 2.0, "a.b: expected an integer >= 2, got 2.0"),
        (choice("x", "y"), "z", "a.b: expected 'x' or 'y', got 'z'"),
        (choice("x", "y"), ["x"], "a.b: expected 'x' or 'y', got ['x']"),
    ]
    for read, value, message in cases:
        with pytest.raises(ConfigError) as err:
            read(value, "a.b", ctx)
        assert str(err.value) == message and err.value.field == "a.b"
