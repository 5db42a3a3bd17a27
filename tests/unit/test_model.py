"""The decoupled model of sec. II against closed forms, itself, and an independent engine (Pinocchio).

Tolerances: 1e-8 relative for the independent comparison; 1e-12 where two evaluations of
the same mathematics are compared (round-off of ~1e3 floating-point operations on O(1..100) numbers).
"""

from __future__ import annotations

import numpy as np
import pinocchio_oracle as oracle
import pytest

from aeromanip import Inputs, State
from aeromanip.modelling import UAMModel, arm_lpv, attitude_lpv
from conftest import OTHER_ARMS, config_with_arm

ARMS = ["paper", *OTHER_ARMS]


def _cfg(name, paper_cfg):
    return paper_cfg if name == "paper" else config_with_arm(OTHER_ARMS[name])


def _random_state(rng, n, scale=1.0):
    return State(
        pos=rng.normal(size=3),
        vel=scale * rng.normal(size=3),
        euler=rng.uniform(-0.8, 0.8, 3) * scale,
        omega=scale * rng.normal(size=3),
        q=rng.uniform(-1.5, 1.5, n),
        dq=2 * scale * rng.normal(size=n),
    )


def _random_inputs(rng, n):
    return Inputs(f_z=rng.uniform(20.0, 90.0), tau=rng.normal(size=3), tau_arm=rng.normal(size=n))


@pytest.mark.parametrize("arm", ARMS)
def test_exact_forward_dynamics_matches_pinocchio(arm, paper_cfg):
    cfg = _cfg(arm, paper_cfg)
    model = UAMModel(cfg.uam, coupling="exact")
    pm, pd = oracle.build(cfg.uam)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        s, u = _random_state(rng, cfg.uam.n_joints), _random_inputs(rng, cfg.uam.n_joints)
        a, b = model.forward_dynamics(s, u), oracle.forward_dynamics(pm, pd, s, u)
        x = np.concatenate([a.acc, a.domega, a.ddq])
        y = np.concatenate([b.acc, b.domega, b.ddq])
        worst = max(worst, np.abs(x - y).max() / np.linalg.norm(y))
    assert worst <= 1e-8, f"max relative error {worst:.3e}"


@pytest.mark.parametrize("coupling", ["paper", "exact"])
@pytest.mark.parametrize("arm", ["paper", "xy2-offset"])
def test_decomposition_rebuilds_newton_euler(arm, coupling, paper_cfg):
    cfg = _cfg(arm, paper_cfg)
    model = UAMModel(cfg.uam, coupling=coupling)
    rng = np.random.default_rng(2)
    n = cfg.uam.n_joints
    for _ in range(50):
        s = _random_state(rng, n)
        ddq, domega, f_z = rng.normal(size=n) * 5, rng.normal(size=3) * 3, rng.uniform(10, 90)
        r = model.reaction(s, ddq, domega, f_z)
        f, tau = model.reaction_wrench(s, ddq, domega, f_z)
        np.testing.assert_allclose(
            r.torque(s.omega, domega), tau, rtol=0, atol=1e-12 * (1 + np.abs(tau).max())
        )
        np.testing.assert_allclose(r.force(f_z), f, rtol=0, atol=1e-12 * (1 + np.abs(f).max()))
        # The τ̄ shortcut the attitude loop's settle step uses: the same generated function, bit for bit.
        np.testing.assert_array_equal(model.reaction_tau_bar(s, ddq, f_z), r.tau_bar)


def test_reaction_force_coefficient_is_constant(paper_cfg):
    """Closed form: the recursion moves a0 by rotations only, so d f_rea / d f_z = -(m_arm/m_total) e3."""
    uam = paper_cfg.uam
    for coupling in ("paper", "exact"):
        r = UAMModel(uam, coupling).reaction(
            _random_state(np.random.default_rng(3), 3), np.ones(3), np.ones(3), 40.0
        )
        np.testing.assert_allclose(r.M_f, [0, 0, -uam.arm.mass / uam.m_total], atol=1e-14)


@pytest.mark.parametrize("coupling", ["paper", "exact"])
def test_arm_terms_rebuild_joint_dynamics(coupling, paper_cfg):
    """M ddq + C dq + G equals the Newton-Euler joint torque; G = Q q + T (sinc split, eq. 39)."""
    uam = paper_cfg.uam
    model = UAMModel(uam, coupling)
    rng = np.random.default_rng(4)
    for _ in range(50):
        s = _random_state(rng, 3)
        domega, f_z = rng.normal(size=3), rng.uniform(10, 90)
        a = model.arm_terms(s, domega, f_z)
        np.testing.assert_allclose(a.Q @ s.q + a.T, a.G, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.M, a.M.T, atol=1e-14)
        # forward: joint acceleration from the arm model equals the one the floating model uses when
        # the body acceleration is the same
        ddq = rng.normal(size=3)
        tau = a.M @ ddq + a.C @ s.dq + a.G
        # Newton-Euler joint torques through the reaction: compare with the floating-base rows
        _check_joint_torque(model, s, ddq, domega, f_z, tau)


