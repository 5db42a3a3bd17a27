"""Zonotope operations against independent computations (vertex enumeration, sampling, identities)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from aeromanip.sets import Zonotope, ZonotopeHull

FINITE = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)


@st.composite
def zonotopes(draw, n=None):
    n = draw(st.integers(1, 4)) if n is None else n
    m = draw(st.integers(0, 6))
    c = draw(arrays(float, (n,), elements=FINITE))
    G = draw(arrays(float, (n, m), elements=FINITE))
    return Zonotope(c, G)


def _random_zonotope(rng, n, m):
    return Zonotope(rng.standard_normal(n), rng.standard_normal((n, m)))


def test_support_equals_vertex_enumeration():
    # Tolerance 1e-10; expected value: max of d·v over all 2^m points c + Gσ (contains every vertex).
    rng = np.random.default_rng(1)
    worst = 0.0
    for n in range(2, 5):
        for m in range(0, 9):
            Z = _random_zonotope(rng, n, m)
            D = rng.standard_normal((20, n))
            expected = (D @ Z.vertices_candidates().T).max(axis=1)
            worst = max(worst, np.abs(Z.support(D) - expected).max())
    assert worst <= 1e-10


def test_support_scalar_and_batch_agree():
    rng = np.random.default_rng(2)
    Z = _random_zonotope(rng, 3, 5)
    D = rng.standard_normal((4, 3))
    batch = Z.support(D)
    assert batch.shape == (4,)
    assert all(isinstance(Z.support(d), float) for d in D)
    np.testing.assert_allclose(batch, [Z.support(d) for d in D], rtol=0, atol=1e-14)


def test_interval_hull_is_support_along_axes():
    # Tolerance 1e-12; expected: the support function in ±e_k (its definition as tightest box).
    rng = np.random.default_rng(3)
    Z = _random_zonotope(rng, 4, 7)
    lo, hi = Z.interval_hull()
    np.testing.assert_allclose(hi, Z.support(np.eye(4)), atol=1e-12)
    np.testing.assert_allclose(lo, -Z.support(-np.eye(4)), atol=1e-12)


def test_box_constructor():
    Z = Zonotope.box([-1.0, 0.0], [3.0, 0.5])
    np.testing.assert_array_equal(Z.center, [1.0, 0.25])
    lo, hi = Z.interval_hull()
    np.testing.assert_array_equal(lo, [-1.0, 0.0])
    np.testing.assert_array_equal(hi, [3.0, 0.5])
    with pytest.raises(ValueError):
        Zonotope.box([1.0], [0.0])


def test_affine_map_and_sum_operators():
    rng = np.random.default_rng(4)
    Z1, Z2 = _random_zonotope(rng, 3, 2), _random_zonotope(rng, 3, 4)
    M, b = rng.standard_normal((2, 3)), rng.standard_normal(2)
    img = Z1.affine_map(M, b)
    np.testing.assert_allclose(img.center, M @ Z1.center + b)
    np.testing.assert_allclose((M @ Z1).generators, M @ Z1.generators)
    S = Z1 + Z2
    assert S.order == 6
    np.testing.assert_allclose(S.center, Z1.center + Z2.center)
    np.testing.assert_allclose((Z1 + b[[0, 1, 0]]).center, Z1.center + b[[0, 1, 0]])
    box = Zonotope.box(-np.ones(3), np.ones(3))
    assert (Z1 + box).order == Z1.order + 3
    via_tuple = Z1.minkowski_sum((-np.ones(3), np.ones(3)))
    np.testing.assert_array_equal(via_tuple.generators, (Z1 + box).generators)


def test_contains_by_lp():
    rng = np.random.default_rng(5)
    Z = _random_zonotope(rng, 3, 5)
    xi = rng.uniform(-1, 1, size=(50, 5))
    inside = Z.center + xi @ Z.generators.T
    assert all(Z.contains(x) for x in inside)
    # A point beyond the support in some direction is outside (certificate: d·x > h_Z(d)).
    d = rng.standard_normal(3)
    d /= np.linalg.norm(d)
    outside = Z.center + (Z.support(d) - d @ Z.center + 1e-3) * d
    assert not Z.contains(outside)
    assert Zonotope.point([1.0, 2.0]).contains(np.array([1.0, 2.0]))
    assert not Zonotope.point([1.0, 2.0]).contains(np.array([1.0, 2.1]))


def test_reduce_order_encloses():
    # Girard's reduction is an outer approximation: h_red(d) >= h(d) for all d (tolerance 1e-12).
    rng = np.random.default_rng(6)
    Z = _random_zonotope(rng, 3, 20)
    Zr = Z.reduce_order(2)
    assert Zr.order <= 6
    D = rng.standard_normal((500, 3))
    assert np.all(Zr.support(D) >= Z.support(D) - 1e-12)
    assert Z.reduce_order(7) is Z


@settings(max_examples=60, deadline=None)
@given(zonotopes(n=3), zonotopes(n=3), arrays(float, (3,), elements=FINITE))
def test_support_of_sum_is_sum_of_supports(Z1, Z2, d):
    # Support functions add under Minkowski sums (so in particular h_{Z1⊕Z2} <= h_Z1 + h_Z2).
    assert abs((Z1 + Z2).support(d) - (Z1.support(d) + Z2.support(d))) <= 1e-9 * (1 + np.abs(d).sum() * 50)


@settings(max_examples=60, deadline=None)
@given(zonotopes(n=3), arrays(float, (3,), elements=FINITE), arrays(float, (3,), elements=FINITE))
def test_support_subadditive_in_direction(Z, d1, d2):
    assert Z.support(d1 + d2) <= Z.support(d1) + Z.support(d2) + 1e-9 * (1 + 50 * np.abs([d1, d2]).sum())


@settings(max_examples=60, deadline=None)
@given(zonotopes(n=3), arrays(float, (2, 3), elements=FINITE), arrays(float, (2,), elements=FINITE))
def test_affine_map_support(Z, A, d):
    # h_{AZ}(d) = h_Z(Aᵀ d).
    assert abs((A @ Z).support(d) - Z.support(A.T @ d)) <= 1e-9 * (
        1 + 100 * np.abs(A).sum() * np.abs(d).sum()
    )


def test_zonotope_hull_support_box_and_samples():
    """ZonotopeHull: its support equals the largest of the zonotopes' supports computed independently by
    vertex enumeration (``Zonotope.vertices_candidates``), to 1e-12; its box is the union of their interval
    hulls; its samples lie within the support in every direction (1e-12)."""
    rng = np.random.default_rng(40)
    G = rng.standard_normal((5, 3, 2))
    hull = ZonotopeHull(G)
    D = rng.standard_normal((50, 3))
    expected = np.max([(D @ Zonotope(np.zeros(3), g).vertices_candidates().T).max(axis=1) for g in G], axis=0)
    np.testing.assert_allclose(hull.support(D), expected, rtol=0, atol=1e-12)
    assert hull.support(D[0]) == pytest.approx(expected[0], abs=1e-12)
    np.testing.assert_allclose(
        hull.interval_hull(), np.max([Zonotope(np.zeros(3), g).interval_hull()[1] for g in G], axis=0)
    )
    pts = hull.sample(rng, 2000)
    assert (pts @ D.T - hull.support(D)).max() <= 1e-12
    with pytest.raises(ValueError, match="generators"):
        ZonotopeHull(np.zeros((3, 2)))
