"""Attitude reference (19)-(21) with the printed formulas corrected, and the body-rate reference (2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip.controllers.attitude_reference import (
    AttitudeReference,
    NoThrustSolution,
    angles_from_force,
    attitude_from_force,
    force_from_attitude,
    reaction_force,
    thrust_from_force,
)
from aeromanip.rotations import body_to_euler_rates, euler_rates_to_body, euler_to_matrix


def _samples(n: int, seed: int = 0):
    """Random LMPC forces (20-100 N, tilt 0.05-0.6 rad, any azimuth), yaw references and reaction terms
    (|m_if| <= 0.2, |f̄_i| <= 5 N: the size of a 0.5 kg arm's reaction)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        tilt, az, mag = rng.uniform(0.05, 0.6), rng.uniform(-np.pi, np.pi), rng.uniform(20.0, 100.0)
        u = mag * np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])
        yield u, rng.uniform(-np.pi, np.pi), rng.uniform(-0.2, 0.2, 3), rng.uniform(-5.0, 5.0, 3)


# ---- the formulas as printed in the paper (for the failing half of the check) ----------------------
def _u_printed_eq14(euler, F):
    """Eq. (14) as printed: the F_z column of u_x, u_y carries a stray c_φ c_θ factor."""
    f, t, p = euler
    cf, sf, ct, st, cp, sp = math.cos(f), math.sin(f), math.cos(t), math.sin(t), math.cos(p), math.sin(p)
    Fx, Fy, Fz = F
    return np.array(
        [
            cp * ct * Fx + (sf * st * cp - cf * sp) * Fy + (cf * st * cp + sf * sp) * (cf * ct) * Fz,
            ct * sp * Fx + (sf * st * sp + cf * cp) * Fy + (cf * st * sp - sf * cp) * (cf * ct) * Fz,
            -st * Fx + sf * ct * Fy + cf * ct * Fz,
        ]
    )


def _angles_variant(u, psi, F, *, printed20=False, printed21=False):
    """(20)-(21) with the printed +b·c in cos φ and/or the printed i = F_y s_φ + F_z s_φ."""
    cp, sp = math.cos(psi), math.sin(psi)
    a, b = F[2], F[1]
    c = sp * u[0] - cp * u[1]
    ab = a * a + b * b
    r = math.sqrt(max(ab - c * c, 0.0))
    phi = math.atan2((a * c + b * r) / ab, (((b * c) if printed20 else (-b * c)) + a * r) / ab)
    d, e, h = cp * u[0] + sp * u[1], F[0], u[2]
    i = b * math.sin(phi) + a * (math.sin(phi) if printed21 else math.cos(phi))
    return phi, math.atan2(d * i - e * h, d * e + h * i)


def test_identity_R_F_equals_u_star_and_printed_formulas_fail():
    """R(φ_r, θ_r, ψ_r) F(f_z) = u* to 1e-9 N (expected value: the commanded u*, by construction of
    (19)-(21)); the printed (14), (20), (21) break it by more than 1e-3 N on nearly every sample.

    The printed forms coincide with the correct ones only on thin sets: (14) when φ, θ → 0 (the stray
    factor c_φ c_θ → 1) and (20) when b·c = F_y·(s_ψ u_x - c_ψ u_y) → 0; so the check asks for > 1e-3 N on
    at least 95 % of the samples (measured: 99 %, 98 %, 100 %) and a median error above 0.1 N.
    """
    n = 1000
    err, err14, err20, err21 = (np.empty(n) for _ in range(4))
    for k, (u, psi, M_f, f_bar) in enumerate(_samples(n)):
        f_z, phi, theta = attitude_from_force(u, psi, M_f, f_bar)
        assert f_z > 0.0
        F = reaction_force(f_z, M_f, f_bar)
        eta = np.array([phi, theta, psi])
        err[k] = np.max(np.abs(euler_to_matrix(eta) @ F - u))
        err14[k] = np.max(np.abs(_u_printed_eq14(eta, F) - u))
        p20, t20 = _angles_variant(u, psi, F, printed20=True)
        err20[k] = np.max(np.abs(euler_to_matrix([p20, t20, psi]) @ F - u))
        p21, t21 = _angles_variant(u, psi, F, printed21=True)
        err21[k] = np.max(np.abs(euler_to_matrix([p21, t21, psi]) @ F - u))
    assert err.max() <= 1e-9, err.max()  # measured ~3e-14 N
    for name, e in (("eq. 14", err14), ("eq. 20", err20), ("eq. 21", err21)):
        assert np.mean(e > 1e-3) >= 0.95, (name, np.mean(e > 1e-3))
        assert np.median(e) > 0.1, (name, np.median(e))


