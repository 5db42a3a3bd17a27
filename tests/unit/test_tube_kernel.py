"""The compiled tube kernel against its NumPy reference, and the reference against first principles.

The C and NumPy implementations of :class:`~aeromanip.controllers.tube.kernel.TubeKernel` sum in
different orders; on random instances of both controllers' sizes they agree to 1e-12 relative to each
array's largest entry. The NumPy reference itself is checked against the definitions: stepping the model
with U reproduces Φ x + Γ U (1e-12), the tube's generators are the propagated boxes, and H, f give the
cost (38) as a quadratic in U (1e-9 relative).
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import native
from aeromanip.controllers.tube.kernel import TubeKernel

SIZES = [(4, 3, 3), (5, 6, 3), (1, 2, 1), (7, 4, 2)]  # attitude, arm, and two odd shapes


def _instance(N, n, m, seed):
    rng = np.random.default_rng(seed)
    A = np.eye(n) + 0.3 * rng.normal(size=(N, n, n))
    B = rng.normal(size=(N, n, m))
    K = 0.5 * rng.normal(size=(m, n))
    W = rng.uniform(0.0, 0.2, size=(N, n))
    S = rng.normal(size=(n, n))
    Q, P = np.diag(rng.uniform(0.5, 2.0, n)), S @ S.T + np.eye(n)
    R = np.diag(rng.uniform(0.1, 1.0, m))
    return A, B, K, W, Q, P, R, rng.normal(size=n), rng.normal(size=n)


def _run(kernel, A, B, W, x, x_ref):
    N, m = kernel.N, kernel.m
    H, f = np.zeros((N * m, N * m)), np.zeros(N * m)
    kernel.bind_qp(H, f)
    kernel.predict(A, B, W)
    kernel.qp_data(x, x_ref)
    out = {k: getattr(kernel, k).copy() for k in ("Phi", "Gam", "G", "u_margin", "hull", "free")}
    return out | {"H": H, "f": f}


@pytest.mark.parametrize("N,n,m", SIZES)
def test_compiled_kernel_equals_numpy_reference(N, n, m):
    if not native.native_enabled():
        pytest.skip("no working C compiler (or AEROMANIP_NATIVE=0)")
    for seed in range(20):
        A, B, K, W, Q, P, R, x, xr = _instance(N, n, m, seed)
        ref = _run(TubeKernel(N, n, m, K, Q, P, R, compiled=False), A, B, W, x, xr)
        out = _run(TubeKernel(N, n, m, K, Q, P, R, compiled=True), A, B, W, x, xr)
        for name, a in ref.items():
            scale = max(1.0, float(np.abs(a).max()))
            err = float(np.abs(out[name] - a).max()) / scale
            assert err <= 1e-12, f"{name} (N={N}, n={n}, m={m}, seed {seed}): C and NumPy differ by {err:.2e}"


@pytest.mark.parametrize("N,n,m", SIZES)
def test_compiled_disturbance_bounds_equal_numpy_reference(N, n, m):
    if not native.native_enabled():
        pytest.skip("no working C compiler (or AEROMANIP_NATIVE=0)")
    rng = np.random.default_rng(N * 100 + n)
    p = 2 * n + 1
    hi = rng.uniform(0.5, 3.0, n + m)
    model = (rng.normal(size=(p, n)), rng.integers(0, n + m, p), 0.05 * hi, hi, rng.uniform(0, 0.1, n))
    prev = (rng.normal(size=(N + 1, n)), rng.uniform(0, 1, (N + 1, n)), rng.normal(size=(N, m)))
    _A, _B, K, _W, Q, P, R, _x, _xr = _instance(N, n, m, 7)
    out = []
    for compiled in (False, True):
        k = TubeKernel(N, n, m, K, Q, P, R, compiled=compiled)
        k.set_disturbance(*model)
        k.disturbance(*prev)
        out.append((k.W.copy(), k.xu.copy()))
    for a, b in zip(*out, strict=True):
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max())
    xu = out[0][1]
    assert np.all(xu >= 0.05 * hi) and np.all(xu <= hi)  # clipped to [lo, hi]


@pytest.mark.parametrize("compiled", [False, True])
def test_kernel_matches_its_definitions(compiled):
    if compiled and not native.native_enabled():
        pytest.skip("no working C compiler")
    N, n, m = 5, 6, 3
    A, B, K, W, Q, P, R, x, xr = _instance(N, n, m, 99)
    k = TubeKernel(N, n, m, K, Q, P, R, compiled=compiled)
    d = _run(k, A, B, W, x, xr)
    rng = np.random.default_rng(3)
    U = rng.normal(size=(N, m))
    # Stepping the model reproduces the condensed prediction.
    xs, xi = [], x.copy()
    for i in range(N):
        xi = A[i] @ xi + B[i] @ U[i]
        xs.append(xi)
    pred = d["Phi"] @ x + d["Gam"] @ U.ravel()
    np.testing.assert_allclose(pred, np.concatenate(xs), rtol=0, atol=1e-12 * max(1, np.abs(pred).max()))
    # Tube: R(i+1) = A_K(i) R(i) ⊕ W(i), built here generator by generator.
    gens = np.zeros((n, 0))
    for i in range(N):
        gens = np.hstack([(A[i] + B[i] @ K) @ gens, np.diag(W[i])])
        np.testing.assert_allclose(d["G"][i + 1][:, : gens.shape[1]], gens, atol=1e-12)
        np.testing.assert_allclose(d["hull"][i + 1], np.abs(gens).sum(axis=1), atol=1e-12)
        if i + 1 < N:
            np.testing.assert_allclose(d["u_margin"][i + 1], np.abs(K @ gens).sum(axis=1), atol=1e-12)

    # Cost (38): sum of stage costs with the terminal weight = ½ Uᵀ H U + fᵀ U + const.
    def cost(Uf):
        X = (d["Phi"] @ x + d["Gam"] @ Uf).reshape(N, n) - xr
        stage = sum(X[i] @ Q @ X[i] for i in range(N - 1)) + X[-1] @ P @ X[-1]
        return stage + sum(u @ R @ u for u in Uf.reshape(N, m))

    c0 = cost(np.zeros(N * m))
    for _ in range(5):
        Uf = rng.normal(size=N * m)
        quad = 0.5 * Uf @ d["H"] @ Uf + d["f"] @ Uf + c0
        assert abs(quad - cost(Uf)) <= 1e-9 * max(1.0, abs(cost(Uf)))


@pytest.mark.parametrize("N,n,m", SIZES)
@pytest.mark.parametrize("scale", [0.01, 10.0])  # small W: tightened bounds; large W: clamped
def test_compiled_bounds_and_plan_equal_numpy_reference(N, n, m, scale):
    if not native.native_enabled():
        pytest.skip("no working C compiler (or AEROMANIP_NATIVE=0)")
    A, B, K, W, Q, P, R, x, xr = _instance(N, n, m, 5)
    rng = np.random.default_rng(1)
    x_max, u_lo = rng.uniform(1, 3, n), -rng.uniform(1, 3, m)
    u_hi, U = -u_lo, rng.normal(size=N * m)
    results = []
    for compiled in (False, True):
        k = TubeKernel(N, n, m, K, Q, P, R, compiled=compiled)
        H, f = np.zeros((N * m, N * m)), np.zeros(N * m)
        lb, ub, bl, bu = np.zeros(N * m), np.zeros(N * m), np.zeros((N - 1) * n), np.zeros((N - 1) * n)
        k.bind_qp(H, f)
        k.set_disturbance(
            np.ones((1, n)), np.zeros(1, dtype=int), np.zeros(n + m), np.full(n + m, 5.0), np.zeros(n)
        )
        k.bind_bounds(x_max, lb, ub, bl, bu)
        k.predict(A, B, scale * W)
        k.qp_data(x, xr)
        flags = k.bounds(u_lo, u_hi, tube=True)
        k.xu[:] = 2.0  # the bounds W assumed, for the check of the plan
        X, exceeded = k.nominal(U, check=True)
        results.append((flags, exceeded, lb.copy(), ub.copy(), bl.copy(), bu.copy(), X))
        # The definition of "clamped": a margin beyond 45 % of the input range or 90 % of the state box.
        wide = (k.u_margin > 0.45 * (u_hi - u_lo)).any() or (k.hull[1:] > 0.9 * x_max).any()
        assert flags[0] == wide
    (f0, e0, *a0), (f1, e1, *a1) = results
    assert f0 == f1 and e0 == e1, (f0, f1, e0, e1)
    for a, b in zip(a0, a1, strict=True):
        assert a.shape == b.shape
        if a.size:  # N = 1 has no state rows
            assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max())


def test_kernel_that_does_not_compile_falls_back_to_numpy(tmp_path, monkeypatch):
    """A compiler that passes the probe but fails on the kernel's source: a RuntimeWarning naming the
    fallback, ``compiled`` False, and the step's arrays equal to the NumPy reference's (exactly: the
    same code path)."""
    from aeromanip.controllers import kernels
    from aeromanip.modelling import lpv_kernel
    from aeromanip.modelling.lpv_kernel import ArmLPVKernel, AttitudeHorizon

    def broken(c_path, lib_path):
        raise RuntimeError(f"compiling {c_path} failed: error: unknown type name 'double'")

    monkeypatch.setenv("AEROMANIP_CACHE", str(tmp_path))  # no library compiled before
    monkeypatch.setattr(native, "compile_c", broken)
    for loader in (kernels.library, lpv_kernel._library):
        loader.cache_clear()
    try:
        A, B, K, W, Q, P, R, x, xr = _instance(4, 3, 3, 7)
        with pytest.warns(RuntimeWarning, match="compiled kernels falls back to NumPy"):
            k = TubeKernel(4, 3, 3, K, Q, P, R, compiled=True)
        assert not k.compiled
        ref = _run(TubeKernel(4, 3, 3, K, Q, P, R, compiled=False), A, B, W, x, xr)
        out = _run(k, A, B, W, x, xr)
        assert all(np.array_equal(ref[key], out[key]) for key in ref)
        with pytest.warns(RuntimeWarning, match="LPV evaluations falls back to NumPy"):
            arm = ArmLPVKernel(3, 0.025, compiled=True)
        assert not arm.compiled
        horizon = AttitudeHorizon(np.ones(3), np.zeros((3, 3)), np.zeros((3, 3)), 0.025, A.copy(), B.copy())
        assert not horizon.compiled  # the failed load is remembered: no second compile, no second warning
    finally:
        kernels.library.cache_clear()
        lpv_kernel._library.cache_clear()


def test_kernel_sources_are_package_data_with_their_functions():
    """Each kernel's C source is a file of the package, declared as package data, and defines the
    functions its Python loader binds (a set property of the two texts)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    from pathlib import Path

    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    data = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["package-data"]["aeromanip"]
    assert "kernels/*.c" in data
    functions = {
        "tube.c": ("tube_predict", "tube_disturbance", "tube_bounds", "tube_nominal", "tube_qp"),
        "lpv.c": ("attitude_horizon", "arm_lpv"),
    }
    for name, names in functions.items():
        text = native.kernel_source(name)
        for fn in names:
            assert f" {fn}(" in text, (name, fn)
    with pytest.raises(FileNotFoundError):
        native.kernel_source("no_such_kernel.c")


def test_no_compiler_warns_once_and_takes_numpy(monkeypatch):
    """With no working compiler the default path is NumPy, said once per process in a RuntimeWarning
    that names the compiler and the fix; AEROMANIP_NATIVE=0 chooses NumPy silently."""
    import warnings

    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(native, "_warned_no_compiler", set())
    with pytest.warns(RuntimeWarning, match=r"no working C compiler \(CC='/nonexistent/cc'\).*fall back"):
        assert native.wanted(None) is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert native.wanted(None) is False  # said once
        monkeypatch.setenv("AEROMANIP_NATIVE", "0")
        monkeypatch.setattr(native, "_warned_no_compiler", set())
        assert native.wanted(None) is False
    assert native.wanted(True) is True  # an explicit choice is the caller's
