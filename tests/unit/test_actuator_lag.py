"""The rotor-lag state of the attitude LPV-MPC (``controller.actuator_lag``) and the settled torque.

Expected values come from independent computations: quadrature and ODE integration of the first-order
lag (scipy), and the algebra of the period's mean torque.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from aeromanip import load_config
from aeromanip.controllers.attitude import (
    ActuatorLag,
    AttitudeParameters,
    AttitudeTubeMPC,
    attitude_design,
    attitude_lag,
    lag_theta,
)
from aeromanip.controllers.contracts import AttitudeTarget, CouplingSignals
from aeromanip.modelling import UAMModel
from aeromanip.types import State

T_M, DT = 0.02, 0.025  # the paper config's rotor time constant and attitude period, s


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


@pytest.fixture(scope="module")
def model(cfg):
    m = UAMModel(cfg.uam, "paper")
    m.load()
    return m


def test_lag_coefficients_match_the_exact_response():
    """a = τ_a(dt), c = the period's mean of τ_a, for τ_a(0) = 1, τ_c = 0 (scipy quad of e^(−t/T)), 1e-12."""
    lag = ActuatorLag.of(T_M, DT)
    assert abs(lag.a - np.exp(-DT / T_M)) <= 1e-15
    mean, _ = quad(lambda t: np.exp(-t / T_M), 0.0, DT, epsabs=1e-14, epsrel=1e-14)
    assert abs(lag.c - mean / DT) <= 1e-12
    assert ActuatorLag.of(0.0, DT) is None


def test_no_lag_model_without_rotors():
    """The lag state is modelled for the rotor plant only: none in wrench mode or for a zero time constant."""
    assert attitude_lag(load_config("paper")) is not None
    assert attitude_lag(load_config("paper", overrides={"sim": {"mode": "wrench"}})) is None
    assert (
        attitude_lag(load_config("paper", overrides={"uam": {"uav": {"rotors": {"time_constant": 0.0}}}}))
        is None
    )
    assert attitude_lag(load_config("paper"), enabled=False) is None


def test_lagged_attitude_model_is_the_exact_one_step_response(cfg, model):
    """x⁺ = A x + B u of the lag design at hover (P1 = 0 there) equals the ODE ω̇ = P2 (τ_a + τ̄),
    τ̇_a = (τ_c − τ_a)/T integrated over dt by scipy (DOP853, rtol 1e-12), to 1e-9.

    State x = (ω, τ_a + τ̄), input u = τ_c + τ̄, τ̄ held (module docstring of the attitude controller).
    """
    lag = attitude_lag(cfg)
    assert lag is not None and abs(lag.c - ActuatorLag.of(T_M, DT).c) <= 1e-15
    design = attitude_design(cfg, model, lag=lag).tube
    n, f_hover = model.n, model.uam.m_total * model.uam.gravity
    s = State.hover(n)
    theta = AttitudeParameters(model).theta(s, np.zeros(n), np.zeros(3), f_hover)
    np.testing.assert_allclose(theta[:9], 0.0, atol=1e-12)  # P1 = 0 at rest: the ODE is exact
    A, B = design.matrices(lag_theta(theta))
    P2 = theta[9:].reshape(3, 3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        omega, tau_a, tau_c, tau_bar = (rng.uniform(-1, 1, 3) for _ in range(4))

        def rhs(_t, y, tau_c=tau_c, tau_bar=tau_bar):
            return np.concatenate([P2 @ (y[3:] + tau_bar), (tau_c - y[3:]) / T_M])

        sol = solve_ivp(
            rhs, (0.0, DT), np.concatenate([omega, tau_a]), method="DOP853", rtol=1e-12, atol=1e-14
        )
        exact = np.concatenate([sol.y[:3, -1], sol.y[3:, -1] + tau_bar])
        x = np.concatenate([omega, tau_a + tau_bar])
        np.testing.assert_allclose(A @ x + B @ (tau_c + tau_bar), exact, rtol=0, atol=1e-9)


def test_settled_torque_keeps_the_planned_mean_input(cfg, model):
    """settle(q̈_new) gives τ with c τ_a + (1 − c) τ + τ̄_new = c (τ_a + τ̄_old) + (1 − c) u(0), 1e-12.

    That is: the period's mean torque plus the (instantaneous) new τ̄ is what the QP planned with the old
    τ̄. Checked at the second step (τ_a ≠ 0), with a q̈ change small enough that nothing clips.
    """
    att = AttitudeTubeMPC(cfg, model, attitude_design(cfg, model, lag=attitude_lag(cfg)))
    n, f_hover = model.n, model.uam.m_total * model.uam.gravity
    s = State.hover(n).replace(q=np.array([0.3, -0.2, 0.1]), omega=np.array([0.05, -0.1, 0.02]))
    sig = CouplingSignals(f_z=f_hover, domega=np.zeros(3), ddq=np.zeros(n), ddq_ref=np.zeros(n))
    target = AttitudeTarget(euler=np.zeros(3), omega=np.array([0.0, 0.2, 0.0]), domega=np.zeros(3))
    att(0.0, s, target, sig)
    att(DT, s, target, sig)
    step, tau_a, old = att._prev_step, att._tau_act.copy(), att._offset.copy()
    ddq = np.array([0.5, -0.4, 0.3])
    tau = att.settle(s, sig, ddq)
    new = model.reaction(s, ddq, sig.domega, sig.f_z).tau_bar
    assert np.all(np.abs(tau) < att.tau_max), "the check needs an unclipped torque"
    c = att.lag.c
    np.testing.assert_allclose(
        c * tau_a + (1 - c) * tau + new, c * (tau_a + old) + (1 - c) * step.u, rtol=0, atol=1e-12
    )


def test_lag_runs_on_the_torque_the_allocation_gave_the_rotors(cfg, model):
    """The lag state integrates the allocated torque, not the commanded one, 1e-12.

    The allocated torque is recomputed independently as the allocation matrix times the thrusts the
    plant's allocator returns (its wrench, not its error report). A command of full roll and pitch with
    yaw saturates the rotors and the allocation gives up most of the yaw (the check asserts > 0.1 N·m).
    """
    from aeromanip.plant.allocation import Allocator, allocation_matrix

    att = AttitudeTubeMPC(cfg, model, attitude_design(cfg, model, lag=attitude_lag(cfg)))
    n, f_hover = model.n, model.uam.m_total * model.uam.gravity
    s = State.hover(n)
    sig = CouplingSignals(f_z=1.2 * f_hover, domega=np.zeros(3), ddq=np.zeros(n), ddq_ref=np.zeros(n))
    target = AttitudeTarget(euler=np.zeros(3), omega=np.zeros(3), domega=np.zeros(3))
    att(0.0, s, target, sig)  # the lag state holds the first command's torque afterwards
    tau_a = att._tau_act.copy()
    command = np.array(att.tau_max)  # what the rotors are asked for over the next period
    att._tau = command
    att(DT, s, target, sig)
    rotors = model.uam.uav.rotors
    thrusts, _ = Allocator(rotors).allocate(sig.f_z, command)
    given = (allocation_matrix(rotors) @ thrusts)[1:]
    assert abs(given[2] - command[2]) > 0.1, (given, command)
    a = att.lag.a
    np.testing.assert_allclose(att._tau_act, a * tau_a + (1 - a) * given, rtol=0, atol=1e-12)