def test_a_worked_example():
    # u* = (10, -5, 50) N, ψ = 0.3, M_f = (0.05, -0.1, 0.02), f̄ = (1, 2, -3) N. Expected: the identity
    # (exact to 1e-12 N); the branch is the upright one (|φ|, |θ| < π/2).
    u, psi, M_f, f_bar = (
        np.array([10.0, -5.0, 50.0]),
        0.3,
        np.array([0.05, -0.1, 0.02]),
        np.array([1, 2, -3.0]),
    )
    f_z, phi, theta = attitude_from_force(u, psi, M_f, f_bar)
    np.testing.assert_allclose(
        force_from_attitude(np.array([phi, theta, psi]), f_z, M_f, f_bar), u, atol=1e-12
    )
    assert abs(phi) < math.pi / 2 and abs(theta) < math.pi / 2
    # (19): |F(f_z)| = |u*|, f_z a root of the quadratic.
    assert abs(np.linalg.norm(reaction_force(f_z, M_f, f_bar)) - np.linalg.norm(u)) < 1e-12


def test_no_reaction_is_the_rigid_uav():
    # With M_f = f̄ = 0, f_z = |u*| and the body z axis is u*/|u*| (expected value: the rigid-body
    # thrust direction); tolerance 1e-12.
    u, psi = np.array([3.0, 4.0, 40.0]), -1.0
    f_z, phi, theta = attitude_from_force(u, psi, np.zeros(3), np.zeros(3))
    assert f_z == pytest.approx(np.linalg.norm(u), abs=1e-12)
    np.testing.assert_allclose(euler_to_matrix([phi, theta, psi])[:, 2], u / np.linalg.norm(u), atol=1e-12)
    # Hover: zero angles.
    f_z, phi, theta = attitude_from_force(np.array([0.0, 0.0, 49.0]), 0.0, np.zeros(3), np.zeros(3))
    assert (f_z, phi, theta) == pytest.approx((49.0, 0.0, 0.0), abs=1e-12)


def test_thrust_root_selection_and_no_solution():
    # |f̄| > |u*| with f̄ along +z: both roots of (19) are negative -> no positive thrust exists.
    with pytest.raises(NoThrustSolution, match="positive"):
        thrust_from_force(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([0.0, 0.0, 5.0]))
    # f̄ sideways and larger than u*: no real root.
    with pytest.raises(NoThrustSolution, match="real"):
        thrust_from_force(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([5.0, 0.0, 0.0]))
    # f̄ along -z larger than u*: two positive roots 5 ± 1; the larger one is taken (upright attitude).
    assert thrust_from_force(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([0.0, 0.0, -5.0])) == 6.0
    # A body-x reaction larger than what any pitch can absorb: (20) has no real root.
    with pytest.raises(NoThrustSolution, match="20"):
        angles_from_force(np.array([0.0, 30.0, 1.0]), 0.0, np.array([30.0, 0.0, 1.0]))


