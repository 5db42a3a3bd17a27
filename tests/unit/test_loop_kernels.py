"""The tube loops' compiled path (one C call before the QP solve, one after) against their NumPy reference.

The reference is the stage-by-stage Python of the same loops, built with ``AEROMANIP_NATIVE=0`` (the tube
kernel and the LPV evaluations in NumPy; the model's generated functions are the same compiled C in both).
The two sum in different orders, so they agree to round-off, not bit for bit:

* one step, on inputs recorded from a closed loop and fed to both: the QP each step hands to DAQP (H, f,
  the constraint matrix and every bound) within 1e-12 of the largest magnitude of its array (at least 1);
  what comes out of the two solves (command, plan, tube) within 1e-9 of it, the solve multiplying the
  data's round-off by the conditioning of H (measured: 6e-12 relative on the arm's first command);
* closed loops of 5 s, each path on its own: every recorded signal within 1e-6 and the same statuses, on
  paper-s1, paper-s2 and a second UAM (a quadrotor with a 2-link arm, tests/data/quad2.toml), whose
  tube designs are computed here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import tomllib

from aeromanip import load_config, native
from aeromanip.controllers.registry import make_controller
from aeromanip.controllers.tube.kernel import LOOP_LAG_SATURATED
from aeromanip.experiment import run
from conftest import assert_records_agree

DATA = Path(__file__).resolve().parents[1] / "data"
STEP_TOL = 1e-12
SOLVED_TOL = 1e-9


def _close(actual, desired, what: str, tol: float = SOLVED_TOL) -> None:
    """Equal within ``tol`` of the largest |entry| of ``desired`` (at least 1)."""
    desired = np.asarray(desired)
    scale = max(1.0, float(np.max(np.abs(desired)))) if desired.size else 1.0
    np.testing.assert_allclose(actual, desired, rtol=0, atol=tol * scale, err_msg=what)


CLOSED_LOOP_TOL = 1e-6

pytestmark = pytest.mark.skipif(not native.native_enabled(), reason="no working C compiler")


def _quad2():
    return load_config("paper", overrides=tomllib.loads((DATA / "quad2.toml").read_text()))


def _pair(monkeypatch, name: str, cfg):
    """The compiled cascade and its NumPy reference."""
    compiled = make_controller(name, cfg)
    with monkeypatch.context() as m:
        m.setenv("AEROMANIP_NATIVE", "0")
        reference = make_controller(name, cfg)
    return compiled, reference


def test_paths_are_the_ones_named(monkeypatch):
    """The compiled cascade's tube loops take the one-call path; the reference does not."""
    compiled, reference = _pair(monkeypatch, "lpv-mpc", load_config("paper"))
    assert compiled.attitude.compiled and compiled.arm.compiled
    assert compiled.attitude.mpc.fused and compiled.arm.mpc.fused
    assert not (reference.attitude.compiled or reference.arm.compiled)
    assert not (reference.attitude.mpc.fused or reference.arm.mpc.fused)


def _record_inputs(cascade, cfg, duration: float):
    """(loop, args) of every attitude and arm call of a closed loop, the acceleration sources' values
    folded into the signals (the loops under test have none)."""
    calls = []
    att, arm = cascade.attitude, cascade.arm
    att_call, arm_call = att, arm

    def copy(sig):
        return dataclasses.replace(sig, domega=sig.domega.copy(), ddq=sig.ddq.copy())

    def record_att(t, state, target, sig):
        calls.append(("attitude", (t, state, target, dataclasses.replace(copy(sig), ddq=att.ddq_source()))))
        return att_call(t, state, target, sig)

    def record_arm(t, state, ref, sig):
        calls.append(("arm", (t, state, ref, dataclasses.replace(copy(sig), domega=arm.domega_source()))))
        return arm_call(t, state, ref, sig)

    cascade.attitude, cascade.arm = _Calls(att, record_att), _Calls(arm, record_arm)
    run("paper-s2", cascade, cfg, duration=duration)
    return calls


class _Calls:
    """A loop whose call is recorded; every other attribute is the loop's."""

    def __init__(self, loop, call):
        self.__dict__.update(_loop=loop, _call=call)

    def __call__(self, *args):
        return self._call(*args)

    def __getattr__(self, name):
        return getattr(self._loop, name)

    def __setattr__(self, name, value):
        setattr(self._loop, name, value)


