"""The tube LPV-MPC (``lpv-mpc``) in closed loop on the MuJoCo plant, ``paper-s1``, 15 s.

One run (about 2 s here) is shared by the tests. The attitude and arm loops are wrapped so that every
:class:`~aeromanip.controllers.tube.TubeStep` is kept, with the constraint violation of its nominal plan in
the QP it was handed (the DenseQP's buffers hold that problem right after the call).

Measured (seed 0): the run completes; no fallback; attitude statuses 597 'ok' and 3 'tube_clamped'; arm
597 'tube_clamped' and 3 'no_terminal' (its tube is wider than 90 % of the joint boxes at every step, so
it solves the untightened problem, and its tube is not imposed: no containment is reported for it);
attitude containment 99.50 % of the samples whose tube was imposed. Without the rotor-lag state
(``lpv-mpc-nolag``) the attitude containment is 91.7 %, without the torque settled on the arm's plan
96.2 %, without both 86.1 % (``benchmarks/tube_diagnostics.py --only ablation``).
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.controllers.lpv_mpc import make_lpv_mpc
from aeromanip.experiment import run
from aeromanip.metrics import compute_metrics

DURATION = 15.0
#: Largest tolerated QP constraint violation of a nominal plan (DAQP primal_tol is 1e-10).
CONSTRAINT_TOL = 1e-9
#: Attitude steps allowed to solve without tightening (measured 2 of 600: the first two steps, before
#: W is bounded over a previous plan).
MAX_ATTITUDE_CLAMPED = 5
#: Arm steps allowed to drop the terminal constraint (measured 3 of 600).
MAX_ARM_NO_TERMINAL = 10


class _Recording:
    """A cascade loop that keeps each step's TubeStep and the QP violation of its nominal plan."""

    def __init__(self, loop):
        self._loop = loop
        self.steps: list = []
        self.violations: list[float] = []

    def __getattr__(self, name):
        return getattr(self._loop, name)

    def reset(self) -> None:
        self._loop.reset()
        self.steps.clear()
        self.violations.clear()

    def __call__(self, *args):
        command, info = self._loop(*args)
        step = info.details["tube"]
        self.steps.append(step)
        if not step.status.startswith("fallback"):
            self.violations.append(self._loop.mpc.problem().constraint_violation(step.nominal_u.ravel()))
        return command, info


@pytest.fixture(scope="module")
def closed_loop():
    cfg = load_config("paper")
    cascade = make_lpv_mpc(cfg)
    cascade.attitude, cascade.arm = _Recording(cascade.attitude), _Recording(cascade.arm)
    record = run("paper-s1", cascade, cfg, duration=DURATION, name="lpv-mpc")
    metrics = compute_metrics(record, cfg).to_json()
    return {"cfg": cfg, "cascade": cascade, "record": record, "metrics": metrics}


def _statuses(record, loop: str) -> Counter:
    s = record[f"status.{loop}"]
    return Counter(str(v) for v in s if v != "")