def test_rate_reference_formula_and_yaw_wrap():
    # ω_r = T(η)(η̇_r + K(η_r - η)), η̇_r the backward difference (expected values computed here from
    # the same definition with rotations.euler_rates_to_body); tolerance 1e-12.
    ref = AttitudeReference(gain=6.0)
    M_f, f_bar = np.array([0.02, -0.01, 0.03]), np.array([0.5, -0.2, -1.0])
    euler = np.array([0.05, -0.02, 3.1])
    u1, u2 = np.array([2.0, -1.0, 50.0]), np.array([2.5, -1.5, 50.5])
    r1 = ref(0.0, u1, math.pi - 0.01, M_f, f_bar, euler)
    np.testing.assert_array_equal(r1.euler_rate, 0.0)  # first call: no previous reference
    e1 = r1.euler - euler
    e1[2] = math.remainder(e1[2], 2 * math.pi)
    np.testing.assert_allclose(r1.omega, euler_rates_to_body(euler) @ (6.0 * e1), atol=1e-12)
    # ψ_r crosses π: the rate is +0.02/0.025 rad/s, not -2π/0.025.
    r2 = ref(0.025, u2, -math.pi + 0.01, M_f, f_bar, euler)
    d = r2.euler - r1.euler
    d[2] = math.remainder(d[2], 2 * math.pi)
    np.testing.assert_allclose(r2.euler_rate, d / 0.025, atol=1e-12)
    assert r2.euler_rate[2] == pytest.approx(0.02 / 0.025, abs=1e-9)
    e2 = r2.euler - euler
    e2[2] = math.remainder(e2[2], 2 * math.pi)
    np.testing.assert_allclose(r2.omega, euler_rates_to_body(euler) @ (d / 0.025 + 6.0 * e2), atol=1e-12)
    assert r2.ok and r2.f_z > 0.0
    ref.reset()
    np.testing.assert_array_equal(ref(1.0, u2, 0.0, M_f, f_bar, euler).euler_rate, 0.0)


def test_no_solution_holds_the_previous_reference():
    ref = AttitudeReference()
    good = ref(0.0, np.array([1.0, 0.0, 49.0]), 0.0, np.zeros(3), np.zeros(3), np.zeros(3))
    bad = ref(0.025, np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(3), np.array([0.0, 0.0, 5.0]), np.zeros(3))
    assert good.ok and not bad.ok and ref.failures == 1
    assert bad.f_z == good.f_z
    np.testing.assert_array_equal(bad.euler, good.euler)


def test_attitude_feedback_removes_drift():
    """Kinematic loop η̇ = T(η)⁻¹ ω_r with ω_r from AttitudeReference at 1 kHz, a reference moving
    linearly in time (the backward difference is then exact) and an initial attitude error of 0.1 rad:
    the error decays like (1 - K dt)^n ≈ e^{-K t} (K = 6/s): after 1 s below 1e-2·(initial error); with
    rate feedforward only (K → 0) the initial error would stay (the drift the paper's scheme leaves)."""
    dt, K = 1e-3, 6.0
    ref = AttitudeReference(gain=K)
    rate = np.array([0.2, -0.1, 0.3])  # rad/s
    eta0_r = np.array([0.05, 0.02, 0.0])
    eta = eta0_r + np.array([0.1, -0.1, 0.1])
    for k in range(1000):
        t = k * dt
        eta_r = eta0_r + rate * t
        # Force whose attitude reference is eta_r (rigid UAV: u = R e3·50 N).
        u = euler_to_matrix(eta_r)[:, 2] * 50.0
        out = ref(t, u, eta_r[2], np.zeros(3), np.zeros(3), eta)
        eta = eta + dt * (body_to_euler_rates(eta) @ out.omega)
    err = np.max(np.abs(eta - (eta0_r + rate * 999 * dt)))
    assert err < 1e-2 * 0.1, err  # measured 2.5e-4 rad = 0.1·e^{-6}
    np.testing.assert_allclose(out.euler_rate, rate, atol=1e-9)
