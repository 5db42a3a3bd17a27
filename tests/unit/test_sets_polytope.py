"""H-polytope operations: Pontryagin difference, emptiness, redundancy, preimage, intersection."""

import itertools

import numpy as np
import pytest

from aeromanip.sets import EmptySetError, HPolytope, Zonotope, inner_box


def _random_polytope(rng, n, r):
    """A bounded polytope containing the origin: random unit normals plus a surrounding box."""
    F = rng.standard_normal((r, n))
    F /= np.linalg.norm(F, axis=1, keepdims=True)
    box = HPolytope.box(-2 * np.ones(n), 2 * np.ones(n))
    return HPolytope(F, rng.uniform(0.8, 1.5, r)).intersect(box)


def test_box_and_contains():
    P = HPolytope.box([-1.0, -2.0], [1.0, 2.0])
    assert P.contains(np.array([1.0, -2.0]))
    assert not P.contains(np.array([1.0 + 1e-6, 0.0]))
    assert P.contains(np.array([1.0 + 1e-10, 0.0]), tol=1e-9)
    mask = P.contains(np.array([[0.0, 0.0], [3.0, 0.0]]))
    np.testing.assert_array_equal(mask, [True, False])
    assert HPolytope.box([-np.inf, 0.0], [1.0, np.inf]).n_rows == 2


def test_pontryagin_diff_sampling_and_support():
    # (X ⊖ Z) ⊕ Z ⊆ X. Sampling: y + z ∈ X for y ∈ X ⊖ Z, z ∈ Z (tolerance 1e-9). Support functions:
    # h_{X⊖Z}(F_r) + h_Z(F_r) <= f_r for every row (LP; tolerance 1e-9).
    rng = np.random.default_rng(10)
    for n in (2, 3):
        X = _random_polytope(rng, n, 8)
        Z = Zonotope(0.05 * rng.standard_normal(n), 0.1 * rng.standard_normal((n, 4)))
        D = X.pontryagin_diff(Z)
        assert not D.is_empty()
        for r in range(X.n_rows):
            assert D.support(X.F[r]) + Z.support(X.F[r]) <= X.f[r] + 1e-9
        lo = np.array([-D.support(-e) for e in np.eye(n)])
        hi = np.array([D.support(e) for e in np.eye(n)])
        y = rng.uniform(lo, hi, size=(20000, n))
        y = y[D.contains(y)]
        assert y.shape[0] > 500
        z = Z.center + rng.uniform(-1, 1, size=(y.shape[0], Z.order)) @ Z.generators.T
        # Push half the samples to Z's vertices, where violations would show first.
        z[::2] = Z.center + np.sign(rng.standard_normal((z[::2].shape[0], Z.order))) @ Z.generators.T
        assert np.all(X.contains(y + z, tol=1e-9))
        # Passing a generator matrix means a centered zonotope.
        Z0 = Zonotope(np.zeros(n), Z.generators)
        np.testing.assert_allclose(X.pontryagin_diff(Z.generators).f, X.pontryagin_diff(Z0).f, atol=1e-14)


def test_pontryagin_diff_is_maximal_on_a_box():
    # For boxes the difference is known in closed form: [lo + r, hi - r] (tolerance 1e-14).
    X = HPolytope.box([-1.0, -2.0], [1.0, 2.0])
    Z = Zonotope.box([-0.1, -0.3], [0.1, 0.3])
    np.testing.assert_allclose(X.pontryagin_diff(Z).f, [0.9, 1.7, 0.9, 1.7], atol=1e-14)


def test_chebyshev_and_emptiness():
    P = HPolytope.box([-1.0, -1.0], [1.0, 3.0])
    c, r = P.chebyshev_ball()
    assert abs(r - 1.0) <= 1e-9 and abs(c[0]) <= 1e-9
    empty = HPolytope(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, 0.5]))
    assert empty.is_empty()
    flat = HPolytope(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.array([0, 0, 1.0, 1.0]))
    assert not flat.is_empty()  # a segment: radius 0, nonempty
    _, r_unb = HPolytope(np.array([[1.0, 0.0]]), np.array([1.0])).chebyshev_ball()
    assert r_unb == np.inf
    with pytest.raises(EmptySetError):
        empty.remove_redundant()


