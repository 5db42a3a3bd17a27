"""The design cache is keyed by what a design reads: its parameter fields and the source of the design code.

Keys are compared, not designs: a key that changes recomputes the design, an equal key reuses it. Source
edits are made on a copy of the package in a temporary folder and fingerprinted in a fresh interpreter.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import aeromanip
from aeromanip import load_config
from aeromanip.controllers.arm import arm_design_key
from aeromanip.controllers.attitude import attitude_design_key, attitude_lag
from aeromanip.controllers.design_cache import DESIGN_MODULES
from aeromanip.modelling import UAMModel
from aeromanip.sets import cache_key


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


@pytest.fixture(scope="module")
def model(cfg):
    return UAMModel(cfg.uam, "paper")


def _keys(cfg, model) -> tuple[str, str]:
    att = attitude_design_key(cfg, model, lag=attitude_lag(cfg))
    return cache_key(att), cache_key(arm_design_key(cfg, model))


def _with_controller(cfg, **changes):
    return dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller, **changes))


def test_online_settings_keep_both_designs(cfg, model):
    """K_η, the horizons and the options of the online step are read by no design: both keys unchanged."""
    base = _keys(cfg, model)
    changed = _with_controller(
        cfg,
        attitude_gain=3.0,
        exact_allocation=True,
        rate_feedforward=True,
        attitude=dataclasses.replace(cfg.controller.attitude, horizon=7, state_max=cfg.controller.attitude.P),
        arm=dataclasses.replace(cfg.controller.arm, horizon=9),
    )
    assert _keys(changed, model) == base


def test_design_settings_change_their_design(cfg, model):
    """A field a design reads changes that design's key; the envelope is read by both."""
    att, arm = _keys(cfg, model)
    weight = dataclasses.replace(cfg.controller.arm, terminal_rate_weight=1.0)
    new_att, new_arm = _keys(_with_controller(cfg, arm=weight), model)
    assert new_att == att and new_arm != arm
    seed = dataclasses.replace(cfg.controller.attitude, design_seed=1)
    assert _keys(_with_controller(cfg, attitude=seed), model)[0] != att
    env = dataclasses.replace(cfg.controller.tube, omega=1.0)
    new_att, new_arm = _keys(_with_controller(cfg, tube=env), model)
    assert new_att != att and new_arm != arm


def test_default_written_out_shares_the_key(cfg, model, tmp_path):
    """A TOML that writes a default out has the key of the one that leaves it out (keys are parsed values)."""
    path = tmp_path / "explicit.toml"
    path.write_text('base = "paper"\n[controller.tube]\ninput_fraction = 0.5\n')
    assert _keys(load_config(str(path)), model) == _keys(cfg, model)


def _fingerprint(src: Path) -> str:
    code = "from aeromanip.controllers.design_cache import design_fingerprint as f; print(f())"
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_source_edits_online_hit_design_miss(tmp_path):
    """Editing the online loop, the MPC step or a monitor keeps the fingerprint; editing design code
    changes it."""
    package = Path(aeromanip.__file__).parent
    src = tmp_path / "src"
    shutil.copytree(package, src / "aeromanip", ignore=shutil.ignore_patterns("__pycache__"))
    base = _fingerprint(src)
    controllers = src / "aeromanip" / "controllers"
    for online in ("attitude/loop.py", "arm/loop.py", "tube/mpc.py", "monitors.py", "cascade.py"):
        with (controllers / online).open("a") as fh:
            fh.write("\n# an edit to online code\n")
    assert _fingerprint(src) == base
    with (controllers / "tube" / "design.py").open("a") as fh:
        fh.write("\n# an edit to design code\n")
    assert _fingerprint(src) != base


def test_design_modules_hold_no_online_code():
    """The fingerprinted modules are design code: none of the online loops, the MPC step or the monitors."""
    online = {
        "aeromanip.controllers.attitude.loop",
        "aeromanip.controllers.arm.loop",
        "aeromanip.controllers.tube.mpc",
        "aeromanip.controllers.tube.kernel",
        "aeromanip.controllers.monitors",
    }
    assert not online & set(DESIGN_MODULES)
