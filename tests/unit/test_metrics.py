"""Metrics against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.experiment.records import RecordBuilder, RunMeta
from aeromanip.metrics import TimingStats, compute_metrics, iae, max_abs, rmse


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


def test_timing_stats_ignore_not_run_steps():
    s = np.array([1e-3, np.nan, 2e-3, 3e-3, np.nan])
    st = TimingStats.of(s)
    assert st.count == 3 and st.median == pytest.approx(2.0) and st.max == pytest.approx(3.0)
    assert st.p99 == pytest.approx(np.percentile([1.0, 2.0, 3.0], 99))
    assert math.isnan(TimingStats.of(np.full(3, np.nan)).median)


def _synthetic_record(cfg):
    """A 2 s record at 0.025 s with known errors: x error 0.1 m, q2 error 0.2 rad, theta error 0.05 rad,
    yaw error across the ±π wrap (true 3.1, target -3.1: error 2π - 6.2 = 0.0832 rad), one LMPC step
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
    assert j["fallbacks"] == 1 and j["infeasible"] == 2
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
