"""Allocation (f_z, tau) -> rotor thrusts and its saturation policy (roll/pitch, then thrust, then yaw).

Expected values: the command itself when it fits the limits; otherwise the policy's defining properties
(docs/plant.md, src/aeromanip/plant/allocation.py), each checked by perturbing the chosen scale.
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import Inputs, State, load_config
from aeromanip.plant import Allocator, Plant, RotorCommand

CFG = load_config("paper")
ROT = CFG.uam.uav.rotors
ALLOC = Allocator(ROT)
LO, HI = ROT.thrust_min, ROT.thrust_max


def random_commands(rng: np.random.Generator, n: int, scale: float) -> list[tuple[float, np.ndarray]]:
    """f_z around the hover range and torques up to ``scale`` times what the layout can make."""
    return [
        (rng.uniform(-20, 170), rng.uniform(-1, 1, 3) * scale * np.array([10.0, 10.0, 0.8])) for _ in range(n)
    ]


def fits(t: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.all(t >= LO - tol) and np.all(t <= HI + tol))


def test_feasible_commands_are_reproduced_through_the_rotor_model():
    """Allocation then the MuJoCo rotor model (site actuators with gear [0,0,1,0,0,s k_m], lag at steady
    state) gives back the commanded wrench: same qacc as the exact wrench plant, and applied_wrench equal
    to the command. Tolerance 1e-9 (N, N·m; m/s², rad/s²)."""
    rotors = Plant(CFG, mode="rotors")
    wrench = Plant(CFG, mode="wrench")
    rng = np.random.default_rng(0)
    checked = 0
    for f_z, tau in random_commands(rng, 400, 0.3):
        thrusts, report = ALLOC.allocate(f_z, tau)
        if report.saturated:
            continue
        checked += 1
        assert fits(thrusts, 0.0)
        u = Inputs(f_z, tau, np.zeros(3))
        s = State(
            pos=rng.normal(size=3),
            vel=rng.normal(size=3),
            euler=rng.uniform(-0.8, 0.8, 3),
            omega=rng.normal(size=3),
            q=rng.normal(size=3),
            dq=rng.normal(size=3),
        )
        a_r, a_w = rotors.forward_dynamics(s, u), wrench.forward_dynamics(s, u)
        for x, y in ((a_r.acc, a_w.acc), (a_r.domega, a_w.domega), (a_r.ddq, a_w.ddq)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9)
        rotors.reset(s, thrusts=thrusts)
        w = rotors.applied_wrench()
        np.testing.assert_allclose(np.r_[w.f_z, w.tau], np.r_[f_z, tau], rtol=0, atol=1e-9)
    assert checked > 100


@pytest.mark.parametrize("scale", [0.5, 1.5, 5.0])
def test_saturation_policy(scale):
    """Over random commands (many infeasible): thrusts within limits; achieved wrench is
    (c, alpha tau_rp, beta tau_z); alpha is maximal (alpha + 1e-6 leaves no collective that fits),
    c is f_z or an end of the fitting interval, beta is maximal given c and alpha."""
    rng = np.random.default_rng(int(scale * 10))
    P = ALLOC.P
    u = P[:, 0]
    for f_z, tau in random_commands(rng, 300, scale):
        t, rep = ALLOC.allocate(f_z, tau)
        assert fits(t)
        w = ALLOC.A @ t
        np.testing.assert_allclose(rep.wrench_error, np.r_[f_z, tau] - w, atol=1e-12)
        if not rep.saturated:
            np.testing.assert_allclose(w, np.r_[f_z, tau], atol=1e-9)
            continue
        a, b = rep.rollpitch_scale, rep.yaw_scale
        assert 0.0 <= a <= 1.0 and 0.0 <= b <= 1.0
        np.testing.assert_allclose(w[1:3], a * tau[:2], atol=1e-9)  # direction kept, size scaled
        np.testing.assert_allclose(w[3], b * tau[2], atol=1e-9)
        np.testing.assert_allclose(w[0], f_z - rep.thrust_clip, atol=1e-9)
        r = P[:, 1:3] @ tau[:2]
        if a < 1.0:  # roll/pitch first: a little more leaves no collective that fits
            more = (a + 1e-6) * r
            assert np.max((LO - more) / u) > np.min((HI - more) / u)
        c_lo, c_hi = np.max((LO - a * r) / u), np.min((HI - a * r) / u)
        assert c_lo - 1e-9 <= w[0] <= c_hi + 1e-9
        if abs(rep.thrust_clip) > 1e-9:  # thrust second: clipped to the nearest end
            assert abs(w[0] - (c_lo if f_z < c_lo else c_hi)) < 1e-9
        if b < 1.0:  # yaw last: a little more breaks a limit
            assert not fits(t + 1e-6 * P[:, 3] * tau[2], 0.0)


def test_saturation_keeps_rollpitch_before_thrust_before_yaw():
    """A hand-made case: full thrust with a roll torque and a yaw torque. Hover-range collective leaves
    room for roll, so roll is exact, thrust is cut to make room, yaw gets what is left."""
    f_z = ROT.count * HI  # every rotor at its maximum: no room for any torque
    t, rep = ALLOC.allocate(f_z, np.array([4.0, 0.0, 1.0]))
    w = ALLOC.A @ t
    assert rep.saturated and rep.rollpitch_scale == 1.0
    assert w[1] == pytest.approx(4.0, abs=1e-9) and w[0] < f_z
    assert rep.yaw_scale == pytest.approx(0.0, abs=1e-9)  # collective at its upper end: no yaw room


def test_rotor_command_is_clipped_to_limits():
    plant = Plant(CFG, mode="rotors")
    plant.reset(State.hover(3), thrusts=np.full(6, 1e3))
    np.testing.assert_array_equal(plant.rotor_thrusts(), HI)
    plant.step(RotorCommand(np.full(6, -5.0), np.zeros(3)), 1.0)
    assert np.all(plant.rotor_thrusts() >= LO) and np.all(plant.rotor_thrusts() < 1e-9)


def test_exact_torques_are_the_ones_reproduced():
    """``exact_torques(f_z)``: a torque inside its rows is allocated exactly (wrench error <= 1e-9), one
    outside by more than 1e-6 is not (the allocator has to scale it). 2000 random torques at 0.8, 1 and
    1.3 x the mid-range collective, with both outcomes present."""
    rng = np.random.default_rng(5)
    mid = ROT.count * 0.5 * (ROT.thrust_min + ROT.thrust_max)
    inside = outside = 0
    for f_z in (0.8 * mid, mid, 1.3 * mid):
        E, lo, hi = ALLOC.exact_torques(f_z)
        for tau in rng.uniform(-1.0, 1.0, (2000, 3)) * np.array([4.0, 4.0, 1.0]):
            excess = max(np.max(E @ tau - hi), np.max(lo - E @ tau))
            error = np.abs(ALLOC.allocate(f_z, tau)[1].wrench_error).max()
            if excess <= 0.0:
                inside += 1
                assert error <= 1e-9, (f_z, tau, error)
            elif excess > 1e-6:
                outside += 1
                assert error > 1e-9, (f_z, tau, excess)
    assert inside > 100 and outside > 100, (inside, outside)


def test_allocate_into_writes_what_allocate_returns():
    """``allocate_into`` writes into ``out`` the thrusts ``allocate`` returns and gives the same report,
    bit for bit, for 600 commands, exact and saturated alike; on the exact path they are ``P @ w`` bit for
    bit (the matrix product the allocation is defined by)."""
    rng = np.random.default_rng(11)
    out = np.empty(ROT.count)
    exact = 0
    for scale in (0.2, 1.0, 3.0):
        for f_z, tau in random_commands(rng, 200, scale):
            thrusts, rep = ALLOC.allocate(f_z, tau)
            got = ALLOC.allocate_into(f_z, tau, out)
            assert np.array_equal(out, thrusts) and got.saturated == rep.saturated
            assert (got.rollpitch_scale, got.yaw_scale, got.thrust_clip) == (
                rep.rollpitch_scale,
                rep.yaw_scale,
                rep.thrust_clip,
            )
            assert np.array_equal(got.wrench_error, rep.wrench_error)
            if not rep.saturated:
                exact += 1
                assert np.array_equal(thrusts, ALLOC.P @ np.array([f_z, *tau]))
    assert 50 < exact < 600  # both paths taken
