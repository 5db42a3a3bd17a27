"""DenseQP (DAQP wrapper) against quadprog, an independent dual active-set solver (Goldfarb-Idnani)."""

from __future__ import annotations

import numpy as np
import pytest
import quadprog

from aeromanip.controllers.qp import DenseQP, QPStatus


def _random_qp(rng: np.random.Generator, n: int, m: int):
    M = rng.standard_normal((n, n))
    H = M @ M.T + 0.5 * np.eye(n)  # strictly convex
    A = rng.standard_normal((m, n))
    # Pull the unconstrained optimum far out so that constraints are active; x = 0 stays feasible.
    f = 10.0 * rng.standard_normal(n)
    bupper = rng.uniform(0.1, 1.0, m)
    blower = -rng.uniform(0.1, 1.0, m)
    return H, f, A, bupper, blower


def _quadprog(H, f, A, bupper, blower, lb=None, ub=None):
    """min 0.5 x'Hx + f'x s.t. blower <= Ax <= bupper (and lb <= x <= ub) with quadprog's C'x >= b."""
    C = [A, -A]
    b = [blower, -bupper]
    if lb is not None:
        n = H.shape[0]
        C += [np.eye(n), -np.eye(n)]
        b += [lb, -ub]
    return quadprog.solve_qp(H, -f, np.vstack(C).T, np.concatenate(b), 0)[0]


def test_matches_quadprog_on_random_qps_with_active_constraints():
    # Tolerance 1e-6 (absolute, on x of order 1): both solvers are exact active-set methods, so they
    # agree to round-off times the conditioning; expected value: quadprog.
    rng = np.random.default_rng(0)
    n_active_total = 0
    for trial in range(50):
        n, m = int(rng.integers(2, 25)), int(rng.integers(1, 60))
        H, f, A, bu, bl = _random_qp(rng, n, m)
        qp = DenseQP(H, f, A, bu, bl, settings={"primal_tol": 1e-10})
        res = qp.solve()
        assert res.status == QPStatus.OPTIMAL, trial
        x_ref = _quadprog(H, f, A, bu, bl)
        np.testing.assert_allclose(res.x, x_ref, atol=1e-6, rtol=0)
        Ax = A @ res.x
        n_active_total += int(np.sum(np.isclose(Ax, bu, atol=1e-8) | np.isclose(Ax, bl, atol=1e-8)))
        assert qp.constraint_violation(res.x) <= 1e-9
    assert n_active_total >= 50  # the test exercised active constraints, not just H x = -f


def test_simple_bounds_and_update_in_place_match_quadprog():
    # Setup once, then new f and bounds per "step" through update(); each step equals a fresh quadprog
    # solve to 1e-6 (expected value: quadprog).
    rng = np.random.default_rng(1)
    n, m = 12, 20
    H, f, A, bu, bl = _random_qp(rng, n, m)
    lb, ub = -rng.uniform(0.05, 0.5, n), rng.uniform(0.05, 0.5, n)
    qp = DenseQP(H, f, A, bu, bl, lb=lb, ub=ub, settings={"primal_tol": 1e-10})
    f_buf = qp.f
    for _ in range(20):
        f2 = 10.0 * rng.standard_normal(n)
        bu2, bl2 = rng.uniform(0.1, 1.0, m), -rng.uniform(0.1, 1.0, m)
        assert qp.update(f=f2, bupper=bu2, blower=bl2)
        res = qp.solve()
        assert res.status == QPStatus.OPTIMAL
        np.testing.assert_allclose(res.x, _quadprog(H, f2, A, bu2, bl2, lb, ub), atol=1e-6, rtol=0)
    # Writing into the buffers directly, then flagging them, is the same update.
    assert qp.f is f_buf
    f3 = rng.standard_normal(n)
    qp.f[:] = f3
    assert qp.update(f_changed=True)
    np.testing.assert_allclose(qp.solve().x, _quadprog(H, f3, A, bu2, bl2, lb, ub), atol=1e-6, rtol=0)


def test_failures_are_statuses_not_exceptions():
    H, f = np.eye(2), np.zeros(2)
    A = np.array([[1.0, 0.0], [1.0, 0.0]])
    # x1 <= -1 and x1 >= 1: infeasible.
    qp = DenseQP(H, f, A, np.array([-1.0, np.inf]), np.array([-np.inf, 1.0]))
    res = qp.solve()
    assert res.status == QPStatus.INFEASIBLE and not res.status.ok
    # The same rows softened: solvable, reported as soft-optimal.
    qs = DenseQP(H, f, A, np.array([-1.0, np.inf]), np.array([-np.inf, 1.0]), soft=np.array([True, True]))
    assert qs.solve().status == QPStatus.SOFT_OPTIMAL
    # blower > bupper is rejected by DAQP's update; solve must not return the stale solution as optimal.
    ok = DenseQP(H, np.array([-1.0, -1.0]), A[:1], np.array([0.5]), np.array([-0.5]))
    assert ok.solve().status == QPStatus.OPTIMAL
    assert not ok.update(bupper=np.array([-1.0]), blower=np.array([1.0]))
    assert ok.solve().status == QPStatus.INVALID_DATA
    assert ok.update(bupper=np.array([0.5]), blower=np.array([-0.5]))
    assert ok.solve().status == QPStatus.OPTIMAL
    # NaN data: DAQP reports success with NaN output; the wrapper reports NONFINITE.
    ok.update(f=np.array([np.nan, 0.0]))
    assert ok.solve().status == QPStatus.NONFINITE
    # A setup that fails (inconsistent bounds) does not raise either.
    bad = DenseQP(H, f, A[:1], np.array([-1.0]), np.array([1.0]))
    assert bad.solve().status == QPStatus.INVALID_DATA