def test_remove_redundant_keeps_the_set():
    # Adding scaled/shifted copies of rows and rows implied by the box must not change the set:
    # the reduced polytope has the same vertices as the original (tolerance 1e-9).
    rng = np.random.default_rng(11)
    P = _random_polytope(rng, 2, 6).remove_redundant()
    extra_F = np.vstack([3.0 * P.F[:2], rng.standard_normal((5, 2))])
    extra_f = np.concatenate([3.0 * P.f[:2] + 0.1, 10.0 + rng.uniform(0, 1, 5)])
    Q = P.intersect(HPolytope(extra_F, extra_f)).remove_redundant()
    assert Q.n_rows == P.n_rows
    vp, vq = P.vertices(), Q.vertices()
    assert vp.shape == vq.shape
    dist = np.abs(vp[:, None, :] - vq[None, :, :]).max(axis=2).min(axis=1)
    assert dist.max() <= 1e-9
    # A 3-D box with duplicated rows keeps exactly its 6 faces.
    B = HPolytope.box(-np.ones(3), np.ones(3))
    assert B.intersect(B).intersect(HPolytope(np.ones((1, 3)), [5.0])).remove_redundant().n_rows == 6


@pytest.mark.parametrize("method", ["auto", "lp"])
def test_redundant_mask_equals_one_lp_per_row(monkeypatch, method):
    # Every verdict must be the one an LP per row gives (scipy's HiGHS on max F_r x over P, called here
    # directly; tolerance 1e-9 as in redundant_mask). Rows cut, tangent to and clear of P, in 3 and 6
    # dimensions. "auto": the maximum over Qhull's vertices decides, after one LP (the Chebyshev centre);
    # "lp": rows that a point found by an earlier LP violates are decided without an LP of their own.
    from scipy.optimize import linprog

    import aeromanip.sets.polytope as polytope

    rng = np.random.default_rng(13)
    for n in (3, 6):
        P = _random_polytope(rng, n, 4 * n)
        F = rng.standard_normal((300, n))
        F /= np.linalg.norm(F, axis=1, keepdims=True)
        h = np.array([-linprog(-row, A_ub=P.F, b_ub=P.f, bounds=(None, None)).fun for row in F])
        f = h + rng.choice([-0.3, -1e-3, 0.0, 1e-3, 0.3], size=h.shape)
        expected = h <= f + 1e-9
        calls = []

        def counted(*args, _lp=polytope._lp_max, calls=calls):
            calls.append(1)
            return _lp(*args)

        monkeypatch.setattr(polytope, "_lp_max", counted)
        np.testing.assert_array_equal(P.redundant_mask(F, f, method=method), expected)
        monkeypatch.undo()
        if method == "auto":
            assert len(calls) == 1, (n, len(calls))
        else:
            # The saving is real: 185 (3-D) and 227 (6-D) LPs for the 300 rows here.
            assert 0 < len(calls) < 0.8 * len(F), (n, len(calls))


def test_remove_redundant_by_vertices_equals_lp():
    # The facets Qhull reports are exactly the rows one LP per row keeps (same rows, same order), on
    # random polytopes with 40 n random rows plus a box in 2, 4 and 6 dimensions; and the vertex view
    # handed to the result is its own: every vertex on >= n of its rows (1e-9).
    rng = np.random.default_rng(14)
    for n in (2, 4, 6):
        P = _random_polytope(rng, n, 40 * n)
        by_lp, by_vertices = P.remove_redundant(method="lp"), P.remove_redundant()
        np.testing.assert_array_equal(by_vertices.F, by_lp.F)
        np.testing.assert_array_equal(by_vertices.f, by_lp.f)
        assert by_lp.n_rows < 0.8 * P.n_rows, (n, by_lp.n_rows, P.n_rows)  # many redundant rows
        view = by_vertices._vertex_view()
        tight = np.abs(view.points @ by_vertices.F.T - by_vertices.f) <= 1e-9
        assert tight.sum(axis=1).min() >= n


