"""Reachable tubes (35) and tightening (36) against explicit vertex/point-set enumeration."""

import itertools

import numpy as np
import pytest

from aeromanip.sets import Zonotope, reachable_tube, tighten_box, tighten_inputs, tube_size


def _box_vertices(w):
    return np.array(list(itertools.product(*[(-wi, wi) for wi in w])))


def _point_tube(A_list, W_vertex_sets):
    """Independent R(i): finite point sets P(0) = {0}, P(i+1) = {A p + v}, whose convex hulls are R(i)."""
    n = A_list[0].shape[0]
    sets = [np.zeros((1, n))]
    for A, V in zip(A_list, W_vertex_sets, strict=True):
        P = sets[-1] @ A.T
        sets.append((P[:, None, :] + V[None, :, :]).reshape(-1, n))
    return sets


def test_tighten_equals_vertex_enumeration():
    # Expected: f_r - max over all 2^m points Gσ of F_r·x (every vertex of R is one of them). Tol 1e-10.
    rng = np.random.default_rng(30)
    worst = 0.0
    for n in range(2, 5):
        for m in range(1, 9):
            F, f = rng.standard_normal((7, n)), rng.uniform(1, 2, 7)
            G = rng.standard_normal((n, m))
            pts = Zonotope(np.zeros(n), G).vertices_candidates()
            expected = f - (F @ pts.T).max(axis=1)
            worst = max(worst, np.abs(tighten_box(F, f, G) - expected).max())
    assert worst <= 1e-10


@pytest.mark.parametrize(("n", "N"), [(2, 4), (3, 3), (4, 2)])
def test_tube_tightening_equals_point_enumeration(n, N):
    # Tube of boxes, varying A_K(i); state rows F x <= f and input rows F_u K x <= f_u; expected from the
    # point-set recursion (an independent computation). Tolerance 1e-10.
    rng = np.random.default_rng(31 + n)
    A_list = [0.8 * np.eye(n) + 0.3 * rng.standard_normal((n, n)) for _ in range(N)]
    W = rng.uniform(0.01, 0.2, size=(N, n))
    G = reachable_tube(A_list, W)
    assert G.shape == (N + 1, n, N * n)
    sets = _point_tube(A_list, [_box_vertices(w) for w in W])
    F, f = rng.standard_normal((6, n)), rng.uniform(1, 2, 6)
    m_u = 2
    K = rng.standard_normal((m_u, n))
    F_u, f_u = np.vstack([np.eye(m_u), -np.eye(m_u)]), np.ones(2 * m_u)
    fx, fu = tighten_box(F, f, G), tighten_inputs(F_u, f_u, K, G)
    assert fx.shape == (N + 1, 6) and fu.shape == (N + 1, 2 * m_u)
    for i, P in enumerate(sets):
        np.testing.assert_allclose(fx[i], f - (F @ P.T).max(axis=1), rtol=0, atol=1e-10)
        np.testing.assert_allclose(fu[i], f_u - (F_u @ K @ P.T).max(axis=1), rtol=0, atol=1e-10)


def test_tube_with_zonotope_disturbances():
    # General centered zonotopes W(i) of different orders; expected from point enumeration (tol 1e-10).
    rng = np.random.default_rng(40)
    n, N = 3, 3
    A = 0.9 * np.eye(n) + 0.2 * rng.standard_normal((n, n))
    Ws = [Zonotope(np.zeros(n), 0.1 * rng.standard_normal((n, m))) for m in (1, 3, 2)]
    G = reachable_tube(A, Ws)
    assert G.shape[2] == tube_size(Ws, n) == 6
    sets = _point_tube([A] * N, [Z.vertices_candidates() for Z in Ws])
    F, f = rng.standard_normal((5, n)), np.ones(5)
    for i, P in enumerate(sets):
        np.testing.assert_allclose(tighten_box(F, f, G[i]), f - (F @ P.T).max(axis=1), rtol=0, atol=1e-10)
    with pytest.raises(ValueError):
        reachable_tube(A, [Zonotope(np.ones(n), np.eye(n))])


def test_out_buffer_is_refilled_in_place():
    rng = np.random.default_rng(41)
    n, N = 3, 4
    out = np.full((N + 1, n, N * n), np.nan)  # garbage must be overwritten everywhere
    for _ in range(3):
        A = [rng.standard_normal((n, n)) for _ in range(N)]
        W = rng.uniform(0, 1, (N, n))
        G = reachable_tube(A, W, out=out)
        assert G is out
        np.testing.assert_array_equal(G, reachable_tube(A, W))
    assert np.all(out[0] == 0.0)
    with pytest.raises(ValueError):
        reachable_tube(A, W, out=np.zeros((N, n, N * n)))