def test_one_step_equals_the_reference_on_recorded_inputs(monkeypatch):
    """1.5 s of paper-s2 (the joints and the body move; tube, terminal and clamped steps occur): each
    recorded call of the attitude and the arm loop, fed in order to a fresh compiled and a fresh
    reference loop, gives the same QP data (1e-12), command, plan, tube and offset (1e-9) and status."""
    cfg = load_config("paper")
    calls = _record_inputs(make_controller("lpv-mpc", cfg), cfg, 1.5)
    compiled, reference = _pair(monkeypatch, "lpv-mpc", cfg)
    loops = {name: (getattr(compiled, name), getattr(reference, name)) for name in ("attitude", "arm")}
    for a, b in loops.values():
        a.reset(), b.reset()
        for loop in (a, b):
            loop.ddq_source = loop.domega_source = None
    statuses = set()
    for name, args in calls:
        a, b = loops[name]
        (ua, ia), (ub, ib) = a(*args), b(*args)
        assert ia.status == ib.status, (name, args[0])
        qa, qb = a.mpc.qp, b.mpc.qp
        for what, x, y in (("H", qa.H, qb.H), ("f", qa.f, qb.f), ("A", qa.A, qb.A)):
            _close(x, y, f"{name} QP {what} at {args[0]}", STEP_TOL)
        for x, y in zip(qa.bounds, qb.bounds, strict=True):
            _close(x, y, f"{name} QP bounds at {args[0]}", STEP_TOL)
        statuses.add((name, ia.status))
        _close(ua, ub, f"{name} command at {args[0]}")
        sa, sb = ia.details["tube"], ib.details["tube"]
        for field in ("nominal_x", "nominal_u", "tube_lo", "tube_hi"):
            _close(getattr(sa, field), getattr(sb, field), f"{name} {field} at {args[0]}")
        assert ia.details["rate_exceeded"] == ib.details["rate_exceeded"]
        na, nb = ia.details["tube_now"], ib.details["tube_now"]
        assert (na is None) == (nb is None) and (na is None or na.inside == nb.inside)
        if na is not None:  # the compiled call's row against tube_sample on the NumPy path's plan
            _close(na.row, nb.row, f"{name} tube sample at {args[0]}")
        if "input_offset" in ia.details:
            _close(ia.details["input_offset"], ib.details["input_offset"], f"offset at {args[0]}")
    # Counters the loops keep agree too.
    for a, b in loops.values():
        assert (a.monitor.steps, a.monitor.exceeded) == (b.monitor.steps, b.monitor.exceeded)
        assert a.mpc.fallbacks == b.mpc.fallbacks and a.mpc.terminal_solves == b.mpc.terminal_solves
        assert (a.mpc.terminal_rounds, a.mpc.terminal_full) == (b.mpc.terminal_rounds, b.mpc.terminal_full)
        assert a.mpc.w_assumption_exceeded == b.mpc.w_assumption_exceeded
    assert len(calls) == 2 * 60, len(calls)  # 1.5 s at 40 Hz, both loops
    # The paths the comparison went through: terminal rows imposed, dropped ('no_terminal') and clamped
    # tubes (measured: 40 of 60 attitude steps imposed the terminal rows).
    assert {("attitude", "no_terminal"), ("attitude", "tube_clamped"), ("arm", "tube_clamped")} <= statuses
    assert loops["attitude"][0].mpc.terminal_solves > 10