def _check_joint_torque(model, s, ddq, domega, f_z, tau):
    n = model.n
    vals = model._fn["floating_terms"](s.q, s.dq, s.omega, [f_z])
    M, bias = model._unpack(vals, (3 + n, 3 + n), (3 + n,))
    rows = M @ np.concatenate([domega, ddq]) + bias
    np.testing.assert_allclose(rows[3:], tau, rtol=0, atol=1e-12 * (1 + np.abs(tau).max()))


@pytest.mark.parametrize("coupling", ["paper", "exact"])
def test_lpv_step_equals_euler_step(coupling, paper_cfg):
    """One LPV step (24)/(41) equals one explicit Euler step of (12b)/(39) at the same state."""
    uam = paper_cfg.uam
    model = UAMModel(uam, coupling)
    rng = np.random.default_rng(5)
    dt = 0.025
    for _ in range(50):
        s = _random_state(rng, 3)
        ddq, domega, f_z = rng.normal(size=3), rng.normal(size=3), rng.uniform(10, 90)
        tau = rng.normal(size=3)
        r = model.reaction(s, ddq, domega, f_z)
        lpv = attitude_lpv(s.omega, r, uam.uav.inertia, model.uav_M_c, model.uav_M_s, dt)
        euler = s.omega + dt * model.rotational_acceleration(s, tau, r)
        np.testing.assert_allclose(lpv.A @ s.omega + lpv.B @ (tau + lpv.tau_bar), euler, rtol=0, atol=1e-12)

        a = model.arm_terms(s, domega, f_z)
        tau_arm = rng.normal(size=3)
        alpha = np.linalg.solve(a.M, tau_arm - a.C @ s.dq - a.G)
        x = np.concatenate([s.q, s.dq])
        arm = arm_lpv(a, dt)
        expect = np.concatenate([s.q + dt * s.dq, s.dq + dt * alpha])
        np.testing.assert_allclose(arm.A @ x + arm.B @ (tau_arm - arm.T), expect, rtol=0, atol=1e-12)


def test_rotational_model_matches_floating_dynamics(paper_cfg):
    """(12b) with the exact decomposition, fed the true ddq, reproduces the exact body acceleration."""
    model = UAMModel(paper_cfg.uam, "exact")
    rng = np.random.default_rng(6)
    for _ in range(30):
        s, u = _random_state(rng, 3), _random_inputs(rng, 3)
        a = model.forward_dynamics(s, u)
        r = model.reaction(s, a.ddq, a.domega, u.f_z)
        np.testing.assert_allclose(model.rotational_acceleration(s, u.tau, r), a.domega, atol=1e-10)
        np.testing.assert_allclose(model.translational_acceleration(s, u.f_z, r), a.acc, atol=1e-10)


def test_paper_and_exact_agree_in_hover(paper_cfg):
    uam = paper_cfg.uam
    s = State.hover(3).replace(q=np.array([0.3, -0.5, 0.2]))
    # arm at rest, omega = 0: with the gravity torque compensated the system is in equilibrium
    exact, paper = UAMModel(uam, "exact"), UAMModel(uam, "paper")
    f_z = uam.m_total * uam.gravity
    G = exact.arm_terms(s, np.zeros(3), f_z).G
    _, tau_rea = exact.reaction_wrench(s, np.zeros(3), np.zeros(3), f_z)
    u = Inputs(f_z=f_z, tau=-tau_rea, tau_arm=G)
    a, b = exact.forward_dynamics(s, u), paper.forward_dynamics(s, u)
    for x, y in zip([a.acc, a.domega, a.ddq], [b.acc, b.domega, b.ddq]):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([a.acc, a.domega, a.ddq]), 0.0, atol=1e-12)


def test_paper_coupling_gap_away_from_hover(paper_cfg):
    """Records how far the paper's approximation is from the exact model (numbers in docs/model.md).

    The gap must be non-zero away from hover (the approximation is real), and bounded by the size of
    the arm's inertial forces it leaves out: |f_rest| / m_total in acceleration terms.
    """
    uam = paper_cfg.uam
    exact, paper = UAMModel(uam, "exact"), UAMModel(uam, "paper")
    rng = np.random.default_rng(7)
    gaps = []
    for _ in range(200):
        s, u = _random_state(rng, 3, scale=0.5), _random_inputs(rng, 3)
        a, b = exact.forward_dynamics(s, u), paper.forward_dynamics(s, u)
        gaps.append(
            [np.abs(a.acc - b.acc).max(), np.abs(a.domega - b.domega).max(), np.abs(a.ddq - b.ddq).max()]
        )
    gaps = np.array(gaps)
    assert gaps.max() > 1e-3
    med = np.median(gaps, axis=0)
    assert np.all(med < [5.0, 50.0, 500.0]), med
