"""Conformance: MuJoCo's forward dynamics (wrench mode) equal the symbolic model with exact coupling.

Expected values come from ``UAMModel(cfg.uam, coupling="exact").forward_dynamics`` (the Newton-Euler
derivation of src/aeromanip/modelling); MuJoCo's come from mj_forward -> qacc, converted by the plant
(free joint: ζ̈ inertial, ω̇ body). Tolerance: max abs error <= 1e-8 * |acceleration| (issue 3).
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import Inputs, State, load_config
from aeromanip.modelling import UAMModel
from aeromanip.plant import Plant
from conftest import PLANT_OTHER_ARM

OTHER_ARM = PLANT_OTHER_ARM


@pytest.mark.parametrize("overrides", [None, OTHER_ARM], ids=["paper-arm", "xy-arm-with-mount-offset"])
def test_mujoco_accelerations_equal_exact_model(overrides):
    cfg = load_config("paper", overrides)
    n = cfg.uam.n_joints
    plant = Plant(cfg, mode="wrench")
    model = UAMModel(cfg.uam, coupling="exact")
    lim = cfg.uam.arm.torque_limits
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(250):
        s = State(
            pos=rng.uniform(-2, 2, 3),
            vel=rng.uniform(-2, 2, 3),
            euler=np.array([rng.uniform(-1, 1), rng.uniform(-1.2, 1.2), rng.uniform(-np.pi, np.pi)]),
            omega=rng.uniform(-3, 3, 3),
            q=rng.uniform(-1.5, 1.5, n),
            dq=rng.uniform(-4, 4, n),
        )
        u = Inputs(f_z=rng.uniform(0, 120), tau=rng.uniform(-3, 3, 3), tau_arm=rng.uniform(-lim, lim))
        mj = plant.forward_dynamics(s, u)
        ref = model.forward_dynamics(s, u)
        a_mj = np.concatenate([mj.acc, mj.domega, mj.ddq])
        a_ref = np.concatenate([ref.acc, ref.domega, ref.ddq])
        worst = max(worst, float(np.max(np.abs(a_mj - a_ref)) / np.linalg.norm(a_ref)))
    print(f"max |qacc_mujoco - model| / |acc| = {worst:.2e}")
    assert worst <= 1e-8, worst
