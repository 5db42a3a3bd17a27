"""Metrics against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.experiment.records import Record, RecordBuilder, RunMeta
from aeromanip.metrics import TimingStats, compute_metrics, iae, max_abs, rmse
from aeromanip.metrics.tracking import task_cost, task_terms


def test_iae_of_a_sine_is_four():
    """∫_0^{2π} |sin t| dt = 4 (closed form). Trapezoid with h = 2π/10000 on a function with kinks at
    multiples of π that fall on the grid: error <= (2π) h² max|f''| / 12 = 2e-7; tolerance 1e-6."""
    t = np.linspace(0.0, 2.0 * math.pi, 10001)
    assert iae(t, np.sin(t)) == pytest.approx(4.0, abs=1e-6)


def test_iae_rmse_max_per_column_and_nonuniform_grid():
    """Columns: e = 2 (constant) and e = t on [0, 3] with an uneven grid. Closed forms: IAE 6 and 4.5
    (trapezoid exact for piecewise-linear |e|, so to 1e-12); RMSE 2 and sqrt(3) (trapezoid on t² has
    error sum(h³)/6/T, < 2e-3 for this grid); max 2 and 3."""
    t = np.sort(np.concatenate([[0.0, 3.0], np.random.default_rng(1).uniform(0.0, 3.0, 400)]))
    e = np.column_stack([np.full_like(t, -2.0), t])
    np.testing.assert_allclose(iae(t, e), [6.0, 4.5], atol=1e-12)
    np.testing.assert_allclose(rmse(t, e), [2.0, math.sqrt(3.0)], atol=2e-3)
    np.testing.assert_allclose(max_abs(e), [2.0, 3.0], atol=0)


def test_task_cost_sums_position_yaw_and_joints_only():
    """Set property: roll, pitch and the end effector are not terms. Closed form: 0.5 + 0.25 + 0.125 +
    2 + 1 + 4 = 7.875, every term a power of two times a small integer, so the sum is exact (tolerance
    0). A task state without a value (None, or absent from a requested name) is NaN."""
    iae = {"x": 0.5, "y": 0.25, "z": 0.125, "phi": 9.0, "theta": None, "psi": 2.0, "q1": 1.0, "q2": 4.0}
    assert list(task_terms(iae)) == ["x", "y", "z", "psi", "q1", "q2"]
    assert task_cost(iae) == 7.875
    assert task_cost(iae, ["x", "psi", "ee", "phi"]) == 2.5
    assert math.isnan(task_cost(iae, ["x", "q3"])) and math.isnan(task_cost(iae | {"z": None}))


def test_timing_stats_ignore_not_run_steps():
    s = np.array([1e-3, np.nan, 2e-3, 3e-3, np.nan])
    st = TimingStats.of(s)
    assert st.count == 3 and st.median == pytest.approx(2.0) and st.max == pytest.approx(3.0)
    assert st.p99 == pytest.approx(np.percentile([1.0, 2.0, 3.0], 99))
    assert math.isnan(TimingStats.of(np.full(3, np.nan)).median)


def _synthetic_record(cfg):
    """A 2 s record at 0.025 s with known errors: x error 0.1 m, q2 error 0.2 rad, theta error 0.05 rad,
    yaw error across the ±π wrap (true 3.1, reference -3.1: error 2π - 6.2 = 0.0832 rad), one LMPC step
    softened and one fallback, one joint-torque command above its limit, no other violations."""
    n = 3
    K = 81
    b = RecordBuilder(K, n)
    buf = b.buf
    t = np.arange(K) * 0.025
    buf["t"][:] = t
    for k in ("state", "meas"):
        for f in ("pos", "vel", "euler", "omega", "q", "dq"):
            buf[f"{k}.{f}"][:] = 0.0
    for f in ("ref.pos", "ref.vel", "ref.acc", "ref.q", "ref.dq", "target.euler", "target.omega"):
        buf[f][:] = 0.0
    buf["state.pos"][:, 0] = 0.1
    buf["state.q"][:, 1] = -0.2
    buf["state.euler"][:, 1] = 0.05
    buf["state.euler"][:, 2] = 3.1
    buf["target.euler"][:, 2] = -3.1
    buf["ref.yaw"][:] = -3.1
    buf["cmd.u_star"][:] = [0.0, 0.0, 49.0]
    buf["cmd.tau_arm"][:] = 0.0
    buf["cmd.tau_arm"][10, 0] = 6.0  # limit 5 N m
    buf["time.step"][:] = 1e-4
    buf["time.outer"][::2] = 5e-5
    buf["status.outer"][::2] = "ok"
    buf["status.outer"][4] = "soft"
    buf["status.outer"][6] = "fallback_shifted"
    buf["fallback.outer"][6] = True
    meta = RunMeta(
        scenario="synthetic",
        scenario_version=1,
        scenario_digest="",
        scenario_params={},
        controller="none",
        seed=0,
        duration_s=2.0,
        control_dt_s=0.025,
        rates={},
        status="COMPLETE",
        message="",
        steps=K,
        wall_time_s=0.01,
        real_time_factor=200.0,
        config={},
        config_source="",
        commit="",
        packages={},
        created="",
    )
    return b.finish(K, meta)


def test_compute_metrics_on_a_synthetic_record():
    cfg = load_config("paper")
    m = compute_metrics(_synthetic_record(cfg), cfg)
    j = m.to_json()
    assert j["iae"]["x"] == pytest.approx(0.2, abs=1e-12)  # 0.1 m for 2 s
    assert j["iae"]["q2"] == pytest.approx(0.4, abs=1e-12)
    assert j["iae"]["theta"] == pytest.approx(0.1, abs=1e-12)
    assert j["iae"]["psi"] == pytest.approx(2.0 * (2 * math.pi - 6.2), abs=1e-12)
    assert j["iae"]["y"] == 0.0 and j["iae"]["q1"] == 0.0
    assert j["rmse"]["x"] == pytest.approx(0.1, abs=1e-12)
    assert j["max_error"]["q2"] == pytest.approx(0.2, abs=1e-15)
    # One QP failed (the fallback); the softened LMPC step is counted by status, not as infeasible.
    assert j["fallbacks"] == 1 and j["infeasible"] == 1
    # 41 outer steps (every other sample of 81): 39 ok, one softened, one fallback; the others never ran.
    assert j["statuses"] == {
        "outer": {"ok": 39, "soft": 1, "fallback_shifted": 1},
        "attitude": {},
        "arm": {},
        "whole_body": {},
    }
    assert j["timing"]["control_step_ms"]["median"] == pytest.approx(0.1)
    assert j["timing"]["loops_ms"]["outer"]["count"] == 41
    assert j["timing"]["real_time_factor"] == 200.0
    cv = j["constraint_violations"]
    assert cv["joint_torque"] == 1 and cv["joint_torque_max_excess"] == pytest.approx(1.0)
    assert cv["velocity"] == cv["tilt"] == cv["joint_angle"] == cv["joint_rate"] == 0
    assert set(j) >= {"status", "scenario", "controller", "iae", "rmse", "timing", "fallbacks", "infeasible"}


def test_end_effector_error_is_the_distance_of_the_two_tips():
    """Constant poses: the EE error is |FK(actual) − FK(reference)| at every sample (FK is checked against
    MuJoCo in test_kinematics.py), so its IAE is 2 s times it (1e-12) and its RMSE and max equal it."""
    from aeromanip.modelling.kinematics import end_effector_position

    cfg = load_config("paper")
    rec = _synthetic_record(cfg)
    j = compute_metrics(rec, cfg).to_json()
    actual = end_effector_position(cfg.uam, [0.1, 0.0, 0.0], [0.0, 0.05, 3.1], [0.0, -0.2, 0.0])
    wanted = end_effector_position(cfg.uam, [0.0, 0.0, 0.0], [0.0, 0.0, -3.1], [0.0, 0.0, 0.0])
    d = float(np.linalg.norm(actual - wanted))
    assert j["end_effector"]["iae"] == pytest.approx(2.0 * d, abs=1e-12)
    assert j["end_effector"]["max"] == pytest.approx(d, abs=1e-12)
    assert j["end_effector"]["rmse"] == pytest.approx(d, abs=1e-12)


def test_containment_counts_only_imposed_tubes_and_is_null_when_mostly_clamped():
    """Hand-made statuses: a sample counts when the step before it imposed its tube ('ok'/'no_terminal').

    Attitude: statuses ok, ok, tube_clamped, ok, ok at samples 0..4 with inside 1, 0, 1, 0: the samples 1,
    2 (after ok) and 4 (after ok) count, 3 (after tube_clamped) does not: 1 inside of 3. Arm: clamped at 3
    of 5 steps (> half): null, clamped 3. Closed form."""
    from aeromanip.metrics.tracking import tube_containment

    cfg = load_config("paper")
    rec = _synthetic_record(cfg)
    s = {k: rec.signals[k].copy() for k in rec.signals}
    s["status.attitude"][:5] = ["ok", "ok", "tube_clamped", "ok", "ok"]
    s["tube.attitude.inside"][1:5] = [1.0, 0.0, 1.0, 0.0]
    s["status.attitude"][5:] = ""
    s["status.arm"][:5] = ["tube_clamped", "ok", "tube_clamped", "ok", "tube_clamped"]
    s["tube.arm.inside"][1:5] = 1.0
    out = tube_containment(Record(signals=s, meta=rec.meta))
    assert out["attitude_containment"] == pytest.approx(1.0 / 3.0, abs=1e-15)
    assert out["attitude_imposed"] == 3 and out["attitude_clamped"] == 1
    assert out["arm_containment"] is None and out["arm_clamped"] == 3


def test_envelope_exceedances_count_loop_steps_outside_the_envelope():
    """Closed form: the envelope of the paper config has |ω| <= 1.5 rad/s; two attitude loop steps with
    |p| = 2 rad/s and one step outside but with the loop not run give 2."""
    from aeromanip.metrics.tracking import envelope_exceedances

    cfg = load_config("paper")
    rec = _synthetic_record(cfg)
    s = {k: rec.signals[k].copy() for k in rec.signals}
    s["status.attitude"][:] = "ok"
    s["status.attitude"][30] = ""
    s["rate.attitude.exceeded"][:] = 0.0
    s["meas.omega"][[10, 20, 30], 0] = 2.0
    s["cmd.f_z"][:] = cfg.uam.m_total * cfg.uam.gravity
    s["signals.domega"][:] = 0.0
    assert envelope_exceedances(Record(signals=s, meta=rec.meta), cfg) == {"attitude": 2}
