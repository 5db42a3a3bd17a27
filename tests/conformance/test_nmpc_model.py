"""Conformance: the NMPC's own model (Crocoddyl thruster actuation on a Pinocchio multibody built from the
Config) equals the symbolic ``exact`` model and the MuJoCo plant, rotor thrusts to wrench included.

Expected values: ``UAMModel(cfg.uam, coupling="exact").forward_dynamics`` at the wrench ``A T`` of the
thrusts (A: the plant's allocation matrix), and the MuJoCo plant's ``mj_forward`` under a
``RotorCommand`` (rotors at steady state). Tolerance: max abs error <= 1e-9 of the largest acceleration
component, on random states and inputs. The free fall is a closed form: with every velocity and input zero
the whole body accelerates at ``-g e3`` whatever its attitude and joint angles.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("crocoddyl")
pytest.importorskip("pinocchio")

from aeromanip import Inputs, State, load_config  # noqa: E402
from aeromanip.controllers.nmpc.model import WholeBodyModel, state_to_x, x_to_state  # noqa: E402
from aeromanip.modelling import UAMModel  # noqa: E402
from aeromanip.plant import Plant, RotorCommand  # noqa: E402
from aeromanip.plant.allocation import allocation_matrix  # noqa: E402
from conftest import PLANT_OTHER_ARM, random_state  # noqa: E402

ARMS = pytest.mark.parametrize("overrides", [None, PLANT_OTHER_ARM], ids=["paper-arm", "xy-arm-offset"])


def _flat(a) -> np.ndarray:
    return np.concatenate([a.acc, a.domega, a.ddq])


def _random_controls(rng: np.random.Generator, cfg) -> tuple[np.ndarray, np.ndarray]:
    rot = cfg.uam.uav.rotors
    lim = cfg.uam.arm.torque_limits
    return rng.uniform(rot.thrust_min, rot.thrust_max, rot.count), rng.uniform(-lim, lim)


@ARMS
def test_nmpc_model_equals_exact_model_and_mujoco(overrides):
    cfg = load_config("paper", overrides)
    n = cfg.uam.n_joints
    model = WholeBodyModel(cfg.uam)
    exact = UAMModel(cfg.uam, coupling="exact")
    plant = Plant(cfg, mode="rotors")
    A = allocation_matrix(cfg.uam.uav.rotors)
    rng = np.random.default_rng(17)
    worst_exact = worst_mj = 0.0
    for _ in range(200):
        s = random_state(rng, n)
        T, tau_arm = _random_controls(rng, cfg)
        ours = _flat(model.forward_dynamics(s, T, tau_arm))
        w = A @ T
        ref = _flat(exact.forward_dynamics(s, Inputs(f_z=w[0], tau=w[1:], tau_arm=tau_arm)))
        mj = _flat(plant.forward_dynamics(s, RotorCommand(thrusts=T, tau_arm=tau_arm)))
        scale = np.max(np.abs(ref))
        worst_exact = max(worst_exact, float(np.max(np.abs(ours - ref)) / scale))
        worst_mj = max(worst_mj, float(np.max(np.abs(ours - mj)) / scale))
    print(f"NMPC model vs exact: {worst_exact:.2e}, vs MuJoCo: {worst_mj:.2e} (of the largest acceleration)")
    assert worst_exact <= 1e-9
    assert worst_mj <= 1e-9


@ARMS
def test_thruster_actuation_is_the_allocation_matrix(overrides):
    # The generalised force on the base is the body wrench [0, 0, f_z, tau] = [0, 0, A T]; joints get tau_arm.
    cfg = load_config("paper", overrides)
    model = WholeBodyModel(cfg.uam)
    A = allocation_matrix(cfg.uam.uav.rotors)
    rng = np.random.default_rng(5)
    for _ in range(20):
        s = random_state(rng, cfg.uam.n_joints)
        T, tau_arm = _random_controls(rng, cfg)
        g = model.generalized_forces(state_to_x(s), np.concatenate([T, tau_arm]))
        expected = np.concatenate([[0.0, 0.0], A @ T, tau_arm])
        np.testing.assert_allclose(g, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))


@ARMS
def test_free_body_falls_at_g(overrides):
    # At rest, no thrust and no joint torque, every body falls at g: ζ̈ = -g e3, ω̇ = 0, q̈ = 0 (closed form).
    cfg = load_config("paper", overrides)
    n = cfg.uam.n_joints
    model = WholeBodyModel(cfg.uam)
    g = cfg.uam.gravity
    rng = np.random.default_rng(2)
    for _ in range(10):
        s = random_state(rng, n).replace(vel=np.zeros(3), omega=np.zeros(3), dq=np.zeros(n))
        a = model.forward_dynamics(s, np.zeros(cfg.uam.uav.rotors.count), np.zeros(n))
        np.testing.assert_allclose(a.acc, [0.0, 0.0, -g], rtol=0, atol=1e-12 * g)
        np.testing.assert_allclose(a.domega, np.zeros(3), rtol=0, atol=1e-12 * g)
        np.testing.assert_allclose(a.ddq, np.zeros(n), rtol=0, atol=1e-12 * g)


def test_state_conversion_round_trip():
    # state_to_x then x_to_state is the identity (|θ| < π/2, yaw in (-π, π]); to 1e-12 (round-off).
    rng = np.random.default_rng(9)
    for _ in range(50):
        s = random_state(rng, 3)
        back = x_to_state(state_to_x(s), 3)
        for key in ("pos", "vel", "euler", "omega", "q", "dq"):
            np.testing.assert_allclose(getattr(back, key), getattr(s, key), rtol=0, atol=1e-12, err_msg=key)
    hover = State.hover(3)
    x = state_to_x(hover)
    np.testing.assert_array_equal(x[3:7], [0.0, 0.0, 0.0, 1.0])  # Pinocchio's quaternion order (x, y, z, w)
