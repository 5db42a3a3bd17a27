"""Online tube LPV-MPC: QP cross-check (quadprog), tightened constraints, fallbacks, rate monitor.

The QPs are the ones :class:`~aeromanip.controllers.tube.TubeLPVMPC` builds for the ``paper`` attitude and
arm designs, at realistic non-hover states, along a few steps of the nominal LPV model (the first step
bounds W over the whole envelope, the later ones over the previous plan). quadprog (Goldfarb–Idnani, a
primal-dual active-set method) is an independent solver of the same condensed QP.
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.controllers.actuators import hover_torque_box
from aeromanip.controllers.arm import ArmParameters, ArmTubeMPC, arm_design, symplectic_parameters
from aeromanip.controllers.attitude import AttitudeParameters, AttitudeTubeMPC, attitude_design, attitude_lag
from aeromanip.controllers.contracts import AttitudeTarget, CouplingSignals, Reference
from aeromanip.controllers.monitors import OffsetMonitor, RateMonitor, TubeSample, tube_sample
from aeromanip.controllers.tube import TubeLPVMPC
from aeromanip.modelling import UAMModel
from aeromanip.types import State

quadprog = pytest.importorskip("quadprog")

#: Agreement of two QP solvers on the same problem.
QP_TOL = 1e-6
#: Constraint satisfaction of the returned nominal trajectory (DAQP runs with primal_tol 1e-10).
CONSTRAINT_TOL = 1e-9
STEPS = 4
LOOPS = ["attitude", "arm"]


# ----------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


@pytest.fixture(scope="module")
def model(cfg):
    return UAMModel(cfg.uam, "paper")


def _state(omega, q, dq) -> State:
    z = np.zeros(3)
    return State(
        pos=z,
        vel=z,
        euler=z,
        omega=np.asarray(omega, float),
        q=np.asarray(q, float),
        dq=np.asarray(dq, float),
    )


#: A non-hover arm configuration with the arm moving, and the UAV rotating.
STATE = _state([0.2, -0.3, 0.05], [0.4, -0.3, 0.5], [0.5, -0.4, 0.2])
#: The same far from the references (ω = 0; arm: q_r = (0.6, -0.4, 0.2)), so that input bounds are active.
STATE_FAR = _state([1.4, -1.3, 0.6], [-0.5, 0.5, -0.5], [2.5, -2.5, 2.5])


class _System:
    """One loop's tube MPC with the LPV model, input box and reference at a scheduling point."""

    def __init__(self, loop: str, cfg, model):
        uam, n = model.uam, model.n
        self.f_z = uam.m_total * uam.gravity
        self.loop, self.model = loop, model
        if loop == "attitude":
            c = cfg.controller.attitude
            self.design = attitude_design(cfg, model).tube
            self.u_max = hover_torque_box(uam.uav.rotors, self.f_z)
            self._params = AttitudeParameters(model)
            self.x_ref = np.zeros(3)
        else:
            c = cfg.controller.arm
            self.design = arm_design(cfg, model).tube
            self.u_max = np.asarray(uam.arm.torque_limits, float)
            self._params = ArmParameters(model, float(c.dt), False)
            self.x_ref = np.concatenate([[0.6, -0.4, 0.2], np.zeros(n)])
        self.N, self.n = c.horizon, model.n
        self.mpc = TubeLPVMPC(self.design, c.horizon, np.diag(c.Q), np.diag(c.R), np.asarray(c.state_max))

    def x_of(self, s: State) -> np.ndarray:
        return s.omega.copy() if self.loop == "attitude" else np.concatenate([s.q, s.dq])

    def with_x(self, s: State, x: np.ndarray) -> State:
        n = self.n
        return s.replace(omega=x) if self.loop == "attitude" else s.replace(q=x[:n], dq=x[n:])

    def model_at(self, s: State) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A, B (frozen over the horizon) and the actuator box (u_lo, u_hi) in the input coordinates."""
        zn, z3 = np.zeros(self.n), np.zeros(3)
        if self.loop == "attitude":
            theta = self._params.theta(s, zn, z3, self.f_z)
            offset = self.model.reaction(s, zn, z3, self.f_z).tau_bar  # u = τ + τ̄
        else:
            lpv = self._params.lpv(s, np.array([1.0, -2.0, 0.5]), 1.1 * self.f_z)
            theta, offset = symplectic_parameters(lpv.phi), -lpv.T  # u = τ − T
        A, B = self.design.matrices(theta)
        return A, B, offset - self.u_max, offset + self.u_max

    def step(self, x: np.ndarray, A, B, u_lo, u_hi):
        N = self.N
        return self.mpc(x, self.x_ref, np.tile(A, (N, 1, 1)), np.tile(B, (N, 1, 1)), u_lo, u_hi)


@pytest.fixture(params=LOOPS)
def system(request, cfg, model) -> _System:
    return _System(request.param, cfg, model)


def solve_with_quadprog(qp) -> tuple[np.ndarray, int]:
    """The QP held in a :class:`DenseQP` (its buffers: the last problem handed to DAQP), by quadprog.

    min ½ xᵀ H x + fᵀ x s.t. lb <= x <= ub, blower <= A x <= bupper; |b| >= 1e30 means no bound.
    Returns the solution and the number of active constraints.
    """
    rows, rhs = [], []
    for M, lo, hi in ((qp._A, qp.blower, qp.bupper), (np.eye(qp.n), qp.lb, qp.ub)):
        for i in range(M.shape[0]):
            if hi[i] < 1e30:
                rows.append(-M[i])
                rhs.append(-hi[i])
            if lo[i] > -1e30:
                rows.append(M[i])
                rhs.append(lo[i])
    H = 0.5 * (qp._H + qp._H.T)
    x, _, _, _, _, active = quadprog.solve_qp(H, -qp._f, np.array(rows).T, np.array(rhs), 0)
    return x, int(np.count_nonzero(active))


# --------------------------------------------------------------------------------------- 3. QP cross-check
def test_entry_map_reproduces_the_model(system):
    """The design's LPV structure at θ(ρ) gives the controllers' matrices (attitude_lpv / arm_lpv), 1e-12."""
    s = STATE
    zn, z3 = np.zeros(system.n), np.zeros(3)
    if system.loop == "attitude":
        from aeromanip.modelling.lpv import attitude_lpv

        r = system.model.reaction(s, zn, z3, system.f_z)
        ref = attitude_lpv(
            s.omega,
            r,
            system.model.uam.uav.inertia,
            system.model.uav_M_c,
            system.model.uav_M_s,
            system.design.entry_map.scale[0],
        )
        theta = system._params.theta(s, zn, z3, system.f_z)
    else:
        ref = system._params.lpv(s, z3, system.f_z)
        theta = symplectic_parameters(ref.phi)
    A, B = system.design.matrices(theta)
    np.testing.assert_allclose(A, ref.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(B, ref.B, rtol=0, atol=1e-12)


def test_qp_matches_quadprog_and_constraints_hold(system):
    """Along 4 steps on the LPV model: DAQP's plan equals quadprog's (1e-6) and satisfies its constraints.

    Constraints (1e-9): the QP's own rows and bounds (``DenseQP.constraint_violation`` on
    ``TubeLPVMPC.problem()``, the tightened problem with the terminal rows unless the step dropped them),
    and in state space: the returned x̃ follows the model from x with ũ (1e-9
    relative), and |x̃(i)| + hull(i) <= x_max for i = 1..N−1 (hull = tube_hi − x̃: the tightening of (36)
    is the support of R(i) along ±e_j, which is this hull), hull dropped on 'tube_clamped' steps.
    From STATE (ω = (0.2, −0.3, 0.05)) and from STATE_FAR; at least one step must have an
    active constraint, so that the comparison involves the constraints.
    """
    active_total, statuses, paths = 0, [], []
    for start in (STATE, STATE_FAR):
        system.mpc.reset()
        x = system.x_of(start)
        for _ in range(STEPS):
            A, B, u_lo, u_hi = system.model_at(system.with_x(start, x))
            imposed = system.mpc.terminal_solves
            st = system.step(x, A, B, u_lo, u_hi)
            statuses.append(st.status)
            paths.append(system.mpc.terminal_solves - imposed)
            active_total += _check_step(system, st, x, A, B, u_lo, u_hi)
            x = A @ x + B @ st.u
    assert active_total > 0, f"{system.loop}: no constraint active in {len(statuses)} steps ({statuses})"
    # Both ways of meeting the terminal rows are among these steps: the plan without them already meets
    # them (0: quadprog solved the problem with them), and they had to be imposed (1; the arm's last
    # step from STATE_FAR is then solved with them, the others from there are 'no_terminal').
    assert 0 in paths and 1 in paths, (system.loop, paths, statuses)


def _check_step(system: _System, st, x, A, B, u_lo, u_hi) -> int:
    """The checks of one step of test_qp_matches_quadprog_and_constraints_hold; returns the active count."""
    assert st.status in ("ok", "tube_clamped", "no_terminal"), st.status
    U = st.nominal_u.ravel()
    U_ref, n_active = solve_with_quadprog(system.mpc.problem())
    np.testing.assert_allclose(U, U_ref, rtol=0, atol=QP_TOL, err_msg=f"{system.loop}: DAQP vs quadprog")
    assert system.mpc.problem().constraint_violation(U) <= CONSTRAINT_TOL
    # State-space recomputation of the nominal trajectory and of the tightened state box.
    xs = [x]
    for u in st.nominal_u:
        xs.append(A @ xs[-1] + B @ u)
    np.testing.assert_allclose(st.nominal_x, np.array(xs), rtol=1e-9, atol=1e-12)
    hull = st.tube_hi - st.nominal_x
    np.testing.assert_allclose(st.nominal_x - st.tube_lo, hull, rtol=0, atol=1e-12)
    margin = np.zeros_like(hull) if st.clamped else hull
    excess = (np.abs(st.nominal_x) + margin - system.mpc.x_max)[1 : system.N]
    assert excess.max() <= CONSTRAINT_TOL, f"{system.loop}: tightened state box violated by {excess.max()}"
    assert np.all(st.u >= u_lo - CONSTRAINT_TOL) and np.all(st.u <= u_hi + CONSTRAINT_TOL)
    return n_active


def _imposing_steps(system: _System):
    """Steps from STATE_FAR along the LPV model; yields after each step whose plan without the terminal
    rows left X_f ⊖ R(N) (the rows were imposed), with that plan (the ``qp`` solution) and the step."""
    mpc = system.mpc
    mpc.reset()
    x = system.x_of(STATE_FAR)
    for _ in range(STEPS):
        A, B, u_lo, u_hi = system.model_at(system.with_x(STATE_FAR, x))
        imposed = mpc.terminal_solves
        st = system.step(x, A, B, u_lo, u_hi)
        if mpc.terminal_solves > imposed:
            yield mpc.qp.solution.copy(), st
        x = A @ x + B @ st.u


def test_cutting_planes_solve_the_problem_with_every_terminal_row(system):
    """Where the terminal rows are imposed (from STATE_FAR), the cutting planes end where DAQP ends with
    every row imposed at once (``problem()``'s ``qp_terminal``, solved cold): the same plan (1e-9) or both
    infeasible. The compiled rounds (``tube_cut.c``) and the NumPy rounds take the same number of rounds
    to plans within 1e-12 (the same solver, on sums in another order). These steps' tubes are clamped
    (X_f's own offsets); each is also solved as if tightened (X_f ⊖ R(N)'s, from the step's R(N))."""
    mpc = system.mpc
    outcomes = []
    for U0, _ in _imposing_steps(system):
        for tight in (mpc._terminal_tight, True):
            mpc._terminal_tight = tight
            ref, rounds, exhausted = mpc._cut_numpy(U0)
            assert not exhausted and rounds >= 1
            plan = ref.x.copy()
            full = mpc._terminal_problem()
            full.reset()
            whole = full.solve()
            assert whole.status.ok == ref.status.ok, (system.loop, whole.status, ref.status)
            if whole.status.ok:
                np.testing.assert_allclose(plan, whole.x, rtol=0, atol=1e-9)
            if mpc.fused:
                g = mpc._terminal_rhs.copy()
                res, rounds_c, exhausted_c = mpc._cut_compiled(U0)
                assert (rounds_c, exhausted_c, res.status.ok) == (rounds, exhausted, ref.status.ok)
                # The rows' right-hand sides, the tightened offsets included.
                np.testing.assert_allclose(mpc._terminal_cut._keep["g"], g, rtol=0, atol=1e-12)
                if res.status.ok:
                    np.testing.assert_allclose(res.x, plan, rtol=0, atol=1e-12)
            outcomes.append((tight, ref.status.ok))
    # Measured: the attitude's steps are infeasible with the rows either way; the arm's last one is
    # feasible with X_f's own offsets, not with the tightened ones.
    assert (True, False) in outcomes, outcomes
    if system.loop == "arm":
        assert (False, True) in outcomes, outcomes


@pytest.mark.parametrize("compiled", [True, False])
def test_cutting_planes_that_run_out_impose_every_row(system, cfg, model, monkeypatch, compiled):
    """With room for one round only, the arm's rounds run out (its first imposing step from STATE_FAR
    needs more than one) and the whole set is imposed: the same steps as with the default room (1e-9),
    on the compiled path and on the NumPy one."""
    import aeromanip.controllers.tube.mpc as tube_mpc

    default = [st for _, st in _imposing_steps(system)]
    monkeypatch.setattr(tube_mpc, "TERMINAL_CUT_ROUNDS", 1)
    if not compiled:
        monkeypatch.setenv("AEROMANIP_NATIVE", "0")
    narrow = _System(system.loop, cfg, model)
    assert narrow.mpc.fused == (compiled and system.mpc.fused)
    one_round = [st for _, st in _imposing_steps(narrow)]
    assert len(one_round) == len(default)
    for a, b in zip(default, one_round, strict=True):
        assert a.status == b.status
        np.testing.assert_allclose(a.nominal_u, b.nominal_u, rtol=0, atol=1e-9)
    if system.loop == "arm":
        assert narrow.mpc.terminal_full >= 1 and system.mpc.terminal_full == 0


# --------------------------------------------------------------------------------------------- 4. fallbacks
def _far(system: _System) -> np.ndarray:
    """A state far outside the state box (4x its half-widths): no input reaches the box in one step."""
    return 4.0 * system.mpc.x_max * np.where(np.arange(system.mpc.n) % 2, -1.0, 1.0)


def test_first_step_infeasible_falls_back_to_lqr(system):
    """Infeasible first step: 'fallback_lqr', a finite input within the actuator box, counted once."""
    A, B, u_lo, u_hi = system.model_at(STATE)
    st = system.step(_far(system), A, B, u_lo, u_hi)
    assert st.status == "fallback_lqr"
    assert np.all(np.isfinite(st.u)) and np.all(st.u >= u_lo) and np.all(st.u <= u_hi)
    assert system.mpc.fallbacks["fallback_lqr"] == 1 and system.mpc.fallbacks["fallback_shifted"] == 0


def test_fallback_after_good_step_shifts_then_lqr(system):
    """After a solved step, infeasible steps use the shifted plan N times in a row, then LQR; counted."""
    A, B, u_lo, u_hi = system.model_at(STATE)
    good = system.step(system.x_of(STATE), A, B, u_lo, u_hi)
    assert not good.status.startswith("fallback")
    far = _far(system)
    N = system.N
    statuses = [system.step(far, A, B, u_lo, u_hi) for _ in range(N + 2)]
    assert [s.status for s in statuses] == ["fallback_shifted"] * N + ["fallback_lqr"] * 2
    first = statuses[0]
    # The shifted plan: ũ(1|k−1) plus K (x − x̃(1|k−1)), clipped to the actuator box.
    expected = np.clip(good.nominal_u[1] + system.mpc.K @ (far - good.nominal_x[1]), u_lo, u_hi)
    np.testing.assert_allclose(first.u, expected, rtol=0, atol=1e-12)
    for s in statuses:
        assert np.all(np.isfinite(s.u)) and np.all(s.u >= u_lo) and np.all(s.u <= u_hi)
    assert system.mpc.fallbacks["fallback_shifted"] == N and system.mpc.fallbacks["fallback_lqr"] == 2
    # A feasible state afterwards solves again.
    again = system.step(system.x_of(STATE), A, B, u_lo, u_hi)
    assert not again.status.startswith("fallback")


def test_impossible_input_bounds_never_raise(system):
    """u_lo > u_hi (an empty actuator box): a finite input and a fallback status, not an exception."""
    A, B, u_lo, u_hi = system.model_at(STATE)
    st = system.step(system.x_of(STATE), A, B, u_hi, u_lo)
    assert st.status == "fallback_lqr" and st.tightened_empty
    assert np.all(np.isfinite(st.u))
    assert sum(system.mpc.fallbacks[k] for k in ("fallback_shifted", "fallback_lqr")) == 1


def test_loops_report_fallback_in_loop_info(cfg, model):
    """The cascade loops (AttitudeTubeMPC, ArmTubeMPC) pass a fallback on: finite command, info.fallback."""
    uam, n = model.uam, model.n
    f_z = uam.m_total * uam.gravity
    z3, zn = np.zeros(3), np.zeros(n)
    sig = CouplingSignals(f_z=f_z, domega=z3, ddq=zn, ddq_ref=zn)
    att = AttitudeTubeMPC(cfg, model, attitude_design(cfg, model, lag=attitude_lag(cfg)))
    far_att = STATE.replace(omega=np.array([12.0, -12.0, 12.0]))
    tau, info = att(0.0, far_att, AttitudeTarget(euler=z3, omega=z3, domega=z3), sig)
    assert info.fallback and info.status == "fallback_lqr" and np.all(np.isfinite(tau))
    arm = ArmTubeMPC(cfg, model, arm_design(cfg, model))
    x_max = arm.mpc.x_max
    far_arm = STATE.replace(q=4.0 * x_max[:n], dq=-4.0 * x_max[n:])
    ref = Reference(pos=z3, vel=z3, acc=z3, yaw=0.0, q=zn, dq=zn, ddq=zn)
    tau_arm, info = arm(0.0, far_arm, ref, sig)
    assert info.fallback and info.status == "fallback_lqr" and np.all(np.isfinite(tau_arm))
    assert np.all(np.abs(tau_arm) <= uam.arm.torque_limits)


# ------------------------------------------------------------------------------------------ 5. rate monitor
def test_rate_monitor_counts_exactly():
    """Synthetic θ sequence with bound (0.25, 0.5): exceedances counted exactly (|Δθ| > bound, strict).

    Values are dyadic, so the differences are exact and the equality cases (|Δθ| = bound) are real ties.
    """
    mon = RateMonitor(np.array([0.25, 0.5]))
    seq = np.array(
        [
            [0.0, 0.0],  # first sample: nothing to compare
            [0.25, 0.5],  # both at the bound: not exceeded
            [0.5, 0.0],  # Δ = (0.25, -0.5): at the bound
            [0.875, 0.0],  # Δθ_1 = 0.375 > 0.25: exceeded
            [0.875, 0.625],  # Δθ_2 = 0.625 > 0.5: exceeded
            [0.75, 0.5],  # within
            [0.0, 1.25],  # both exceed: one step counted once
            [0.0, 1.25],  # no change
        ]
    )
    flags = [mon(th) for th in seq]
    assert flags == [False, False, False, True, True, False, True, False]
    assert mon.exceeded == 3 and mon.steps == len(seq) - 1
    mon.reset()
    assert mon.exceeded == 0 and mon.steps == 0 and mon(seq[3]) is False


# ------------------------------------------------------------------------- 5. rows on the first input
def test_input_rows_bind_and_match_quadprog(cfg, model):
    """``input_rows`` (the allocation's rotor-thrust rows) on ũ(0): DAQP equals quadprog (1e-6) and the
    rows hold (1e-9), with at least one of them active; from STATE_FAR at 1.5 x the hover thrust, where
    the rotors' headroom, not the torque box, limits the first torque."""
    from aeromanip.plant.allocation import Allocator

    system = _System("attitude", cfg, model)
    al = Allocator(model.uam.uav.rotors)
    E = al.P[:, 1:]
    c = cfg.controller.attitude
    mpc = TubeLPVMPC(
        system.design, c.horizon, np.diag(c.Q), np.diag(c.R), np.asarray(c.state_max), input_rows=E
    )
    A, B, u_lo, u_hi = system.model_at(STATE_FAR)
    offset = 0.5 * (u_lo + u_hi)  # u = τ + τ̄: the box is centred on τ̄
    share = 1.5 * system.f_z * al.P[:, 0]
    lo, hi = al.t_min - share + E @ offset, al.t_max - share + E @ offset
    N = system.N
    st = mpc(
        system.x_of(STATE_FAR), system.x_ref, np.tile(A, (N, 1, 1)), np.tile(B, (N, 1, 1)), u_lo, u_hi, lo, hi
    )
    assert st.status in ("ok", "tube_clamped", "no_terminal"), st.status
    U_ref, _ = solve_with_quadprog(mpc.problem())
    np.testing.assert_allclose(st.nominal_u.ravel(), U_ref, rtol=0, atol=QP_TOL)
    rows = E @ st.u
    assert np.all(rows >= lo - CONSTRAINT_TOL) and np.all(rows <= hi + CONSTRAINT_TOL)
    assert np.min(np.minimum(rows - lo, hi - rows)) <= 1e-9, "no allocation row is active"
    # Without the rows the same step leaves the set the allocation gives exactly.
    free = system.step(system.x_of(STATE_FAR), A, B, u_lo, u_hi)
    assert np.any(E @ free.u > hi + 1e-3) or np.any(E @ free.u < lo - 1e-3)


def test_exact_allocation_keeps_the_applied_torque_allocatable(model):
    """``controller.exact_allocation``: the torque the attitude loop applies after the settle step is one
    the allocator reproduces exactly (wrench error <= 1e-9 N·m), from a state that saturates the rotors
    without it (yaw error > 0.01 N·m)."""
    from aeromanip.plant.allocation import Allocator

    n, f_z = model.n, 1.5 * model.uam.m_total * model.uam.gravity
    sig = CouplingSignals(f_z=f_z, domega=np.zeros(3), ddq=np.zeros(n), ddq_ref=np.zeros(n))
    target = AttitudeTarget(euler=np.zeros(3), omega=np.zeros(3), domega=np.zeros(3))
    al = Allocator(model.uam.uav.rotors)
    errors = {}
    for flag in (False, True):
        cfg = load_config("paper", overrides={"controller": {"exact_allocation": flag}})
        att = AttitudeTubeMPC(cfg, model, attitude_design(cfg, model, lag=attitude_lag(cfg)))
        att(0.0, STATE_FAR, target, sig)
        tau = att.settle(STATE_FAR, sig, np.array([5.0, -5.0, 5.0]))
        errors[flag] = np.abs(al.allocate(f_z, tau)[1].wrench_error[1:]).max()
    assert errors[False] > 0.01 and errors[True] <= 1e-9, errors


def test_offset_monitor_counts_exactly():
    """Closed form: velocities 0, 1, 3, 3.5 rad/s at dt = 0.5 s give mean accelerations 2, 4, 1 rad/s²;
    against assumed 2.5, 2.0 (re-assumed after 3.0), 0.0 with bound 1.5: errors 0.5, 2.0, 1.0, so only the
    second period counts. A period with nothing assumed is not checked."""
    mon = OffsetMonitor(1.5, 0.5)
    flags = []
    for velocity, assumed in ((0.0, [2.5]), (1.0, [3.0, 2.0]), (3.0, [0.0]), (3.5, []), (4.0, [9.0])):
        flags.append(mon(np.array([velocity])))
        for a in assumed:
            mon.assume(np.array([a]))
    assert flags == [False, False, True, False, False]
    assert mon.exceeded == 1 and mon.steps == 3
    mon.reset()
    assert mon.exceeded == 0 and mon(np.array([1.0])) is False


def test_tube_sample_row_and_parts():
    # Exact: the row is [nominal, lo, hi, inside] and the parts are its views; tube_sample's bounds are the
    # previous plan's row 1 (its first n states), inside within 1e-9 of them and not beyond.
    class Plan:
        nominal_x = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
        tube_lo = nominal_x - 0.5
        tube_hi = nominal_x + 0.5

    s = tube_sample(Plan, np.array([1.5 + 1e-10, 2.0]))
    np.testing.assert_array_equal(s.row, [1.0, 2.0, 0.5, 1.5, 1.5, 2.5, 1.0])
    np.testing.assert_array_equal(s.nominal, [1.0, 2.0])
    np.testing.assert_array_equal(s.lo, [0.5, 1.5])
    np.testing.assert_array_equal(s.hi, [1.5, 2.5])
    assert s.inside and not s.row.flags.writeable
    assert not tube_sample(Plan, np.array([1.5 + 1e-8, 2.0])).inside
    assert tube_sample(None, np.zeros(2)) is None
    assert not TubeSample.of(np.zeros(1), -np.ones(1), np.ones(1), False).inside