def test_lag_step_in_the_call_equals_the_reference_allocation():
    """The attitude call's lag step on 200 random commands (thrust 0.3-1.7 x hover, torques up to 6 N·m
    about x and y, 1 N·m about z; about half of them beyond a thrust limit): the lag model's torque equals
    the reference's ``_lag_step`` through ``Allocator.allocate`` within 1e-12 N·m, and the call reports the
    saturating branch exactly where the reference's allocation saturated (none of these commands lies
    within 1e-6 N of a limit, where the two may decide differently)."""
    cfg = load_config("paper")
    attitude = make_controller("lpv-mpc", cfg).attitude
    nat, allocator = attitude._native, attitude._allocator
    assert nat.lag_mode
    rng = np.random.default_rng(7)
    hover = attitude._f_z_hover
    z3, zl = np.zeros(3), np.zeros(attitude.model.n)
    saturated = 0
    for _ in range(200):
        f_z = hover * rng.uniform(0.3, 1.7)
        tau = rng.uniform(-1.0, 1.0, 3) * np.array([6.0, 6.0, 1.0])
        thrusts = allocator.P @ np.concatenate([[f_z], tau])
        if np.min(np.abs(np.concatenate([thrusts - allocator.t_min, thrusts - allocator.t_max]))) < 1e-6:
            continue
        attitude._tau, attitude._f_z, attitude._tau_act = tau.copy(), f_z, np.zeros(3)
        attitude._lag_step()
        expected = attitude._tau_act.copy()
        nat.tau_act[:] = 0.0
        nat.tau_cmd[:] = tau
        flags = nat(zl, zl, zl, z3, hover, z3, f_z)
        np.testing.assert_allclose(nat.tau_act, expected, rtol=0, atol=1e-12)
        report = allocator.allocate(f_z, tau)[1]
        assert bool(flags & LOOP_LAG_SATURATED) == report.saturated
        saturated += report.saturated
    assert 50 <= saturated <= 150, saturated


@pytest.mark.parametrize(
    ("config", "scenario"),
    [("paper", "paper-s1"), ("paper", "paper-s2"), ("quad2", str(DATA / "hover2.toml"))],
)
def test_closed_loop_records_equal_the_reference(monkeypatch, config, scenario):
    """5 s closed loops of each path: every signal within 1e-6, every status the same."""
    cfg = _quad2() if config == "quad2" else load_config(config)
    compiled, reference = _pair(monkeypatch, "lpv-mpc", cfg)
    assert compiled.attitude.compiled and compiled.arm.compiled
    a = run(scenario, compiled, cfg, duration=5.0)
    if scenario == "paper-s2":  # the lag step's saturating allocation ran in the call
        assert compiled.attitude.lag_saturations > 0
    b = run(scenario, reference, cfg, duration=5.0)
    assert a.status == b.status == "COMPLETE"
    assert assert_records_agree(a, b, CLOSED_LOOP_TOL) > 30
    assert set(np.asarray(a.signals["status.attitude"]).tolist()) >= {"ok"}


def test_another_daqp_release_runs_the_reference_path(monkeypatch):
    """The compiled loops call the C API of one daqp release: with another one installed they take the
    reference path (C stages, DAQP through its binding), with one RuntimeWarning naming the fix."""
    from aeromanip.controllers import qp

    monkeypatch.setattr(qp, "_daqp_version", lambda: "0.10.2")
    monkeypatch.setattr(qp, "_warned_daqp", [])
    with pytest.warns(RuntimeWarning, match=r"pip install daqp==0\.11\.0"):
        cascade = make_controller("lpv-mpc", load_config("paper"))
    assert cascade.attitude.code_path == cascade.arm.code_path == "stages-c"
    assert not cascade.outer.lmpc.compiled and cascade.outer.code_path == "numpy"


def test_settle_step_in_the_arm_call_equals_the_cascades_own(monkeypatch):
    """Both loops compiled: the settle step run inside the arm's call gives the records of the cascade
    running it after the call, bit for bit (the same C arithmetic on the same numbers, the plan's q̈ a
    subtraction and a division in either), on paper-s2 (whose attitude steps that impose the terminal rows
    leave their periods to the cascade's own settle step); and it does run in the call in most periods."""
    from aeromanip.controllers.arm.loop import ArmTubeMPC

    cfg = load_config("paper")
    in_call = make_controller("lpv-mpc", cfg)
    with monkeypatch.context() as m:
        m.setattr(ArmTubeMPC, "settle_in_call", lambda self, attitude: False)
        after = make_controller("lpv-mpc", cfg)
    taken = []
    take = in_call.attitude.take_settled
    monkeypatch.setattr(in_call.attitude, "take_settled", lambda: taken.append(1) or take())
    a = run("paper-s2", in_call, cfg, duration=5.0)
    b = run("paper-s2", after, cfg, duration=5.0)
    assert a.status == b.status == "COMPLETE"
    assert a.equal_signals(b, ignore=("time.",))
    assert 100 <= len(taken) < 200  # of the 200 periods (measured: 148; the other 52 impose the rows)
