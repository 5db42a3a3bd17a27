"""The closed-form box W(i|k) of eq. (34): sound (no sampled w leaves it) and tight (corners attained)."""

import itertools

import numpy as np
import pytest

from aeromanip.sets import EntryMap, abs_bound, disturbance_box, disturbance_zonotope

N_X, N_U = 4, 2


def _entry_map():
    """Shared rows, shared columns, A and B entries, negative scales, a row with no parameter (row 3)."""
    dt = 0.025
    entries = [
        ("A", 0, 1, dt),
        ("A", 0, 2, -2 * dt),
        ("A", 1, 1, dt),
        ("B", 1, 0, 3 * dt),
        ("A", 2, 0, dt),
        ("B", 2, 1, -dt),
        ("B", 0, 1, 0.5 * dt),
        ("A", 0, 1, dt),  # two parameters on the same entry
    ]
    return EntryMap.from_entries(entries, n_x=N_X, n_u=N_U)


def _mismatch_from_matrices(entry_map, theta, dtheta, x, u, A0, B0):
    """w = (A(θ+δθ) - A(θ)) x + (B(θ+δθ) - B(θ)) u, eq. (30), from explicit matrices."""
    A1, B1 = entry_map.matrices(theta + dtheta, A0, B0)
    A2, B2 = entry_map.matrices(theta, A0, B0)
    return (A1 - A2) @ x + (B1 - B2) @ u


BOXES = {
    "symmetric": (np.array([1.0, 2.0, 0.5, 3.0]), np.array([4.0, 1.5])),
    "general": (
        (np.array([-1.0, 0.5, -2.0, -1.0]), np.array([0.3, 2.0, 0.1, 1.0])),
        (np.array([0.0, -3.0]), np.array([2.0, 1.0])),
    ),
}


def _box_bounds(box):
    return box if isinstance(box, tuple) else (-box, box)


@pytest.mark.parametrize("kind", sorted(BOXES))
def test_sampled_w_stays_in_box(kind):
    # Expected: |w_r| <= w̄_r for w from eq. (30) with δθ = sum of i per-step changes, each in [-Δθ̄, Δθ̄],
    # x, u in their boxes (uniform samples plus box corners). Tolerance 1e-12 (relative to w̄).
    rng = np.random.default_rng(20)
    entry_map = _entry_map()
    rate = rng.uniform(0.1, 2.0, entry_map.n_params)
    x_box, u_box = BOXES[kind]
    (xl, xh), (ul, uh) = _box_bounds(x_box), _box_bounds(u_box)
    A0, B0 = rng.standard_normal((N_X, N_X)), rng.standard_normal((N_X, N_U))
    for i in (1, 2, 4):
        wbar = disturbance_box(entry_map, rate, x_box, u_box, i)
        assert wbar[3] == 0.0
        k = 4000
        steps = rng.uniform(-1, 1, size=(k, i, entry_map.n_params)) * rate
        dtheta = steps.sum(axis=1)
        x = rng.uniform(xl, xh, size=(k, N_X))
        u = rng.uniform(ul, uh, size=(k, N_U))
        x[::3] = np.where(rng.random((x[::3].shape[0], N_X)) < 0.5, xl, xh)
        u[::3] = np.where(rng.random((u[::3].shape[0], N_U)) < 0.5, ul, uh)
        w = entry_map.mismatch(dtheta, x, u)
        worst = np.max(np.abs(w) - wbar)
        assert worst <= 1e-12 * (1 + wbar.max())
        theta = rng.standard_normal(entry_map.n_params)
        for j in range(0, k, 400):  # the vectorised mismatch equals the matrix definition
            w_ref = _mismatch_from_matrices(entry_map, theta, dtheta[j], x[j], u[j], A0, B0)
            np.testing.assert_allclose(w[j], w_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", sorted(BOXES))
def test_box_corners_are_attained(kind):
    # Expected: each corner σ∘w̄ is w for x, u at their largest-magnitude bounds and
    # δθ_j = i Δθ̄_j sign(s_j z_j) σ_{r_j} (all per-step changes at the bound). Tolerance 1e-12.
    rng = np.random.default_rng(21)
    entry_map = _entry_map()
    rate = rng.uniform(0.1, 2.0, entry_map.n_params)
    x_box, u_box = BOXES[kind]
    (xl, xh), (ul, uh) = _box_bounds(x_box), _box_bounds(u_box)
    x = np.where(np.abs(xh) >= np.abs(xl), xh, xl)
    u = np.where(np.abs(uh) >= np.abs(ul), uh, ul)
    z = np.concatenate([x, u])[entry_map.xu_index]
    A0, B0 = np.eye(N_X), np.zeros((N_X, N_U))
    i = 3
    wbar = disturbance_box(entry_map, rate, x_box, u_box, i)
    for sigma in itertools.product((-1.0, 1.0), repeat=N_X):
        sigma = np.array(sigma)
        dtheta = i * rate * np.sign(entry_map.scale * z) * sigma[entry_map.row]
        w = _mismatch_from_matrices(entry_map, np.zeros(entry_map.n_params), dtheta, x, u, A0, B0)
        np.testing.assert_allclose(w, sigma * wbar, rtol=0, atol=1e-12)


def test_closed_form_matches_design_formula():
    # Closed form: |w| <= i·dt·(Δθ̄_A·x̄ + Δθ̄_B·ū) for unit-coefficient entries scaled by dt (tol 1e-15).
    dt = 0.025
    entry_map = EntryMap.from_entries([("A", 0, 1, dt), ("B", 1, 0, dt)], n_x=2, n_u=1)
    wbar = disturbance_box(entry_map, np.array([2.0, 5.0]), np.array([0.0, 3.0]), np.array([4.0]), 2)
    np.testing.assert_allclose(wbar, [2 * dt * 2.0 * 3.0, 2 * dt * 5.0 * 4.0], rtol=0, atol=1e-15)
    Z = disturbance_zonotope(entry_map, np.array([2.0, 5.0]), np.array([0.0, 3.0]), np.array([4.0]), 2)
    np.testing.assert_allclose(Z.interval_hull()[1], wbar, atol=1e-15)
    assert np.all(disturbance_box(entry_map, np.array([2.0, 5.0]), np.ones(2), np.ones(1), 0) == 0.0)


def test_abs_bound_and_validation():
    np.testing.assert_array_equal(abs_bound((np.array([-3.0, 1.0]), np.array([2.0, 4.0]))), [3.0, 4.0])
    with pytest.raises(ValueError):
        abs_bound(np.array([-1.0]))
    with pytest.raises(ValueError):
        EntryMap.from_entries([("A", 5, 0, 1.0)], n_x=2, n_u=1)
    with pytest.raises(ValueError):
        EntryMap.from_entries([("B", 0, 1, 1.0)], n_x=2, n_u=1)
    entry_map = EntryMap.from_entries([("A", 0, 1, 1.0)], n_x=2, n_u=1)
    with pytest.raises(ValueError):
        disturbance_box(entry_map, np.array([1.0, 2.0]), np.ones(2), np.ones(1), 1)
