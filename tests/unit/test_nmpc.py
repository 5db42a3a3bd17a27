"""The whole-body NMPC: settings, the hover equilibrium, actuator box, warm start and fallback, records."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

pytest.importorskip("crocoddyl")

from aeromanip import State, load_config  # noqa: E402
from aeromanip.controllers.actuators import rotor_lag  # noqa: E402
from aeromanip.controllers.contracts import Reference  # noqa: E402
from aeromanip.controllers.nmpc import NMPCParams, WholeBodyNMPC  # noqa: E402
from aeromanip.controllers.nmpc.model import hover_controls  # noqa: E402
from aeromanip.experiment import run  # noqa: E402
from aeromanip.metrics import compute_metrics  # noqa: E402
from aeromanip.params import ConfigError  # noqa: E402
from aeromanip.plant.allocation import allocation_matrix  # noqa: E402


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


def _hover_ref(n: int, pos=(0.0, 0.0, 1.0)) -> Reference:
    z3, zn = np.zeros(3), np.zeros(n)
    return Reference(pos=np.array(pos, float), vel=z3, acc=z3, yaw=0.0, q=zn, dq=zn, ddq=zn)


def test_params_defaults_scalars_and_errors():
    p = NMPCParams.from_dict({}, "controller.nmpc", 3)
    assert p.horizon == 20 and p.node_dt == 0.025 and p.iterations == 1 and p.integrator == "euler"
    q = NMPCParams.from_dict({"w_q": 7.0, "horizon": 10}, "controller.nmpc", 4)
    np.testing.assert_array_equal(q.w_q, [7.0] * 4)  # a scalar weight applies to every joint
    assert q.horizon == 10
    with pytest.raises(ConfigError, match=r"controller\.nmpc\.horizon: expected an integer >= 1"):
        NMPCParams.from_dict({"horizon": 0}, "controller.nmpc", 3)
    with pytest.raises(ConfigError, match=r"controller\.nmpc\.integrator"):
        NMPCParams.from_dict({"integrator": "rk2"}, "controller.nmpc", 3)
    with pytest.raises(ConfigError, match=r"controller\.nmpc\.banana"):
        NMPCParams.from_dict({"banana": 1}, "controller.nmpc", 3)


def test_config_carries_the_nmpc_table():
    cfg = load_config("paper", overrides={"controller": {"nmpc": {"horizon": 12}}})
    assert WholeBodyNMPC(cfg).params.horizon == 12
    bad = load_config("paper", overrides={"controller": {"nmpc": {"period": 0.03}}})
    with pytest.raises(ConfigError, match=r"controller\.nmpc\.period"):
        WholeBodyNMPC(bad)


def test_hover_is_the_fixed_point(cfg):
    # At rest on the reference, hover (the pseudo-inverse share of m_total g, zero joint torques) is optimal:
    # every cost term is zero there. Converged NMPC returns it; tolerance 1e-6 N (solver tolerance).
    n = cfg.uam.n_joints
    ctrl = WholeBodyNMPC(cfg, converged=True)
    s = State.hover(n, pos=np.array([0.0, 0.0, 1.0]))
    cmd, info = ctrl(0.0, s, _hover_ref(n))
    np.testing.assert_allclose(np.concatenate([cmd.thrusts, cmd.tau_arm]), hover_controls(cfg.uam), atol=1e-6)
    assert info.whole_body.status == "converged"
    A = allocation_matrix(cfg.uam.uav.rotors)
    np.testing.assert_allclose(info.wrench, A @ cmd.thrusts, rtol=0, atol=1e-12)
    assert info.wrench[0] == pytest.approx(cfg.uam.m_total * cfg.uam.gravity, abs=1e-5)


def test_commands_stay_in_the_actuator_box(cfg):
    # A reference 3 m away and a 1 rad joint step saturate the actuators: every command within the box.
    n = cfg.uam.n_joints
    rot, lim = cfg.uam.uav.rotors, cfg.uam.arm.torque_limits
    ctrl = WholeBodyNMPC(cfg, converged=True)
    s = State.hover(n, pos=np.array([0.0, 0.0, 1.0]))
    ref = _hover_ref(n, pos=(3.0, -3.0, 4.0))
    ref = Reference(**{**ref.__dict__, "q": np.full(n, 1.0)})
    saturated = False
    for k in range(5):
        cmd, _ = ctrl(k * ctrl.dt, s, ref)
        assert np.all(cmd.thrusts >= rot.thrust_min - 1e-9) and np.all(cmd.thrusts <= rot.thrust_max + 1e-9)
        assert np.all(np.abs(cmd.tau_arm) <= lim + 1e-9)
        saturated |= bool(np.isclose(cmd.thrusts, rot.thrust_max).any() or np.isclose(cmd.thrusts, 0).any())
    assert saturated  # the box was active, so the checks above could fail


def test_failure_falls_back_to_the_shifted_plan(cfg):
    n = cfg.uam.n_joints
    ctrl = WholeBodyNMPC(cfg)
    s = State.hover(n, pos=np.array([0.2, 0.0, 1.0]))
    ctrl(0.0, s, _hover_ref(n))
    plan = np.array(ctrl.solver.us)

    def broken(*args, **kwargs):
        raise RuntimeError("solver failure")

    ctrl.solver.solve = broken
    cmd, info = ctrl(ctrl.dt, s, _hover_ref(n))
    assert info.whole_body.status == "fallback_shifted" and info.whole_body.fallback
    # The shifted plan's next control, kept inside the first node's box (the means the lagged rotors reach).
    first = ctrl.problem.runningModels[0]
    np.testing.assert_array_equal(ctrl.planned, np.clip(plan[1], first.u_lb, first.u_ub))
    np.testing.assert_array_equal(cmd.tau_arm, plan[1][ctrl.n_rotors :])  # the torques act directly


def test_first_solve_after_reset_iterates_to_tolerance(cfg):
    # The first solve of nmpc (budget 1) starts from hover and iterates up to max_iterations; the next spends
    # one iteration.
    n = cfg.uam.n_joints
    ctrl = WholeBodyNMPC(cfg)
    s = State.hover(n, pos=np.array([0.3, -0.1, 0.9]))
    _, info = ctrl(0.0, s, _hover_ref(n))
    assert info.whole_body.details["iterations"] > 1
    _, info = ctrl(ctrl.dt, s, _hover_ref(n))
    # From the converged plan shifted, the one iteration either moves the plan or its line search keeps it.
    assert info.whole_body.details["iterations"] == 1 and info.whole_body.status in ("budget", "rejected")


def test_a_rejected_step_keeps_the_shifted_plan(cfg):
    # A solve whose line search accepts no step length leaves the warm start (the plan shifted by one
    # node) as the solution: status "rejected", not a fallback, and the plan's next control is applied.
    n = cfg.uam.n_joints
    ctrl = WholeBodyNMPC(cfg)
    s = State.hover(n, pos=np.array([0.2, 0.0, 1.0]))
    ctrl(0.0, s, _hover_ref(n))
    plan = np.array(ctrl.solver.us)

    class NoStep:  # the solver, except that its line search accepts nothing: the warm start stays
        def __init__(self, solver):
            self._solver = solver

        def solve(self, xs, us, *args):
            self._solver.setCandidate(xs, us, False)
            return False

        def __getattr__(self, name):
            return getattr(self._solver, name)

    ctrl.solver = NoStep(ctrl.solver)
    cmd, info = ctrl(ctrl.dt, s, _hover_ref(n))
    assert info.whole_body.status == "rejected" and not info.whole_body.fallback
    first = ctrl.problem.runningModels[0]  # the plan's next control, inside the first node's box
    np.testing.assert_array_equal(ctrl.planned, np.clip(plan[1], first.u_lb, first.u_ub))
    np.testing.assert_array_equal(cmd.tau_arm, plan[1][ctrl.n_rotors :])


def test_reset_forgets_the_plan(cfg):
    # Same inputs after reset give the same command bit for bit (the warm start is the only state).
    n = cfg.uam.n_joints
    ctrl = WholeBodyNMPC(cfg)
    s = State.hover(n, pos=np.array([0.3, -0.1, 0.9]))
    first = [ctrl(k * ctrl.dt, s, _hover_ref(n))[0].thrusts for k in range(3)]
    ctrl.reset()
    again = [ctrl(k * ctrl.dt, s, _hover_ref(n))[0].thrusts for k in range(3)]
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0], first[2])  # the warm start changes the later commands


def test_closed_loop_record_of_thrust_commands(cfg):
    rec = run("hover", "nmpc", cfg, duration=1.0, seed=0)
    assert rec.status.ok
    thr = rec["cmd.thrusts"][:-1]
    A = allocation_matrix(cfg.uam.uav.rotors)
    # cmd.f_z, cmd.tau: the wrench of the commanded thrusts (closed form A T), to round-off.
    np.testing.assert_allclose(rec["cmd.f_z"][:-1], thr @ A[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec["cmd.tau"][:-1], thr @ A[1:].T, rtol=0, atol=1e-9)
    assert np.isnan(rec["target.euler"]).all() and np.isnan(rec["cmd.u_star"]).all()
    m = compute_metrics(rec, cfg).to_json()
    # No attitude target: the roll and pitch diagnostics are null, not 0; yaw is a task metric (against ψ_r).
    assert m["iae"]["phi"] is None and m["iae"]["theta"] is None and m["iae"]["psi"] >= 0.0
    assert m["constraint_violations"]["tilt"] is None
    statuses = m["statuses"]["whole_body"]
    assert sum(statuses.values()) == 40 and set(statuses) <= {"budget", "converged", "rejected"}
    assert m["infeasible"] == 0
    assert m["iae"]["q1"] > 0.0


@pytest.mark.parametrize("scenario", ["paper-s1", "paper-s2", "hover"])
def test_horizon_reference_equals_the_scenario(scenario):
    # The vectorised horizon sampler against the scenario's own reference(t), across joint switches and the
    # start of the z ramp; to 1e-12 (round-off).
    from aeromanip.controllers.nmpc.controller import _scenario_horizon
    from aeromanip.scenarios import ScenarioReference, get_scenario

    ref = ScenarioReference(get_scenario(scenario), 3)
    times = np.arange(0.0, 12.0, 0.0125) + 1e-4  # off the switch instants: a square wave jumps there
    pos, vel, q = _scenario_horizon(ref, times)
    for k, tk in enumerate(times):
        r = ref(float(tk))
        np.testing.assert_allclose(pos[k], r.pos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(vel[k], r.vel, rtol=0, atol=1e-12)
        np.testing.assert_allclose(q[k], r.q, rtol=0, atol=1e-12)
    assert np.ptp(q[:, 0]) > 0.5  # the joint steps are inside the window


def _lag_response(
    acting: np.ndarray, command: np.ndarray, tc: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Mean over ``dt`` and end value of dT/dt = (command − T)/tc from ``acting``: scipy's ODE solver."""
    n = acting.size

    def f(_t, y):
        return np.concatenate([(command - y[:n]) / tc, y[:n]])  # the thrust and its integral

    sol = solve_ivp(f, (0.0, dt), np.concatenate([acting, np.zeros(n)]), rtol=1e-12, atol=1e-12)
    return sol.y[n:, -1] / dt, sol.y[:n, -1]


