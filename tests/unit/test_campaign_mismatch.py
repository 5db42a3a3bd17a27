"""Model mismatch: a plant built from another configuration than the controllers'."""

from __future__ import annotations

import numpy as np

from aeromanip.config import load_config
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run


def test_plant_cfg_sets_the_physics_and_both_digests_are_recorded():
    cfg = load_config("paper")
    heavy = load_config("paper", {"uam": {"uav": {"mass": 6.0}}})
    cascade = make_controller("geometric", cfg)
    nominal = run("hover", cascade, cfg, duration=1.0, name="geometric")
    mismatch = run("hover", cascade, cfg, duration=1.0, name="geometric", plant_cfg=heavy)
    same = run("hover", cascade, cfg, duration=1.0, name="geometric", plant_cfg=load_config("paper"))
    m, n = mismatch.meta, nominal.meta
    assert n.plant_config is None and n.config_digest == n.plant_config_digest != ""
    assert m.config_digest == n.config_digest and m.plant_config_digest != m.config_digest
    assert m.plant_config["uam"]["uav"]["mass"] == 6.0 and m.config["uam"]["uav"]["mass"] == 5.0
    # An equal plant config gives the nominal run bit for bit; a 1 kg heavier body sags below hover
    # (the controllers' feedforward is for 5 kg): its altitude error after 1 s is larger.
    assert same.equal_signals(nominal) and same.meta.plant_config_digest == n.config_digest
    ez = lambda r: abs(r["state.pos"][-1, 2] - r["ref.pos"][-1, 2])  # noqa: E731
    assert ez(mismatch) > ez(nominal) + 1e-3
    assert np.all(mismatch["applied.f_z"][1:] > 0.0)
