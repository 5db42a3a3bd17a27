"""End-effector kinematics against MuJoCo's ``ee`` site (an independent implementation), and the error."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aeromanip.campaigns.end_effector import ee_position, end_effector_errors
from aeromanip.config import load_config
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run
from aeromanip.plant import Plant
from aeromanip.types import State


def test_ee_position_matches_the_mujoco_site():
    cfg = load_config("paper")
    plant = Plant(cfg)
    rng = np.random.default_rng(7)
    for _ in range(20):
        s = State(
            pos=rng.uniform(-2, 2, 3),
            vel=np.zeros(3),
            euler=rng.uniform(-0.6, 0.6, 3),
            omega=np.zeros(3),
            q=rng.uniform(-1.5, 1.5, 3),
            dq=np.zeros(3),
        )
        plant.reset(s, seed=0)
        mujoco.mj_kinematics(plant.model, plant.data)
        site = plant.data.site("ee").xpos
        # Tolerance 1e-12 m: both are products of a few rotations of 0.33 m vectors (round-off).
        assert ee_position(cfg.uam, s.pos, s.euler, s.q) == pytest.approx(site, abs=1e-12)
    plant.close()


def test_end_effector_errors_of_a_run():
    cfg = load_config("paper")
    rec = run("paper-s1", make_controller("geometric", cfg), cfg, duration=1.0, name="geometric")
    e = end_effector_errors(rec, cfg.uam)
    # Set properties: max >= rmse >= iae / T > 0; at t = 0 the state is on the reference (error 0).
    T = rec.t[-1] - rec.t[0]
    assert e.max >= e.rmse >= e.iae / T > 0.0
    first = ee_position(cfg.uam, rec["state.pos"][0], rec["state.euler"][0], rec["state.q"][0])
    ref0 = ee_position(cfg.uam, rec["ref.pos"][0], rec["state.euler"][0], rec["ref.q"][0])
    assert np.linalg.norm(first - ref0) < 1e-12
