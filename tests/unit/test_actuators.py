"""One actuator model for every controller: closed-form boxes, and every registered controller records
the same limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.controllers.actuators import actuator_limits
from aeromanip.controllers.registry import controller_names, make_controller, unavailable_reason


def test_limits_of_the_paper_hexarotor_in_closed_form():
    """Hexarotor, arm length 0.4 m, rotor 0 on body x: Σ|y_i| = 4 · 0.4 sin 60°, Σ|x_i| = 2 · 0.4 + 4 · 0.4
    cos 60°; hover share T = m_total g / 6 with m_total = 5.498 kg, g = 9.8; δ = min(T, 25 − T); the box
    keeps 80 % of δ Σ|·| (yaw: k_m · 6 · δ). Mid-range authority: ½ · 25 · Σ|·|. Tolerance 1e-12."""
    lim = actuator_limits(load_config("paper"))
    share = 5.498 * 9.8 / 6
    delta = min(share, 25.0 - share)
    sum_y, sum_x = 4 * 0.4 * math.sin(math.pi / 3), 2 * 0.4 + 4 * 0.4 * math.cos(math.pi / 3)
    expected = 0.8 * delta * np.array([sum_y, sum_x, 0.016 * 6])
    np.testing.assert_allclose(lim.tau, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lim.tau_authority, 12.5 * np.array([sum_y, sum_x, 0.016 * 6]), atol=1e-12)
    assert lim.f_z == (0.0, 150.0) and lim.rotor_thrust == (0.0, 25.0)
    np.testing.assert_array_equal(lim.tau_arm, [5.0, 5.0, 5.0])


@pytest.mark.parametrize("name", controller_names())
def test_every_controller_records_the_same_limits(name):
    if unavailable_reason(name) is not None:
        pytest.skip(unavailable_reason(name))
    cfg = load_config("paper")
    got = dict(make_controller(name, cfg).limits.to_json())
    expected = actuator_limits(cfg).to_json()
    # A controller that commands rotor thrusts says so; its limits are the same rotors' (and boxes).
    assert got.pop("inputs") == ("rotor thrusts" if name.startswith("nmpc") else "wrench")
    assert got == {k: v for k, v in expected.items() if k != "inputs"}
