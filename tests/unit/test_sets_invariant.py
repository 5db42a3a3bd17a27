"""Terminal set: robust invariance of the maximal RPI set (sampling and LP), errors, and the disk cache."""

import itertools

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from aeromanip.sets import (
    EmptySetError,
    EntryMap,
    HPolytope,
    NotConvergedError,
    Zonotope,
    cache_key,
    cached,
    maximal_rpi,
)


def _lqr(A, B, Q, R):
    P = solve_discrete_are(A, B, Q, R)
    return -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def double_integrator():
    """2 states, 1 input, one closed-loop matrix."""
    dt = 0.1
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([[dt**2 / 2], [dt]])
    K = _lqr(A, B, np.eye(2), 0.1 * np.eye(1))
    X = HPolytope.box([-5.0, -2.0], [5.0, 2.0])
    U_K = HPolytope.box([-1.0], [1.0]).affine_preimage(K)
    return [A + B @ K], np.array([0.02, 0.02]), X, U_K


def lpv_triple():
    """3 states, 2 inputs, two scheduling parameters (one in A, one in B): 4 vertex matrices.

    K is the LQR gain at the nominal parameter θ = 0 (the design recipe of the tube).
    """
    dt = 0.1
    A0 = np.array([[1.0, dt, 0.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B0 = np.array([[0.0, 0.0], [dt, 0.0], [0.0, dt]])
    entry_map = EntryMap.from_entries([("A", 1, 2, dt), ("B", 2, 1, dt)], n_x=3, n_u=2)
    K = _lqr(A0, B0, np.eye(3), np.eye(2))
    verts = []
    for theta in itertools.product((-0.3, 0.3), repeat=2):
        A, B = entry_map.matrices(np.array(theta), A0, B0)
        verts.append(A + B @ K)
    X = HPolytope.box(-2.0 * np.ones(3), 2.0 * np.ones(3))
    U_K = HPolytope.box(-np.ones(2), np.ones(2)).affine_preimage(K)
    return verts, Zonotope.box(-0.01 * np.ones(3), 0.01 * np.ones(3)), X, U_K


def _rejection_sample(P, k, rng):
    n = P.dim
    lo = np.array([-P.support(-e) for e in np.eye(n)])
    hi = np.array([P.support(e) for e in np.eye(n)])
    out = []
    while sum(len(o) for o in out) < k:
        x = rng.uniform(lo, hi, size=(20 * k, n))
        out.append(x[P.contains(x, tol=0.0)])
    return np.concatenate(out)[:k]


def _support_W(W, F):
    return W.support(F) if isinstance(W, Zonotope) else np.abs(F) @ W


def _w_samples(W, k, rng):
    n = W.dim if isinstance(W, Zonotope) else W.shape[0]
    Z = W if isinstance(W, Zonotope) else Zonotope(np.zeros(n), np.diag(W))
    xi = rng.uniform(-1, 1, size=(k, Z.order))
    xi[::2] = np.sign(xi[::2])  # half at the vertices of W, where violations show first
    return Z.center + xi @ Z.generators.T


@pytest.mark.parametrize("example", [double_integrator, lpv_triple])
def test_mrpi_is_robustly_invariant(example):
    verts, W, X, U_K = example()
    rng = np.random.default_rng(50)
    Xf = maximal_rpi(verts, W, X, U_K)
    assert not Xf.is_empty()

    # Sampling: 10^4 x in X_f, w in W, A_K a random convex combination of the vertex matrices
    # (one in four exactly at a vertex). Expected: A_K x + w ∈ X_f; tolerance 1e-9.
    k = 10_000
    x = _rejection_sample(Xf, k, rng)
    lam = rng.dirichlet(np.ones(len(verts)), size=k)
    lam[::4] = np.eye(len(verts))[rng.integers(0, len(verts), lam[::4].shape[0])]
    A_mix = np.einsum("kv,vij->kij", lam, np.array(verts))
    x_next = np.einsum("kij,kj->ki", A_mix, x) + _w_samples(W, k, rng)
    viol = (x_next @ Xf.F.T - Xf.f).max()
    assert viol <= 1e-9

    # LP verification: max_{x∈X_f} F_r A_v x + h_W(F_r) <= f_r + 1e-9 for every row and vertex matrix.
    hW = _support_W(W, Xf.F)
    lp_viol = max(Xf.support(A.T @ Xf.F[r]) + hW[r] - Xf.f[r] for A in verts for r in range(Xf.n_rows))
    assert lp_viol <= 1e-9

    # X_f ⊆ X ∩ U_K (LP per row; tolerance 1e-9).
    C = X.intersect(U_K)
    assert max(Xf.support(C.F[r]) - C.f[r] for r in range(C.n_rows)) <= 1e-9


def test_mrpi_shrinks_with_disturbance():
    # Monotonicity: O_∞ for W = {0} contains O_∞ for the larger W, and both contain the origin.
    verts, W, X, U_K = double_integrator()
    big, small = maximal_rpi(verts, None, X, U_K), maximal_rpi(verts, W, X, U_K)
    pts = _rejection_sample(small, 2000, np.random.default_rng(51))
    assert np.all(big.contains(pts))
    assert big.contains(np.zeros(2))


def test_mrpi_tuple_is_minkowski_sum():
    """W as a tuple is the Minkowski sum of its members: the box 0.02 split into a box 0.012 and a
    zonotope (box) 0.008 gives the same set as the box itself (rows and offsets to 1e-12)."""
    verts, W, X, U_K = double_integrator()
    whole = maximal_rpi(verts, W, X, U_K)
    split = maximal_rpi(verts, (0.6 * W, Zonotope.box(-0.4 * W, 0.4 * W)), X, U_K)
    assert whole.F.shape == split.F.shape
    assert np.abs(whole.F - split.F).max() < 1e-12 and np.abs(whole.f - split.f).max() < 1e-12


def test_mrpi_errors_carry_numbers():
    verts, W, X, U_K = double_integrator()
    with pytest.raises(NotConvergedError, match="max_iter=1"):
        maximal_rpi(verts, W, X, U_K, max_iter=1)
    with pytest.raises(EmptySetError, match="Chebyshev radius"):
        maximal_rpi(verts, np.array([3.0, 3.0]), X, U_K)
    with pytest.raises(EmptySetError):
        maximal_rpi(
            verts, W, HPolytope.box([1.0, 1.0], [2.0, 2.0]).intersect(HPolytope.box([-2, -2], [0, 0]))
        )


def test_cache_round_trip(tmp_path):
    verts, W, X, U_K = double_integrator()
    calls = []

    def compute():
        calls.append(1)
        return maximal_rpi(verts, W, X, U_K)

    key = {"system": "double-integrator", "K": verts[0], "w": W, "N": 5, "ok": True}
    P1 = cached(key, compute, tmp_path)
    P2 = cached(key, compute, tmp_path)
    assert len(calls) == 1
    np.testing.assert_array_equal(P1.F, P2.F)
    np.testing.assert_array_equal(P1.f, P2.f)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left

    # Rounding to 12 significant digits: a 1e-15 relative change hits, a 1e-6 change misses.
    assert cache_key(key) == cache_key(dict(key, w=W * (1 + 1e-15)))
    assert cache_key(key) != cache_key(dict(key, w=W * (1 + 1e-6)))
    assert cache_key({"a": 1, "b": 2}) == cache_key({"b": 2, "a": 1})

    # A corrupt entry is recomputed and replaced.
    (path,) = tmp_path.glob("set-*.npz")
    path.write_bytes(b"garbage")
    P3 = cached(key, compute, tmp_path)
    assert len(calls) == 2
    np.testing.assert_array_equal(P3.f, P1.f)
    cached(key, compute, tmp_path)
    assert len(calls) == 2
