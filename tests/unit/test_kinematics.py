"""Forward kinematics of the end effector against MuJoCo's site ``ee`` (an independent implementation)."""

from __future__ import annotations

import mujoco
import numpy as np

from aeromanip import State, load_config
from aeromanip.modelling.kinematics import end_effector_position
from aeromanip.plant import Plant

#: Agreement with MuJoCo's kinematics (both are exact up to round-off), m.
TOL = 1e-12


def test_end_effector_matches_mujoco_at_random_poses():
    cfg = load_config("paper")
    plant = Plant(cfg)
    rng = np.random.default_rng(7)
    poses, expected = [], []
    for _ in range(30):
        s = State(
            pos=rng.normal(size=3),
            vel=np.zeros(3),
            euler=rng.uniform([-1.2, -1.2, -3.1], [1.2, 1.2, 3.1]),
            omega=np.zeros(3),
            q=rng.uniform(-2.0, 2.0, 3),
            dq=np.zeros(3),
        )
        plant.reset(s)
        mujoco.mj_forward(plant.model, plant.data)
        poses.append(s)
        expected.append(plant.data.site("ee").xpos.copy())
    got = end_effector_position(
        cfg.uam,
        np.array([s.pos for s in poses]),
        np.array([s.euler for s in poses]),
        np.array([s.q for s in poses]),
    )
    assert np.abs(got - np.array(expected)).max() <= TOL
    one = end_effector_position(cfg.uam, poses[0].pos, poses[0].euler, poses[0].q)
    assert one.shape == (3,) and np.abs(one - expected[0]).max() <= TOL