def test_vertex_products_in_blocks(monkeypatch):
    # The products of vertices and rows are taken a few at a time (memory); the maxima do not depend on
    # the block size (1e-12: BLAS may round a product of a sub-block differently, by an ulp).
    import aeromanip.sets.polytope as polytope

    rng = np.random.default_rng(16)
    points, F = rng.standard_normal((50, 4)), rng.standard_normal((23, 4))
    expected = (points @ F.T).max(axis=0)
    monkeypatch.setattr(polytope, "_BLOCK", 120)  # 2 rows per block, the last one short
    np.testing.assert_allclose(polytope._max_over(points, F), expected, rtol=0, atol=1e-12)
    assert polytope._max_over(points, F[:0]).shape == (0,)


def test_thin_or_one_dimensional_sets_fall_back_to_lps():
    # A segment in 2-D (Chebyshev radius 0) and any 1-D set have no Qhull view; the LPs decide
    # (closed form: the segment x ∈ [-1, 1], y = 0 implies x <= 1 but not x <= 0.5).
    segment = HPolytope(
        np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.array([1, 1, 0, 0.0])
    )
    assert segment._vertex_view() is None
    np.testing.assert_array_equal(
        segment.redundant_mask(np.array([[1.0, 0.0]] * 2), [1.0, 0.5]), [True, False]
    )
    line = HPolytope.box([-1.0], [2.0])
    assert line._vertex_view() is None
    assert line.intersect(HPolytope(np.array([[1.0]]), [3.0])).remove_redundant().n_rows == 2


def test_pickle_drops_the_vertex_cache():
    import pickle

    P = _random_polytope(np.random.default_rng(15), 3, 20).remove_redundant()
    assert P._vertex_view() is not None
    Q = pickle.loads(pickle.dumps(P))
    assert "_qhull" not in Q.__dict__
    np.testing.assert_array_equal(Q.F, P.F)
    assert Q._vertex_view().points.shape == P._vertex_view().points.shape


def test_affine_preimage_and_intersection():
    rng = np.random.default_rng(12)
    P = _random_polytope(rng, 3, 5)
    A, b = rng.standard_normal((3, 3)), rng.standard_normal(3) * 0.1
    pre = P.affine_preimage(A, b)
    x = rng.uniform(-3, 3, size=(5000, 3))
    np.testing.assert_array_equal(pre.contains(x), P.contains(x @ A.T + b))
    Q = HPolytope.box(-0.5 * np.ones(3), 0.5 * np.ones(3))
    np.testing.assert_array_equal(P.intersect(Q).contains(x), P.contains(x) & Q.contains(x))


def test_vertices_of_a_box():
    V = HPolytope.box([0.0, 0.0, 0.0], [1.0, 2.0, 3.0]).vertices()
    assert V.shape == (8, 3)
    assert {tuple(v) for v in V} == {(a, b, c) for a in (0.0, 1.0) for b in (0.0, 2.0) for c in (0.0, 3.0)}


def test_inner_box_lies_inside_and_touches_a_row():
    # Set property: every vertex of the box satisfies every row in floating point (no tolerance), and
    # the box grown by 1e-6 puts a vertex outside some row (the scaling makes one row tight, up to the
    # 1e-9 margin). Random bounded polytopes containing the origin, n = 2..6, up to 400 rows.
    rng = np.random.default_rng(3)
    for n in (2, 3, 6):
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=n)))
        for r in (5, 40, 400):
            P = _random_polytope(rng, n, r)
            h = inner_box(P.F, P.f)
            assert np.all(h > 0)
            assert np.all(P.F @ (signs * h).T <= P.f[:, None])
            assert np.any(P.F @ (signs * h * (1 + 1e-6)).T > P.f[:, None])


def test_inner_box_of_unbounded_and_degenerate_sets():
    # Closed form: a coordinate no row involves is unbounded (inf); an offset that is not positive (the
    # origin on or outside the boundary) gives the empty box, which no point passes.
    h = inner_box(np.array([[1.0, 0.0, 0.0], [0.0, -2.0, 0.0]]), np.array([1.0, 3.0]))
    np.testing.assert_allclose(h[:2], [1.0, 1.5], rtol=1e-8)
    assert h[2] == np.inf
    np.testing.assert_array_equal(inner_box(np.eye(2), np.array([1.0, 0.0])), [-1.0, -1.0])
    np.testing.assert_array_equal(inner_box(np.zeros((0, 2)), np.zeros(0)), [np.inf, np.inf])
