"""Shared fixtures: configs and (cached) models; the arms used across tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
sys.path.insert(0, str(Path(__file__).parent / "regression"))

from aeromanip.gl import GLBackendUnavailable, choose_gl_backend  # noqa: E402

try:  # MuJoCo reads MUJOCO_GL when first imported: choose before any test imports it
    choose_gl_backend()
except GLBackendUnavailable:
    pass  # the rendering tests skip with the reason

import numpy as np  # noqa: E402

from aeromanip import Inputs, State, load_config  # noqa: E402
from aeromanip.params import Config  # noqa: E402

# Arms besides the paper's: other joint axes, a mount offset, n_l = 2 and n_l = 4.
OTHER_ARMS = {
    "xy2-offset": [
        {
            "joint_axis": [1.0, 0.0, 0.0],
            "joint_pos": [0.05, 0.0, -0.1],
            "mass": 0.3,
            "com": [0.0, 0.01, -0.12],
            "inertia": [2e-3, 3e-3, 1e-4],
        },
        {
            "joint_axis": [0.0, 1.0, 0.0],
            "joint_pos": [0.0, 0.0, -0.25],
            "mass": 0.2,
            "com": [0.02, 0.0, -0.1],
            "inertia": [1e-3, 1e-3, 5e-5],
        },
    ],
    "mixed4": [
        {
            "joint_axis": [0.0, 0.0, 1.0],
            "joint_pos": [0.0, 0.02, -0.05],
            "mass": 0.25,
            "com": [0.0, 0.0, -0.05],
            "inertia": [4e-4, 4e-4, 2e-4],
        },
        {
            "joint_axis": [0.0, 1.0, 0.0],
            "joint_pos": [0.0, 0.0, -0.1],
            "mass": 0.2,
            "com": [0.0, 0.0, -0.1],
            "inertia": [8e-4, 8e-4, 6e-5],
        },
        {
            "joint_axis": [0.0, 1.0, 0.0],
            "joint_pos": [0.0, 0.0, -0.2],
            "mass": 0.15,
            "com": [0.01, 0.0, -0.08],
            "inertia": [5e-4, 6e-4, 4e-5],
        },
        {
            "joint_axis": [1.0, 0.0, 0.0],
            "joint_pos": [0.0, 0.0, -0.16],
            "mass": 0.1,
            "com": [0.0, 0.0, -0.05],
            "inertia": [2e-4, 2e-4, 1e-5],
        },
    ],
}


# The plant tests' second arm: axes x then y, a mount offset, off-axis CoMs (a config override).
PLANT_OTHER_ARM = {
    "uam": {
        "arm": {
            "links": [
                {
                    "joint_axis": [1.0, 0.0, 0.0],
                    "joint_pos": [0.05, 0.0, -0.1],
                    "mass": 0.3,
                    "com": [0.01, 0.02, -0.12],
                    "inertia": [2e-3, 1.8e-3, 4e-4],
                    "tip": [0.0, 0.0, -0.25],
                },
                {
                    "joint_axis": [0.0, 1.0, 0.0],
                    "joint_pos": [0.0, 0.0, -0.25],
                    "mass": 0.2,
                    "com": [0.03, -0.01, -0.1],
                    "inertia": [1e-3, 9e-4, 2e-4],
                    "tip": [0.0, 0.0, -0.2],
                },
            ]
        }
    },
}


def random_state(rng: np.random.Generator, n: int) -> State:
    """A state well away from hover (the plant tests' sampler)."""
    return State(
        pos=rng.uniform(-2, 2, 3),
        vel=rng.uniform(-2, 2, 3),
        euler=np.array([rng.uniform(-1, 1), rng.uniform(-1.2, 1.2), rng.uniform(-np.pi, np.pi)]),
        omega=rng.uniform(-3, 3, 3),
        q=rng.uniform(-1.5, 1.5, n),
        dq=rng.uniform(-4, 4, n),
    )


def random_inputs(rng: np.random.Generator, cfg: Config) -> Inputs:
    """Thrust, body torque and joint torques within the torque limits (the plant tests' sampler)."""
    lim = cfg.uam.arm.torque_limits
    return Inputs(f_z=rng.uniform(0, 120), tau=rng.uniform(-3, 3, 3), tau_arm=rng.uniform(-lim, lim))


def assert_records_agree(a, b, atol: float) -> int:
    """Every signal of two records but the wall-clock ``time.*`` ones: floats within ``atol`` (NaN where
    the other is NaN), the rest equal. Returns how many signals were compared."""
    compared = 0
    for key, x in a.signals.items():
        if key.startswith("time."):
            continue
        x, y = np.asarray(x), np.asarray(b.signals[key])
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, equal_nan=True, err_msg=key)
        else:
            assert np.array_equal(x, y), key
        compared += 1
    return compared


def config_with_arm(links: list[dict]) -> Config:
    return load_config("paper", overrides={"uam": {"arm": {"links": links}}})


@pytest.fixture(scope="session")
def paper_cfg() -> Config:
    return load_config("paper")
