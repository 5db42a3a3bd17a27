"""Conformance: MuJoCo's forward dynamics (wrench mode) equal the symbolic model with exact coupling.

Expected values come from ``UAMModel(cfg.uam, coupling="exact").forward_dynamics`` (the Newton-Euler
derivation of src/aeromanip/modelling); MuJoCo's come from mj_forward -> qacc, converted by the plant
(free joint: ζ̈ inertial, ω̇ body). Tolerance: max abs error <= 1e-8 * |acceleration|.
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.modelling import UAMModel
from aeromanip.plant import Plant
from conftest import PLANT_OTHER_ARM, random_inputs, random_state

OTHER_ARM = PLANT_OTHER_ARM


@pytest.mark.parametrize("overrides", [None, OTHER_ARM], ids=["paper-arm", "xy-arm-with-mount-offset"])
def test_mujoco_accelerations_equal_exact_model(overrides):
    cfg = load_config("paper", overrides)
    n = cfg.uam.n_joints
    plant = Plant(cfg, mode="wrench")
    model = UAMModel(cfg.uam, coupling="exact")
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(250):
        s, u = random_state(rng, n), random_inputs(rng, cfg)
        mj = plant.forward_dynamics(s, u)
        ref = model.forward_dynamics(s, u)
        a_mj = np.concatenate([mj.acc, mj.domega, mj.ddq])
        a_ref = np.concatenate([ref.acc, ref.domega, ref.ddq])
        worst = max(worst, float(np.max(np.abs(a_mj - a_ref)) / np.linalg.norm(a_ref)))
    print(f"max |qacc_mujoco - model| / |acc| = {worst:.2e}")
    assert worst <= 1e-8, worst