def test_closed_loop_tube_mpc_what_holds(closed_loop):
    """What the current tube LPV-MPC achieves on paper-s1 (measured numbers in the module docstring).

    - the run completes (600 steps per 40 Hz loop), no 'fallback_*' status, no constraint violation of
      the actual trajectory (metrics' constraint_violations all zero);
    - attitude: at most MAX_ATTITUDE_CLAMPED 'tube_clamped' steps, all others 'ok';
    - arm: every step solves without tightening ('tube_clamped', or 'no_terminal' at most
      MAX_ARM_NO_TERMINAL times) — the tube is wider than the joint boxes — so its containment is not
      reported (null), with its clamped steps counted;
    - every nominal plan satisfies the QP it was handed to 1e-9, and every nominal trajectory lies in the
      state box |x| <= state_max at every predicted step.
    """
    record, metrics, cascade = closed_loop["record"], closed_loop["metrics"], closed_loop["cascade"]
    assert record.meta.status == "COMPLETE", record.meta.message
    tube = metrics["tube"]
    att, arm = _statuses(record, "attitude"), _statuses(record, "arm")
    info = f"statuses attitude {dict(att)}, arm {dict(arm)}; tube {tube}"
    steps = round(DURATION / cascade.attitude.dt)
    assert sum(att.values()) == steps and sum(arm.values()) == steps, info
    assert not any(k.startswith("fallback") for k in (*att, *arm)), info
    assert metrics["fallbacks"] == 0, metrics["fallbacks_by_loop"]
    assert set(att) <= {"ok", "tube_clamped"} and att["tube_clamped"] <= MAX_ATTITUDE_CLAMPED, info
    assert set(arm) <= {"tube_clamped", "no_terminal"} and arm["no_terminal"] <= MAX_ARM_NO_TERMINAL, info
    violations = {k: v for k, v in metrics["constraint_violations"].items() if v}
    assert not violations, violations
    assert tube["arm_containment"] is None and tube["arm_clamped"] == arm["tube_clamped"], info
    for name in ("attitude", "arm"):
        loop = getattr(cascade, name)
        assert len(loop.steps) == steps
        worst_qp = max(loop.violations)
        assert worst_qp <= CONSTRAINT_TOL, f"{name}: nominal plan violates its QP by {worst_qp:.3g}"
        x_max = loop.mpc.x_max
        reach = max(float(np.max(np.abs(st.nominal_x[1:]) / x_max)) for st in loop.steps)
        assert reach <= 1.0 + CONSTRAINT_TOL, f"{name}: nominal trajectory at {reach:.3f} of the state box"


def test_closed_loop_tube_containment_at_least_99_percent(closed_loop):
    """The actual p, q, r lie in the one-step-ahead tube at >= 99 % of the samples whose tube was imposed.

    Recomputed here from the recorded one-step tubes and measurements (the interval hull of
    x̃(1|k−1) ⊕ R(1|k−1) against ω(k), 1e-9 slack as in the controller), counting a sample only when the
    step k−1 that predicted it had status 'ok' or 'no_terminal'; it must equal the metric to 1e-12.
    """
    tube = closed_loop["metrics"]["tube"]
    record = closed_loop["record"]
    omega, lo, hi = record["meas.omega"], record["tube.attitude.lo"], record["tube.attitude.hi"]
    status = record["status.attitude"]
    imposed = np.isin(status[:-2], ("ok", "no_terminal"))  # the steps that predicted samples 1..K-2
    ok = np.isfinite(lo).all(axis=1)[1:-1] & imposed
    inside = ((omega >= lo - 1e-9) & (omega <= hi + 1e-9)).all(axis=1)[1:-1][ok]
    assert ok.sum() == tube["attitude_imposed"]
    assert abs(inside.mean() - tube["attitude_containment"]) <= 1e-12, (inside.mean(), tube)
    err = np.abs(record["tube.attitude.nominal"] - omega)[1:-1][ok]
    half = 0.5 * (hi - lo)[1:-1][ok]
    detail = (
        f"{tube}; attitude one-step prediction error median {np.median(err, axis=0)} rad/s, "
        f"tube half-width median {np.median(half, axis=0)} rad/s"
    )
    assert tube["attitude_containment"] >= 0.99, detail


def test_offset_monitors_count_what_the_record_shows(closed_loop):
    """The input-offset monitors in closed loop: the metric equals the record's count per loop, and the
    attitude's fires (the settled q̈ misses the period's mean by more than ddq_error = 10 rad/s² after
    joint-reference steps: 1.6-4.9 % of the steps per joint over 40 s, benchmarks/tube_diagnostics.py
    --only offset_errors), while most periods stay within the bounds."""
    record, metrics = closed_loop["record"], closed_loop["metrics"]
    counts = metrics["offset_bound_exceeded"]
    for lp in ("attitude", "arm"):
        flags = record[f"offset.{lp}.exceeded"]
        assert counts.get(lp, 0) == int(np.nansum(flags)), (lp, counts)
    steps = round(DURATION / closed_loop["cascade"].attitude.dt)
    assert 0 < counts["attitude"] < 0.2 * steps, counts
    assert counts.get("arm", 0) < 0.05 * steps, counts
