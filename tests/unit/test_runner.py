"""Runner and cascade: rates from the config, multi-rate order of Algorithm 1, exit statuses."""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.controllers.cascade import Cascade, loop_rates
from aeromanip.controllers.contracts import AttitudeTarget, LoopInfo, OuterCommand
from aeromanip.experiment import ExitStatus, run
from aeromanip.params import ConfigError


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


def test_rates_from_the_config(cfg):
    r = loop_rates(cfg)
    assert (r.outer, r.attitude, r.arm, r.base) == (50, 25, 25, 25)
    assert r.control_dt == pytest.approx(0.025, abs=1e-15)
    c2 = load_config(
        "paper",
        overrides={
            "controller": {"translation": {"dt": 0.06}, "attitude": {"dt": 0.02}, "arm": {"dt": 0.04}}
        },
    )
    assert loop_rates(c2).base == 20  # gcd(60, 20, 40) physics steps


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"controller": {"attitude": {"dt": 0.0255}}}, "controller.attitude.dt"),
        ({"controller": {"translation": {"dt": 0.0505}}}, "controller.translation.dt"),
        ({"controller": {"arm": {"dt": 0.0004}}}, "controller.arm.dt"),
        ({"sim": {"physics_dt": 0.002}, "controller": {"attitude": {"dt": 0.025}}}, "controller.attitude.dt"),
    ],
)
def test_period_not_a_multiple_of_the_physics_step_is_rejected(overrides, field):
    c = load_config("paper", overrides=overrides)
    with pytest.raises(ConfigError) as exc:
        run("hover", "geometric", c, duration=0.1)
    assert exc.value.field == field


class _Loop:
    """Records its calls; returns a constant command."""

    def __init__(self, dt, out, log, name):
        self.dt, self.out, self.log, self.name = dt, out, log, name

    def reset(self):
        self.log.append(("reset", self.name))

    def __call__(self, t, state, target_or_ref, sig, **kw):
        self.log.append((round(t, 6), self.name, sig.f_z if sig is not None else None))
        return self.out, LoopInfo(solve_time_s=0.0, status="ok", fallback=False)


class _Outer:
    def __init__(self, log):
        self.dt, self.log, self.f = 0.05, log, 50.0

    def reset(self):
        self.log.append(("reset", "outer"))

    def __call__(self, t, state, ref, *, domega=None, ddq=None, preview=None):
        self.f += 1.0
        self.log.append((round(t, 6), "outer", self.f))
        z = np.zeros(3)
        cmd = OuterCommand(f_z=self.f, u_star=z, target=AttitudeTarget(euler=z, omega=z, domega=z))
        return cmd, LoopInfo(solve_time_s=0.0, status="ok", fallback=False)


class _Model:
    def reaction_wrench(self, s, ddq, domega, f_z):
        return np.zeros(3), np.zeros(3)


def _recording_cascade(cfg, log: list, **kw) -> Cascade:
    """Outer (20 Hz), attitude (40 Hz, command 1) and arm (40 Hz, command 2) loops that log their calls."""
    casc = Cascade(
        _Outer(log),
        _Loop(0.025, np.ones(3), log, "att"),
        _Loop(0.025, np.full(3, 2.0), log, "arm"),
        _Model(),
        cfg,
        **kw,
    )
    log.clear()
    return casc


def test_cascade_runs_outer_on_its_grid_then_attitude_then_arm(cfg):
    """Algorithm 1: outer at 20 Hz, attitude then arm at 40 Hz, f_z of the current outer step reaching
    both; commands held (zero-order hold) in between."""
    log: list = []
    casc = _recording_cascade(cfg, log)
    rec = run("hover", casc, cfg, duration=0.1)
    calls = [e for e in log if e[0] != "reset"]
    assert calls == [
        (0.0, "outer", 51.0), (0.0, "att", 51.0), (0.0, "arm", 51.0),
        (0.025, "att", 51.0), (0.025, "arm", 51.0),
        (0.05, "outer", 52.0), (0.05, "att", 52.0), (0.05, "arm", 52.0),
        (0.075, "att", 52.0), (0.075, "arm", 52.0),
    ]  # fmt: skip
    assert ("reset", "outer") in log  # the runner resets the cascade
    np.testing.assert_array_equal(rec["cmd.f_z"][:4], [51.0, 51.0, 52.0, 52.0])
    assert list(rec["status.outer"][:4]) == ["ok", "", "ok", ""]


