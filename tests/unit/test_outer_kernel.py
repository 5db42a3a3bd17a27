"""The outer loop's compiled period (``outer_step``) against its Python reference.

The reference is :class:`OuterLoop`'s Python (``compiled=False``): the horizon reference, the reaction-force
terms, the attitude reference (19)-(21) and the backward difference of ω_r in Python, the LMPC's step the
same compiled call on both sides, so one step agrees to round-off of the few operations done in a
different order (numpy's 3 x 3 product in ω_r = T(η)(...)):

* one step, on inputs recorded from a paper-s2 closed loop and on those inputs changed so that every
  branch of the compiled period runs (the three horizon sources, no thrust solution from (19) and from
  (20) on the first and on a later step, a yaw near ±π, a repeated and an irregular time, the softened QP
  and the clipped thrust, with and without the rate feedforward and the acceleration terms): every output
  within 1e-12 of the largest magnitude of its array (at least 1), the same statuses; against the NumPy
  LMPC (``AEROMANIP_NATIVE=0``) the QP data within 1e-12 and the command within 1e-9 (the solve
  multiplies the data's round-off by the conditioning of H);
* closed loops of 5 s with only the outer loop's path changed: every recorded signal within 1e-6 and the
  same statuses, on paper-s1, paper-s2 and the quadrotor with a 2-link arm (tests/data/quad2.toml).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import tomllib

from aeromanip import load_config, native
from aeromanip.controllers.attitude_reference import (
    AttitudeReference,
    NoThrustSolution,
    angles_from_force,
    reaction_force,
    thrust_from_force,
)
from aeromanip.controllers.cascade import code_path
from aeromanip.controllers.lmpc import TranslationalLMPC
from aeromanip.controllers.outer import ModelReactionForce, OuterLoop
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run
from aeromanip.modelling import UAMModel
from aeromanip.types import State
from conftest import assert_records_agree

DATA = Path(__file__).resolve().parents[1] / "data"
STEP_TOL = 1e-12
SOLVED_TOL = 1e-9
CLOSED_LOOP_TOL = 1e-6

pytestmark = pytest.mark.skipif(not native.native_enabled(), reason="no working C compiler")


def _close(actual, desired, what: str, tol: float = STEP_TOL) -> None:
    """Equal within ``tol`` of the largest |entry| of ``desired`` (at least 1)."""
    desired = np.asarray(desired, dtype=float)
    scale = max(1.0, float(np.max(np.abs(desired)))) if desired.size else 1.0
    np.testing.assert_allclose(actual, desired, rtol=0, atol=tol * scale, err_msg=what)


def _quad2():
    return load_config("paper", overrides=tomllib.loads((DATA / "quad2.toml").read_text()))


class _Preview:
    """A horizon preview that is not a ScenarioReference (the compiled step takes its ``translational``)."""

    def __init__(self, inner):
        self._inner = inner

    def translational(self, times):
        return self._inner.translational(times)


def _record(cfg, scenario: str, duration: float):
    """Every outer-loop call of a compiled lpv-mpc closed loop: (t, state, ref, domega, ddq, preview)."""
    cascade = make_controller("lpv-mpc", cfg)
    outer = cascade.outer
    calls = []

    class Recorder:
        dt = outer.dt

        def reset(self):
            outer.reset()

        def __call__(self, t, s, ref, *, domega=None, ddq=None, preview=None):
            calls.append((t, s, ref, domega.copy(), ddq.copy(), preview))
            return outer(t, s, ref, domega=domega, ddq=ddq, preview=preview)

    cascade.outer = Recorder()
    run(scenario, cascade, cfg, duration=duration)
    return calls


def _changed(state: State, **fields) -> State:
    values = {k: getattr(state, k) for k in ("pos", "vel", "euler", "omega", "q", "dq")}
    return State(**(values | {k: np.asarray(v, dtype=float) for k, v in fields.items()}))


def _failure_kind(u_star, M_f, f_bar, psi) -> str:
    """Which of (19) and (20) has no solution for these numbers (the reference functions), or "ok"."""
    try:
        f_z = thrust_from_force(u_star, M_f, f_bar)
    except NoThrustSolution:
        return "thrust"
    try:
        angles_from_force(u_star, psi, reaction_force(f_z, M_f, f_bar))
    except NoThrustSolution:
        return "angles"
    return "ok"


def _inputs(calls):
    """The recorded calls, then the same calls changed so that every branch runs (see the module doc)."""
    seq = []
    t_last = calls[-1][0]
    for i, (t, s, ref, domega, ddq, preview) in enumerate(calls):
        # The three horizon sources: the scenario's parameters, the Taylor expansion, another preview.
        pv = preview if i % 3 == 0 else (None if i % 3 == 1 else _Preview(preview))
        seq.append(("recorded", (t, s, ref, domega, ddq, pv)))
    t, s, ref, domega, ddq, preview = calls[-1]
    dt = 0.05
    k = 1
    # A yaw reference near ±π whose step wraps (the remainder of the rate and of the attitude error).
    for yaw in (3.1, -3.1, 3.05):
        seq.append(("yaw", (t_last + k * dt, s, dataclasses.replace(ref, yaw=yaw), domega, ddq, preview)))
        k += 1
    # The same time twice (the rate and ω_r's difference held), then an irregular step (the LMPC takes
    # the model's increment).
    seq.append(("repeated", (t_last + (k - 1) * dt, s, ref, domega, ddq, preview)))
    k += 1
    seq.append(("irregular", (t_last + k * dt + 0.013, s, ref, domega, ddq, preview)))
    k += 2
    # Far above the velocity bound: the hard QP is infeasible, the softened one runs.
    seq.append(("soft", (t_last + k * dt, _changed(s, vel=[12.0, -9.0, 8.0]), ref, domega, ddq, preview)))
    k += 1
    # Fast joints: (19) or (20) without a solution; a laterally displaced UAV tilts the force for (20).
    rng = np.random.default_rng(7)
    for _ in range(200):
        q, dq = rng.uniform(-2.0, 2.0, s.q.size), rng.uniform(-30.0, 30.0, s.q.size)
        pos = s.pos + np.array([0.0, rng.choice([-30.0, 30.0]), 0.0])
        seq.append(("joints", (t_last + k * dt, _changed(s, q=q, dq=dq, pos=pos), ref, domega, ddq, preview)))
        k += 1
    # A force far above the thrust range (the LMPC of the clip variant plans up to 400 N).
    far = dataclasses.replace(ref, pos=ref.pos + np.array([0.0, 0.0, 60.0]))
    for _ in range(3):
        seq.append(("clip", (t_last + k * dt, s, far, domega, ddq, None)))
        k += 1
    return seq


def _loops(cfg, *, feedforward: bool, accelerations: bool, force_z_max: float | None, compiled: bool):
    cascade = make_controller("lpv-mpc", cfg)  # for its model
    model = cascade.outer.reaction_force.model
    lmpc = TranslationalLMPC(cfg, force_z_max=force_z_max)
    reference = AttitudeReference(cfg.controller.attitude_gain, feedforward=feedforward)
    force = ModelReactionForce(model, use_accelerations=accelerations)
    return OuterLoop(cfg, force, lmpc=lmpc, attitude_reference=reference, compiled=compiled)


@pytest.fixture(scope="module")
def recorded():
    cfg = load_config("paper")
    return cfg, _record(cfg, "paper-s2", 2.0)


@pytest.mark.parametrize(
    ("feedforward", "accelerations", "force_z_max"),
    [(False, False, None), (True, True, None), (False, False, 400.0)],
)
def test_one_step_equals_the_reference(recorded, feedforward, accelerations, force_z_max):
    """Each input, fed in order after a reset to the compiled and the reference outer loop, gives the
    same command, target, status, reaction terms, attitude reference and LMPC plan to 1e-12."""
    cfg, calls = recorded
    kw = {"feedforward": feedforward, "accelerations": accelerations, "force_z_max": force_z_max}
    a, b = _loops(cfg, compiled=True, **kw), _loops(cfg, compiled=False, **kw)
    assert (a.code_path, b.code_path) == ("compiled", "compiled-lmpc")
    seq = _inputs(calls)
    if force_z_max is None:
        seq = [x for x in seq if x[0] != "clip"]
    branches = set()
    first = [("joints-first", args) for kind, args in seq if kind == "joints"][:1]
    for run_inputs in (first + seq, seq):  # the first step of a run fails: the hover branch
        a.reset(), b.reset()
        for i, (kind, (t, s, ref, domega, ddq, pv)) in enumerate(run_inputs):
            (ca, ia), (cb, ib) = (loop(t, s, ref, domega=domega, ddq=ddq, preview=pv) for loop in (a, b))
            what = f"{kind} step {i} at t = {t}"
            assert (ia.status, ia.fallback) == (ib.status, ib.fallback), what
            _close(ca.f_z, cb.f_z, f"f_z, {what}")
            _close(ca.u_star, cb.u_star, f"u*, {what}")
            for field in ("euler", "omega", "domega"):
                _close(getattr(ca.target, field), getattr(cb.target, field), f"target {field}, {what}")
            da, db = ia.details, ib.details
            assert set(da) == set(db)
            _close(da["M_f"], db["M_f"], f"M_f, {what}")
            _close(da["f_bar"], db["f_bar"], f"f_bar, {what}")
            ra, rb = da["attitude_reference"], db["attitude_reference"]
            assert ra.ok == rb.ok, what
            for field in ("f_z", "euler", "euler_rate", "omega"):
                _close(getattr(ra, field), getattr(rb, field), f"reference {field}, {what}")
            la, lb = da["lmpc"], db["lmpc"]
            assert (la.status, la.fallback_kind, la.fallback_count) == (
                lb.status,
                lb.fallback_kind,
                lb.fallback_count,
            )
            _close(la.predicted, lb.predicted, f"predicted, {what}")
            _close(la.inputs, lb.inputs, f"inputs, {what}")
            branches.add(("status", ia.status))
            branches.add(("preview", type(pv).__name__))
            if not ra.ok:
                failed = _failure_kind(ca.u_star, db["M_f"], db["f_bar"], float(ref.yaw))
                branches.add(("failed", failed, "first" if i == 0 else "later"))
            if ca.f_z != ra.f_z:
                branches.add(("clipped",))
        assert a.attitude_reference.failures == b.attitude_reference.failures
    expected = {
        ("status", "ok"),
        ("status", "soft"),
        ("status", "no_thrust_solution"),
        ("preview", "ScenarioReference"),
        ("preview", "NoneType"),
        ("preview", "_Preview"),
        ("failed", "thrust", "first"),
        ("failed", "thrust", "later"),
        ("failed", "angles", "later"),
    }
    if force_z_max is not None:  # the clip's variant: the failures are the other variants' to cover
        expected = {x for x in expected if x[0] != "failed"}
    assert expected <= branches, (expected - branches, branches)
    if force_z_max is not None:
        assert ("clipped",) in branches


def test_qp_data_and_command_equal_the_numpy_lmpc(recorded, monkeypatch):
    """On the recorded paper-s2 inputs, the compiled period's QP data (f, bounds) equal the NumPy LMPC's
    to 1e-12 and its command to 1e-9."""
    cfg, calls = recorded
    compiled = make_controller("lpv-mpc", cfg).outer
    with monkeypatch.context() as m:
        m.setenv("AEROMANIP_NATIVE", "0")
        reference = make_controller("lpv-mpc", cfg).outer
    assert (compiled.code_path, reference.code_path) == ("compiled", "numpy")
    compiled.reset(), reference.reset()
    for t, s, ref, domega, ddq, preview in calls:
        (ca, ia), (cb, ib) = (
            loop(t, s, ref, domega=domega, ddq=ddq, preview=preview) for loop in (compiled, reference)
        )
        assert ia.status == ib.status
        qa, qb = compiled.lmpc.qp, reference.lmpc.qp
        _close(qa.f, qb.f, f"f at {t}")
        _close(qa.bupper, qb.bupper, f"upper bounds at {t}")
        _close(qa.blower, qb.blower, f"lower bounds at {t}")
        _close(ca.u_star, cb.u_star, f"u* at {t}", SOLVED_TOL)
        _close(ca.f_z, cb.f_z, f"f_z at {t}", SOLVED_TOL)
        _close(ca.target.omega, cb.target.omega, f"omega_r at {t}", SOLVED_TOL)
    assert len(calls) == 40  # 2 s at 20 Hz


def _python_outer(cascade, cfg) -> None:
    """Put the Python outer loop of the same pieces into ``cascade``."""
    outer = cascade.outer
    ar = outer.attitude_reference
    cascade.outer = OuterLoop(
        cfg,
        outer.reaction_force,
        attitude_reference=AttitudeReference(ar.gain, feedforward=ar.feedforward),
        compiled=False,
    )


@pytest.mark.parametrize(
    ("config", "scenario"),
    [("paper", "paper-s1"), ("paper", "paper-s2"), ("quad2", str(DATA / "hover2.toml"))],
)
def test_closed_loop_records_equal_the_reference(config, scenario):
    """5 s closed loops with the compiled and with the Python outer loop (the other loops compiled in
    both): every signal within 1e-6, every status the same, and the record names the path."""
    cfg = _quad2() if config == "quad2" else load_config(config)
    compiled, reference = make_controller("lpv-mpc", cfg), make_controller("lpv-mpc", cfg)
    _python_outer(reference, cfg)
    assert (code_path(compiled)["outer"], code_path(reference)["outer"]) == ("compiled", "compiled-lmpc")
    a = run(scenario, compiled, cfg, duration=5.0)
    b = run(scenario, reference, cfg, duration=5.0)
    assert a.status == b.status == "COMPLETE"
    assert (a.meta.code_path["outer"], b.meta.code_path["outer"]) == ("compiled", "compiled-lmpc")
    assert assert_records_agree(a, b, CLOSED_LOOP_TOL) > 30
    statuses = np.asarray(a.signals["status.outer"])
    assert (statuses != "").sum() == round(5.0 / cfg.controller.translation.dt)  # every outer period
    assert "ok" in set(statuses.tolist())


def test_which_cascades_run_the_compiled_period(monkeypatch):
    """lpv-mpc and geometric (the model's quasi-static reaction terms and the plain attitude reference)
    run the compiled period; ERTF (its own reaction terms), AEROMANIP_NATIVE=0 and a Python model do not."""
    cfg = load_config("paper")
    assert make_controller("lpv-mpc", cfg).outer.code_path == "compiled"
    assert make_controller("geometric", cfg).outer.code_path == "compiled"
    assert make_controller("ertf", cfg).outer.code_path == "compiled-lmpc"
    with monkeypatch.context() as m:
        m.setenv("AEROMANIP_NATIVE", "0")
        assert make_controller("lpv-mpc", cfg).outer.code_path == "numpy"
    with monkeypatch.context() as m:
        m.setenv("AEROMANIP_CODEGEN", "python")
        model = UAMModel(cfg.uam, coupling="paper")
        assert model.backend == "python"
        outer = OuterLoop(cfg, ModelReactionForce(model, use_accelerations=False))
        assert outer.code_path == "compiled-lmpc"
