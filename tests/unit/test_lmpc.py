"""Translational LMPC, eqs. (13)-(18)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from aeromanip.config import load_config
from aeromanip.controllers.lmpc import TranslationalLMPC, augment, translational_model
from aeromanip.controllers.qp import QPStatus


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


def _plant_step(c: TranslationalLMPC, x: np.ndarray, u: np.ndarray, w: np.ndarray | None = None):
    """The discrete model (13) with gravity and an optional specific-force disturbance w (m/s²)."""
    a = np.array([0.0, 0.0, -c.g]) + (0.0 if w is None else w)
    return c.A_m @ x + c.B_m @ u + c.Bd_m @ a


def test_model_matrices(cfg):
    # Expected values: eq. (15) as printed (Euler) and the exact ZOH double integrator; eq. (17).
    m, dt = 5.0, 0.05
    A, B, Bd = translational_model(m, dt, "euler")
    np.testing.assert_array_equal(A[:2, :2], [[1.0, dt], [0.0, 1.0]])
    np.testing.assert_array_equal(B[:2, 0], [0.0, dt / m])
    np.testing.assert_array_equal(Bd[4:, 2], [0.0, dt])
    A, B, _ = translational_model(m, dt, "zoh")
    np.testing.assert_allclose(B[2:4, 1], [dt * dt / (2 * m), dt / m], rtol=1e-15)
    Aa, Ba, _ = augment(A, B, B)
    np.testing.assert_array_equal(Aa[6:, :6], A)  # C_m A_m
    np.testing.assert_array_equal(Aa[6:, 6:], np.eye(6))
    np.testing.assert_array_equal(Ba[6:], B)  # C_m B_m
    # The model mass is the UAV body mass, not the total UAM mass.
    assert TranslationalLMPC(cfg).mass == cfg.uam.m_uav


def test_long_horizon_matches_lqr_of_the_same_model(cfg):
    """Unconstrained LMPC with N = 200 equals the infinite-horizon LQR (DARE) of the same model.

    The augmented model (17) has an uncontrollable mode at z = 1 per axis, so its own DARE has no
    stabilising solution; on the invariant subspace of model-consistent increments it is the minimal
    realisation z = (x_m(k), u(k-1)), input Δu, mapped by X = M z. That LQR has Q_z = M'QM, and the cost
    of (18) starts at i = 1, which only drops the constant z(0)'Q_z z(0): same gain. Expected value:
    scipy.linalg.solve_discrete_are. Tolerance: 1e-6 relative on Δu(0|k) (measured ~1e-8; the
    finite-horizon gain converges geometrically, N = 200 = 10 s is ~2 closed-loop time constants).
    """
    N = 200
    c = TranslationalLMPC(cfg, params=replace(cfg.controller.translation, horizon=N))
    Am, Bm = c.A_m, c.B_m
    Ai = np.linalg.inv(Am)
    M = np.block([[np.eye(6) - Ai, Ai @ Bm], [np.eye(6), np.zeros((6, 3))]])
    Az = np.block([[Am, Bm], [np.zeros((3, 6)), np.eye(3)]])
    Bz = np.vstack([Bm, np.eye(3)])
    np.testing.assert_allclose(M @ Az, c.A @ M, atol=1e-14)  # X = M z is a realisation of (17)
    np.testing.assert_allclose(M @ Bz, c.B, atol=1e-14)
    Q, R = np.diag(c.params.Q), np.diag(c.params.R)
    P = sla.solve_discrete_are(Az, Bz, M.T @ Q @ M, R)
    K = np.linalg.solve(R + Bz.T @ P @ Bz, Bz.T @ P @ Az)
    rng = np.random.default_rng(1)
    hover = np.array([0.0, 0.0, c.mass * c.g])
    for _ in range(5):
        # Small offsets: no constraint is active, so the constrained QP is the unconstrained one.
        x = rng.uniform(-0.05, 0.05, 6)
        ref = np.zeros(6)
        ref[0::2] = rng.uniform(-0.1, 0.1, 3)  # zero velocity: X_r = M z_r lies in the subspace
        u_prev = hover + rng.uniform(-0.5, 0.5, 3)
        c.reset()
        u, info = c(0.0, x, ref, u_prev=u_prev)
        assert info.status == QPStatus.OPTIMAL and not info.fallback
        du_lqr = -K @ np.concatenate([x - ref, u_prev - hover])
        assert np.linalg.norm(u - u_prev - du_lqr) <= 1e-6 * np.linalg.norm(du_lqr)


def test_constraints_hold_on_the_qp_solution(cfg):
    # Large errors and velocities activate the tilt cone, the thrust bounds and the velocity bounds;
    # the planned inputs and predicted velocities respect them to 1e-9 (hard QP, primal_tol 1e-10).
    c = TranslationalLMPC(
        cfg, params=replace(cfg.controller.translation, Q=np.r_[[1.0] * 6, [100.0, 5.0] * 3])
    )
    rng = np.random.default_rng(2)
    hits = {"cone": 0, "fz": 0, "vel": 0}
    tol = 1e-9
    for _ in range(200):
        c.reset()
        x = np.zeros(6)
        x[0::2] = rng.uniform(-20, 20, 3)
        x[1::2] = rng.uniform(-3.5, 3.5, 3)
        u, info = c(0.0, x, np.zeros(6))
        assert info.status == QPStatus.OPTIMAL, info.status
        U, V = info.inputs, info.predicted[:, 1::2]
        tz = c.tan_tilt * U[:, 2]
        assert np.all(np.abs(U[:, :2]) <= tz[:, None] + tol)
        assert np.all(U[:, 2] >= c.force_z_min - tol) and np.all(U[:, 2] <= c.force_z_max + tol)
        assert np.all(np.abs(V) <= c.vel_max + tol)
        np.testing.assert_allclose(U[0], u, rtol=0, atol=1e-12)
        hits["cone"] += int(np.any(np.abs(U[:, :2]) >= tz[:, None] - 1e-6))
        hits["fz"] += int(np.any((U[:, 2] <= c.force_z_min + 1e-6) | (U[:, 2] >= c.force_z_max - 1e-6)))
        hits["vel"] += int(np.any(np.abs(V) >= c.vel_max - 1e-6))
    assert min(hits.values()) > 0, hits  # every kind of constraint was active somewhere


def test_infeasible_velocity_bounds_are_softened_then_fallbacks(cfg):
    c = TranslationalLMPC(cfg)
    # |ẋ| = 8 m/s > vel_max = 4 cannot be brought back within one step: the hard QP is infeasible.
    x = np.array([0.0, 8.0, 0.0, 0.0, 0.0, 0.0])
    u, info = c(0.0, x, np.zeros(6))
    assert info.status == QPStatus.SOFT_OPTIMAL and not info.fallback
    assert np.all(np.isfinite(u))
    # NaN state: no QP can be solved; the shifted previous plan is used, then (after N-1 steps) the
    # unconstrained law, projected on the input set; never an exception.
    kinds = []
    for k in range(1, c.N + 2):
        u, info = c(0.05 * k, np.full(6, np.nan), np.zeros(6))
        kinds.append(info.fallback_kind)
        assert info.fallback and np.all(np.isfinite(u))
        assert abs(u[0]) <= c.tan_tilt * u[2] + 1e-12 and c.force_z_min <= u[2] <= c.force_z_max
    assert kinds[: c.N - 1] == ["shifted"] * (c.N - 1)
    assert kinds[-1] == "hold"  # the unconstrained law of a NaN state is NaN: the force is held
    assert info.fallback_count == c.N + 1
    c.reset()
    assert c(0.0, np.zeros(6), np.zeros(6))[1].fallback_count == 0


@pytest.mark.parametrize("compiled", [False, True])
def test_lqr_fallback_is_the_unconstrained_minimiser(cfg, compiled):
    # Expected value: the first block of -H⁻¹ f with f from the same data (closed form).
    from aeromanip import native
    from aeromanip.controllers.kernels import library

    if compiled and not native.native_enabled():
        pytest.skip("no working C compiler")
    c = TranslationalLMPC(cfg, compiled=compiled)
    x = np.array([0.01, 0.0, -0.02, 0.0, 0.01, 0.0])
    u_opt, info = c(0.0, x, np.zeros(6))  # inactive constraints: QP = unconstrained
    c.reset()
    c._plan_age = c.N  # no plan to shift
    c.qp._data_ok = False  # force a failure of both QPs ...
    c.qp_soft._data_ok = False
    c.qp._setup = c.qp_soft._setup = lambda: False  # ... that cannot be repaired
    if compiled:  # the compiled step: its QP numbers, then the solver's refusal (-100: invalid data)
        lib = library()
        c._step_c = lambda ws, qp, inc, traj, du: (lib.lmpc_prepare(ws, inc, traj), -100)[1]
    u_fb, info = c(0.0, x, np.zeros(6))
    assert info.fallback_kind == "lqr"
    np.testing.assert_allclose(u_fb, u_opt, rtol=0, atol=1e-9)


def test_closed_loop_step_paper_weights(cfg):
    """Table II weights (Q = 10·I_12 also on velocity and on Δx) give a slow, well damped step response
    (time constant ≈ 5 s with N = 8): within 1e-3 m of the target after 40 s (measured 3.7e-4 m),
    velocities within the bounds, no fallback. Plant: the discrete model (13)."""
    c = TranslationalLMPC(cfg)
    x, ref = np.zeros(6), np.array([1.0, 0.0, -1.0, 0.0, 0.5, 0.0])
    for k in range(800):
        u, info = c(0.05 * k, x, ref)
        assert not info.fallback
        x = _plant_step(c, x, u)
    assert np.max(np.abs(x[0::2] - ref[0::2])) < 1e-3


def test_closed_loop_step_within_5s_and_offset_free(cfg):
    """A tracking tuning (Q = diag(1·I_6, [100, 5]·3): position-weighted) reaches 1e-3 m in 5 s (measured
    < 1e-6 m); a constant unmodelled force (1 m/s² per axis, not given to the controller) is rejected by
    the velocity form (integral action): error < 1e-3 m after 10 s. Plant: the discrete model (13)."""
    p = replace(cfg.controller.translation, Q=np.r_[[1.0] * 6, [100.0, 5.0] * 3])
    c = TranslationalLMPC(cfg, params=p)
    x, ref = np.zeros(6), np.array([1.0, 0.0, -1.0, 0.0, 0.5, 0.0])
    for k in range(100):
        u, _ = c(0.05 * k, x, ref)
        x = _plant_step(c, x, u)
    assert np.max(np.abs(x[0::2] - ref[0::2])) < 1e-3
    c.reset()
    x, w = np.zeros(6), np.array([1.0, -1.0, 1.0])
    for k in range(200):
        u, _ = c(0.05 * k, x, ref)
        x = _plant_step(c, x, u, w)
    assert np.max(np.abs(x[0::2] - ref[0::2])) < 1e-3


def test_known_disturbance_and_trajectory_reference(cfg):
    # A measured disturbance step enters through ε = Δw: after it, the force compensates it exactly
    # in steady state (u = m(g e3 - w)); tolerance 1e-6 N after 40 s (paper weights, slow loop).
    c = TranslationalLMPC(cfg)
    x, ref, w = np.zeros(6), np.zeros(6), np.array([0.3, -0.2, 0.5])
    for k in range(800):
        u, _ = c(0.05 * k, x, ref, disturbance=w if k >= 10 else np.zeros(3))
        x = _plant_step(c, x, u, w if k >= 10 else None)
    np.testing.assert_allclose(u, c.mass * (np.array([0.0, 0.0, c.g]) - w), atol=1e-6)
    # A constant reference given as an (N, 6) trajectory gives the same command (to round-off, 1e-9 N).
    c1, c2 = TranslationalLMPC(cfg), TranslationalLMPC(cfg)
    x, r = np.array([0.2, 0.1, -0.1, 0.0, 0.3, -0.2]), np.array([1.0, 0.0, 2.0, 0.0, 3.0, 0.0])
    u1, _ = c1(0.0, x, r)
    u2, _ = c2(0.0, x, np.tile(r, (c2.N, 1)))
    np.testing.assert_allclose(u1, u2, atol=1e-9)
    # Tracking a circle (paper-s1 like, 1.5 m radius, period 20 s) with its velocity reference: the
    # error after 20 s stays below 5 mm (measured 0.6 mm; with a constant reference instead: 12 cm).
    om = 2 * np.pi / 20
    c = TranslationalLMPC(cfg)

    def r_at(t):
        return np.array(
            [
                1.5 * np.sin(om * t),
                1.5 * om * np.cos(om * t),
                1.5 * np.cos(om * t) - 1.5,
                -1.5 * om * np.sin(om * t),
                1 + 0.1 * t,
                0.1,
            ]
        )

    x = r_at(0.0)
    errs = []
    for k in range(800):
        t = 0.05 * k
        traj = np.array([r_at(t + 0.05 * (i + 1)) for i in range(c.N)])
        u, info = c(t, x, traj)
        x = _plant_step(c, x, u)
        if t >= 20.0:
            errs.append(np.max(np.abs(x[0::2] - r_at(t + 0.05)[0::2])))
    assert max(errs) < 5e-3, max(errs)


def test_compiled_step_equals_the_numpy_reference():
    """The compiled ``lmpc.c`` and the NumPy path of TranslationalLMPC, fed the same 30 calls (constant and
    trajectory references, steps one period apart and not, a changing disturbance): the QP numbers each
    step hands to DAQP (f and the row bounds) within 1e-12 of their largest magnitude, the command,
    predictions and inputs within 1e-8 of theirs (the solve multiplies the data's round-off by the
    problem's conditioning: these random states leave the velocity box, and the softened rows weigh
    violations by 1/rho_soft = 1e8; measured 4.7e-9), the same statuses."""
    from aeromanip import native

    if not native.native_enabled():
        pytest.skip("no working C compiler")
    cfg = load_config("paper")
    a, b = TranslationalLMPC(cfg, compiled=True), TranslationalLMPC(cfg, compiled=False)
    assert a.compiled and not b.compiled
    rng = np.random.default_rng(4)
    N, t, u_last = a.N, 0.0, None
    for k in range(30):
        t += a.dt if k % 7 else 0.37 * a.dt  # every 7th call is not one period after the last
        x = rng.normal(scale=(0.5, 2.0, 0.5, 2.0, 0.5, 2.0))
        w = rng.normal(scale=0.3, size=3)
        ref = rng.normal(size=(N, 6)) if k % 2 else rng.normal(size=6)
        # Both start from the reference's last force (each would otherwise carry its own round-off on).
        (ua, ia), (ub, ib) = (m(t, x, ref, u_prev=u_last, disturbance=w) for m in (a, b))
        u_last = ub
        for what, p, q in (("f", a.qp.f, b.qp.f), ("bupper", a.qp.bupper, b.qp.bupper)):
            scale = max(1.0, float(np.abs(q).max()))
            np.testing.assert_allclose(p, q, rtol=0, atol=1e-12 * scale, err_msg=f"{what} at call {k}")
        np.testing.assert_allclose(a.qp.blower, b.qp.blower, rtol=0, atol=1e-12 * 1e30)
        assert ia.status == ib.status and ia.fallback_kind == ib.fallback_kind
        for p, q in ((ua, ub), (ia.predicted, ib.predicted), (ia.inputs, ib.inputs)):
            np.testing.assert_allclose(p, q, rtol=0, atol=1e-8 * max(1.0, float(np.abs(q).max())))