def test_iteration_limit_is_a_status():
    rng = np.random.default_rng(3)
    H, f, A, bu, bl = _random_qp(rng, 20, 60)
    qp = DenseQP(H, f, A, bu, bl, settings={"iter_limit": 2})
    assert qp.solve().status == QPStatus.ITERATION_LIMIT


def test_shape_errors_are_raised_at_construction():
    with pytest.raises(ValueError, match="f: expected shape"):
        DenseQP(np.eye(3), np.zeros(2))
    with pytest.raises(ValueError, match="lb and ub"):
        DenseQP(np.eye(2), np.zeros(2), lb=np.zeros(2))


def test_compiled_daqp_equals_the_binding():
    """DAQP's C API from compiled code (CompiledDAQP, kernels/daqp.c) and its Python binding (DenseQP),
    both warm-started by their previous solves, over 60 problems whose H, A, f and bounds all change
    (some with active bounds, some infeasible): the same exit status, the same iterations and the same
    solution, bit for bit (the same solver code on the same numbers)."""
    from aeromanip import native
    from aeromanip.controllers.kernels import library
    from aeromanip.controllers.qp import CompiledDAQP

    if not native.native_enabled():
        pytest.skip("no working C compiler")
    rng = np.random.default_rng(11)
    n, m = 12, 9

    def problem():
        M = rng.standard_normal((n, n))
        return M @ M.T + n * np.eye(n), 3 * rng.standard_normal(n), rng.standard_normal((m, n))

    H, f, A = problem()
    kw = dict(lb=-np.ones(n), ub=np.ones(n), settings={"primal_tol": 1e-10})
    a, b = (DenseQP(H, f, A, np.ones(m), -np.ones(m), **kw) for _ in range(2))
    compiled = CompiledDAQP(a, library())
    statuses = []
    for k in range(60):
        H, f, A = problem()
        lo = -np.ones(m) if k % 10 else np.full(m, 5.0)  # every tenth problem infeasible: rows above 5
        for q in (a, b):
            q.H[:], q.f[:], q.A[:], q.blower[:], q.bupper[:] = (
                H,
                f,
                A,
                lo,
                np.maximum(lo, 1.0) + (k % 10 == 0),
            )
        ra = compiled.solve()
        b.update(H_changed=True, f_changed=True, A_changed=True, bounds_changed=True)
        rb = b.solve()
        assert ra.status == rb.status and ra.iterations == rb.iterations, k
        if rb.status.ok:
            assert np.array_equal(ra.x, rb.x), k
        statuses.append(rb.status)
    assert QPStatus.OPTIMAL in statuses and QPStatus.INFEASIBLE in statuses


@pytest.mark.parametrize("compiled", [False, True])
def test_reset_forgets_the_working_set(compiled):
    """After ``reset`` a solve is the one of a new solver, bit for bit and iteration for iteration; without
    it the same solve is warm-started by the previous one's working set (measured: 10 iterations against a
    new solver's 6), which is what makes a reset controller differ from a new one."""
    from aeromanip import native
    from aeromanip.controllers.kernels import library
    from aeromanip.controllers.qp import CompiledDAQP

    if compiled and not native.native_enabled():
        pytest.skip("no working C compiler")
    rng = np.random.default_rng(5)
    n, m = 10, 6
    M = rng.standard_normal((n, n))
    H, A = M @ M.T + n * np.eye(n), rng.standard_normal((m, n))
    f1, f2 = 20 * rng.standard_normal(n), 20 * rng.standard_normal(n)  # large: many active bounds

    def solver():
        q = DenseQP(
            H, f1, A, np.ones(m), -np.ones(m), lb=-np.ones(n), ub=np.ones(n), settings={"primal_tol": 1e-10}
        )
        c = CompiledDAQP(q, library()) if compiled else None

        def solve(f):
            q.f[:] = f
            if c is not None:
                return c.solve(matrices=False)
            q.update(f_changed=True)
            return q.solve()

        return q, c, solve

    def result(r):
        return r.x.copy(), r.iterations

    _, _, fresh = solver()
    x_new, it_new = result(fresh(f2))
    q, c, solve = solver()
    solve(f1)
    x_warm, it_warm = result(solve(f2))
    (c or q).reset()
    x_reset, it_reset = result(solve(f2))
    assert np.array_equal(x_reset, x_new) and it_reset == it_new
    assert it_warm != it_new  # the warm start the reset removes
    np.testing.assert_allclose(x_warm, x_new, rtol=0, atol=1e-9)  # the same optimum either way