def test_lagged_commands_give_the_planned_mean_thrust(cfg):
    """With the rotor lag modelled, each held command gives, over its period, the plan's first thrusts as
    the mean of the exact first-order response (scipy ODE, 1e-9 N), from the acting thrust the controller
    tracks; that acting thrust is the response's end value (1e-9 N); the plan stays in the first node's box
    of reachable means (a set property, 1e-9 N)."""
    n = cfg.uam.n_joints
    rot = cfg.uam.uav.rotors
    ctrl = WholeBodyNMPC(cfg)
    lag = rotor_lag(cfg, ctrl.params.period)
    assert ctrl.lag == lag and lag is not None
    s = State.hover(n, pos=np.array([0.0, 0.0, 1.0]))
    ref = _hover_ref(n, pos=(0.3, 0.0, 1.4))  # a step: the thrusts move away from hover
    moved = 0.0
    for k in range(6):
        acting = ctrl._acting.copy()
        cmd, _ = ctrl(k * ctrl.dt, s, ref)
        mean, end = _lag_response(acting, cmd.thrusts, rot.time_constant, ctrl.params.period)
        lo = lag.c * acting + (1 - lag.c) * rot.thrust_min
        hi = lag.c * acting + (1 - lag.c) * rot.thrust_max
        planned = ctrl.planned[: ctrl.n_rotors]
        assert np.all(planned >= lo - 1e-9) and np.all(planned <= hi + 1e-9)
        np.testing.assert_allclose(mean, planned, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ctrl._acting, end, rtol=0, atol=1e-9)
        moved = max(moved, float(np.abs(cmd.thrusts - planned).max()))
    assert moved > 0.1  # the command differs from the plan (N): the lag was acting


def test_no_lag_commands_the_plan(cfg):
    """Without the lag model (controller.actuator_lag = false) the command is the plan's first thrusts."""
    n = cfg.uam.n_joints
    ctrl = WholeBodyNMPC(load_config("paper", overrides={"controller": {"actuator_lag": False}}))
    assert ctrl.lag is None
    cmd, _ = ctrl(0.0, State.hover(n, pos=np.array([0.0, 0.0, 1.0])), _hover_ref(n, pos=(0.3, 0.0, 1.4)))
    np.testing.assert_array_equal(cmd.thrusts, ctrl.planned[: ctrl.n_rotors])


def test_modelling_the_lag_halves_the_height_error(cfg):
    """On the plant's lagged rotors, all 40 s of paper-s1: the lag model at least halves nmpc's z IAE
    (measured 0.0301 against 0.0687 m·s; the factor 0.5 is the claim, not a tolerance on the numbers)."""
    no_lag = load_config("paper", overrides={"controller": {"actuator_lag": False}})
    iae = [compute_metrics(run("paper-s1", "nmpc", c), c).iae["z"] for c in (cfg, no_lag)]
    assert iae[0] <= 0.5 * iae[1]
