"""The whole-body NMPC's joint-rate bound on its held command (controllers/nmpc/rate_limit.py)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("crocoddyl")

from aeromanip import State, load_config  # noqa: E402
from aeromanip.controllers.nmpc.model import WholeBodyModel, hover_controls, pin, state_to_x  # noqa: E402
from aeromanip.controllers.nmpc.rate_limit import JointRateLimit  # noqa: E402

HOLD = 0.025  # s, the NMPC's period


@pytest.fixture(scope="module")
def setup():
    cfg = load_config("paper")
    model = WholeBodyModel(cfg.uam)
    lim = np.asarray(cfg.uam.arm.torque_limits, dtype=float)
    bound = np.array([lk.dq_max for lk in cfg.uam.arm.links]) - 1.0
    return cfg, model, JointRateLimit(model, bound, lim, HOLD), bound, lim


def _x(cfg, dq) -> np.ndarray:
    n = cfg.uam.n_joints
    s = State.hover(n, pos=np.array([0.0, 0.0, 1.0]))
    s = State(
        pos=s.pos,
        vel=np.array([0.3, -0.2, 0.1]),
        euler=np.array([0.05, -0.04, 0.3]),
        omega=np.array([0.1, 0.2, -0.1]),
        q=np.array([0.2, -0.3, 0.4]),
        dq=np.asarray(dq, float),
    )
    return state_to_x(s)


def _predicted(model, x, u, substeps=5) -> np.ndarray:
    """Joint rates at the end of the hold: symplectic Euler over the model's accelerations, written here
    apart from the bound's own integration (Crocoddyl's Euler action model)."""
    nq, h = 7 + model.n_joints, HOLD / substeps
    q, v = x[:nq].copy(), x[nq:].copy()
    for _ in range(substeps):
        v = v + h * model.acceleration(np.concatenate([q, v]), u)
        q = pin.integrate(model.pin_model, q, v * h)
    return v[6:]


def test_inside_the_bound_the_plan_is_kept(setup):
    cfg, model, limit, bound, _ = setup
    x, u = _x(cfg, [0.5, -0.5, 0.2]), hover_controls(cfg.uam)
    assert np.all(np.abs(_predicted(model, x, u)) < bound)  # premise: the plan's rates stay inside
    out = limit(x, u)
    assert not out.active
    np.testing.assert_array_equal(out.tau_arm, u[6:])


def test_a_rate_leaving_the_bound_ends_the_hold_on_it(setup):
    # Joint 1 near its bound and pushed further: its rate at the end of the hold (integrated here, apart from
    # the bound's code) lands on the bound within the bound's stopping tolerance 1e-3 rad/s; joints 2 and 3
    # end near their planned rates (1e-2 rad/s: the Newton steps aim at them but stop on joint 1 alone).
    cfg, model, limit, bound, lim = setup
    x = _x(cfg, [bound[0] - 0.01, 0.5, -0.3])
    u = hover_controls(cfg.uam)
    u[6:] = [1.0, 0.0, 0.0]
    before = _predicted(model, x, u)
    assert before[0] > bound[0]  # premise: the plan leaves the bound
    out = limit(x, u)
    assert out.active and np.all(np.abs(out.tau_arm) < lim)  # premise of the exact landing: no torque clipped
    after = _predicted(model, x, np.concatenate([u[:6], out.tau_arm]))
    assert after[0] == pytest.approx(bound[0], abs=1e-3)
    np.testing.assert_allclose(after[1:], before[1:], rtol=0, atol=1e-2)


def test_torques_stay_within_their_limits(setup):
    # Rates far past the bound ask for more torque than the motors have: the torques are clipped to the
    # limits, and the predicted rates move towards the bound (each |rate| no larger than the plan's).
    cfg, model, limit, bound, lim = setup
    x = _x(cfg, [bound[0] + 4.0, -bound[1] - 4.0, 0.0])
    u = hover_controls(cfg.uam)
    u[6:] = [lim[0], -lim[1], 0.0]
    out = limit(x, u)
    assert out.active and np.all(np.abs(out.tau_arm) <= lim)
    before, after = _predicted(model, x, u), _predicted(model, x, np.concatenate([u[:6], out.tau_arm]))
    assert np.all(np.abs(after[:2]) < np.abs(before[:2]))


def test_random_plans_never_end_further_outside(setup):
    # Set property over 40 random states and plans (seed 3): the commanded torques are within the limits,
    # and their rates at the end of the hold (integrated here) are inside the bound to 1e-3 rad/s, or, where
    # the plan left it, exceed it by no more than the plan's rates did.
    cfg, model, limit, bound, lim = setup
    rng = np.random.default_rng(3)
    inside = 0
    for _ in range(40):
        x = _x(cfg, rng.uniform(-bound - 1.0, bound + 1.0))
        u = hover_controls(cfg.uam)
        u[6:] = rng.uniform(-lim, lim)
        out = limit(x, u)
        assert np.all(np.abs(out.tau_arm) <= lim)
        before = np.max(np.abs(_predicted(model, x, u)) - bound)
        after = np.max(np.abs(_predicted(model, x, np.concatenate([u[:6], out.tau_arm]))) - bound)
        assert after <= max(1e-3, before + 1e-9)
        inside += after <= 1e-3
    assert inside >= 28  # 31 of the 40 are brought inside: the bound did work here