def test_cascade_settle_runs_after_the_arm_and_its_torque_is_applied(cfg):
    """Step 5: with ``settle``, after attitude and arm ran, the attitude torque is what settle returns
    (it sees the call's measurement and signals); the arm's command is untouched."""
    log: list = []

    def settle(s, sig):
        log.append(("settle", sig.f_z))
        return np.full(3, 7.0)

    casc = _recording_cascade(cfg, log, settle=settle)
    rec = run("hover", casc, cfg, duration=0.05)
    calls = [e for e in log if e[0] != "reset"]
    assert calls == [
        (0.0, "outer", 51.0), (0.0, "att", 51.0), (0.0, "arm", 51.0), ("settle", 51.0),
        (0.025, "att", 51.0), (0.025, "arm", 51.0), ("settle", 51.0),
    ]  # fmt: skip
    np.testing.assert_array_equal(rec["cmd.tau"][:2], np.full((2, 3), 7.0))
    np.testing.assert_array_equal(rec["cmd.tau_arm"][:2], np.full((2, 3), 2.0))


def test_a_diverging_run_stops_and_keeps_its_record(cfg):
    """Zero thrust: the UAM falls; position error passes the 5 m limit when 1/2 g t² ≈ 5 m, t ≈ 1.01 s."""
    log: list = []

    class Falling(_Outer):
        def __call__(self, t, state, ref, **kw):
            cmd, info = super().__call__(t, state, ref)
            return OuterCommand(f_z=0.0, u_star=cmd.u_star, target=cmd.target), info

    casc = Cascade(
        Falling(log), _Loop(0.025, np.zeros(3), log, "a"), _Loop(0.025, np.zeros(3), log, "b"), _Model(), cfg
    )
    rec = run("hover", casc, cfg, duration=5.0)
    assert rec.status is ExitStatus.DIVERGED
    assert "position error" in rec.meta.message
    assert 0.95 < rec.t[-1] < 1.15
    assert rec.t.size == rec.meta.steps
    assert np.linalg.norm(rec["state.pos"][-1] - rec["ref.pos"][-1]) > 5.0


def test_controller_errors_and_nonfinite_commands_end_the_run(cfg):
    log: list = []
    casc = Cascade(
        _Outer(log),
        _Loop(0.025, np.full(3, np.nan), log, "a"),
        _Loop(0.025, np.zeros(3), log, "b"),
        _Model(),
        cfg,
    )
    rec = run("hover", casc, cfg, duration=1.0)
    assert rec.status is ExitStatus.CONTROLLER_ERROR and "non-finite" in rec.meta.message
    assert rec.t.size == 1

    class Raising(_Outer):
        def __call__(self, t, state, ref, **kw):
            if t > 0.2:
                raise RuntimeError("solver exploded")
            return super().__call__(t, state, ref)

    casc = Cascade(
        Raising(log), _Loop(0.025, np.zeros(3), log, "a"), _Loop(0.025, np.zeros(3), log, "b"), _Model(), cfg
    )
    rec = run("hover", casc, cfg, duration=1.0)
    assert rec.status is ExitStatus.CONTROLLER_ERROR and "solver exploded" in rec.meta.message
    assert rec.t[-1] == pytest.approx(0.25)  # the first outer step after t = 0.2 s


def test_seed_none_is_drawn_and_recorded(cfg):
    c = load_config("paper", overrides={"sim": {"noise_pos": 1e-3}})
    a = run("hover", "geometric", c, duration=0.2, seed=None)
    b = run("hover", "geometric", c, duration=0.2, seed=a.meta.seed)
    assert a.equal_signals(b)


@pytest.mark.parametrize("streamed", [False, True])
def test_a_stop_inside_a_sample_leaves_it_out(monkeypatch, tmp_path, streamed):
    """A stop signal (KeyboardInterrupt) that lands while sample k is being written, here in the plant's
    raw sample at t = 0.5 s (k = 20, after the reference of samples 0..63 is already in the buffers), ends
    the run with samples 0..19 only, every one complete: finite times, ``steps`` the sample count (a row
    half written would carry a NaN time), the reference rows evaluated ahead left out."""
    from aeromanip.experiment.records import load_record
    from aeromanip.plant import Plant

    write = Plant.write_sample

    def stop_at_half_a_second(self, row):
        if self.time >= 0.5 - 1e-12:
            raise KeyboardInterrupt("SIGTERM")
        return write(self, row)

    monkeypatch.setattr(Plant, "write_sample", stop_at_half_a_second)
    out = tmp_path / "run" if streamed else None
    rec = run("hover", "geometric", load_config("paper"), duration=2.0, out=out)
    rec = load_record(out) if streamed else rec
    assert rec.meta.status == ExitStatus.INTERRUPTED.value
    assert rec.t.size == rec.meta.steps == 20
    assert np.all(np.isfinite(rec.t)) and rec.t[-1] == pytest.approx(19 * 0.025, abs=1e-12)
