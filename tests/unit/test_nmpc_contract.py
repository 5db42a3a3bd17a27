"""The contract the NMPC widened: thrust commands, compute delay, unavailable controllers, null metrics.

These tests need no Crocoddyl: they use small stand-in controllers.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.cli import main
from aeromanip.controllers import registry
from aeromanip.controllers.cascade import loop_rates
from aeromanip.controllers.contracts import LoopInfo
from aeromanip.experiment import run
from aeromanip.experiment.runner import _delay_steps
from aeromanip.metrics import compute_metrics
from aeromanip.params import ConfigError
from aeromanip.plant import Plant, RotorCommand
from aeromanip.scenarios import get_scenario


@dataclass(frozen=True)
class _Info:
    step_time_s: float
    whole_body: LoopInfo


class _OpenLoopThrusts:
    """Rotor thrusts from a fixed table (hover plus a per-step pattern): an open-loop thrust commander."""

    name = "open-loop"

    def __init__(self, cfg, steps: int = 400):
        self.dt = loop_rates(cfg).control_dt
        hover = cfg.uam.m_total * cfg.uam.gravity / cfg.uam.uav.rotors.count
        rng = np.random.default_rng(4)
        self.table = hover + rng.uniform(-0.3, 0.3, (steps, cfg.uam.uav.rotors.count))
        self.n = cfg.uam.n_joints
        self.k = 0

    def reset(self) -> None:
        self.k = 0

    def __call__(self, t, meas, ref, preview=None):
        u = RotorCommand(thrusts=self.table[self.k], tau_arm=np.zeros(self.n))
        self.k += 1
        return u, _Info(step_time_s=1e-4, whole_body=LoopInfo(1e-4, "budget", False))


def test_delay_steps_closed_form():
    h, period = 0.001, 25
    assert _delay_steps("none", 0.5, h, period) == 0
    assert _delay_steps(0.0042, 0.0, h, period) == 5  # rounded up to whole physics steps
    assert _delay_steps(0.004, 0.0, h, period) == 4  # an exact multiple stays
    assert _delay_steps("measured", 0.0013, h, period) == 2
    assert _delay_steps(1.0, 0.0, h, period) == period  # at most one control period


def test_compute_delay_config_field():
    assert load_config("paper").sim.compute_delay == "none"
    assert load_config("paper", overrides={"sim": {"compute_delay": 0.002}}).sim.compute_delay == 0.002
    assert (
        load_config("paper", overrides={"sim": {"compute_delay": "measured"}}).sim.compute_delay == "measured"
    )
    with pytest.raises(ConfigError, match=r"sim\.compute_delay"):
        load_config("paper", overrides={"sim": {"compute_delay": "soon"}})


@pytest.mark.parametrize("delay", ["none", 0.007])
def test_runner_applies_thrusts_after_the_delay(delay):
    # Independent replay of the contract on a bare plant: each period holds the previous command for the delay
    # (the first command acts at once), then the new one. States must agree bit for bit.
    base = load_config("paper")
    cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, compute_delay=delay))
    spec = get_scenario("hover")
    rec = run(spec, _OpenLoopThrusts(cfg), cfg, duration=0.5, seed=0)
    assert rec.status.ok
    ctrl = _OpenLoopThrusts(cfg)
    plant = Plant(cfg, spec.disturbances.plant_options(cfg.sim.integrator))
    plant.reset(spec.initial.state(cfg.uam.n_joints), seed=0)
    d = 0 if delay == "none" else 7
    held = None
    for k in range(rec.t.size - 1):
        np.testing.assert_array_equal(plant.state().pos, rec["state.pos"][k])
        np.testing.assert_array_equal(plant.rotor_thrusts(), rec["applied.thrusts"][k])
        u, _ = ctrl(k * 0.025, None, None)
        np.testing.assert_array_equal(u.thrusts, rec["cmd.thrusts"][k])
        if held is not None and d:
            plant.step(held, d * 0.001)
            plant.step(u, (25 - d) * 0.001)
        else:
            plant.step(u, 0.025)
        held = u
    np.testing.assert_array_equal(plant.state().pos, rec["state.pos"][-1])


def test_delay_changes_the_closed_loop():
    base = load_config("paper")
    cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, compute_delay=0.01))
    a = run("hover", "geometric", base, duration=3.0, seed=0)
    b = run("hover", "geometric", cfg, duration=3.0, seed=0)
    assert not np.array_equal(a["state.q"], b["state.q"])


def test_metrics_of_a_controller_without_attitude_target():
    cfg = load_config("paper")
    rec = run("hover", _OpenLoopThrusts(cfg), cfg, duration=0.5, seed=0)
    m = compute_metrics(rec, cfg)
    # Roll and pitch are errors against a target it does not have: null. Yaw is a task metric (ψ_r).
    assert m.iae["phi"] is None and m.iae["theta"] is None and m.iae["psi"] >= 0.0
    assert m.max_error["phi"] is None and m.rmse["theta"] is None
    assert m.iae["x"] > 0.0  # the open-loop thrusts drift: a real, nonzero error
    assert m.constraints.tilt is None and m.tube is None
    assert m.infeasible == 0 and m.statuses["whole_body"] == {"budget": 20}
    j = m.to_json()
    assert j["iae"]["phi"] is None and list(j["iae"])[:6] == ["x", "y", "z", "phi", "theta", "psi"]
    # A cascade keeps numbers there.
    g = compute_metrics(run("hover", "geometric", cfg, duration=0.5, seed=0), cfg)
    assert isinstance(g.iae["phi"], float) and isinstance(g.constraints.tilt, int)


@pytest.fixture
def missing_dependency():
    name = "needs-missing-package"
    registry.register(
        name,
        lambda cfg: None,
        "test entry",
        requires=("aeromanip_no_such_module",),
        install="pip install aeromanip-no-such-module",
    )
    yield name
    del registry._REGISTRY[name]


def test_wrong_pinned_version_is_unavailable():
    name = "needs-other-numpy"
    registry.register(name, lambda cfg: None, "test entry", requires=("numpy",), pins=(("numpy", "0.0.1"),))
    try:
        reason = registry.unavailable_reason(name)
    finally:
        del registry._REGISTRY[name]
    assert reason == f"needs numpy 0.0.1 (installed: {np.__version__})"


def test_unavailable_controller(missing_dependency, capsys):
    reason = registry.unavailable_reason(missing_dependency)
    assert reason == (
        "needs aeromanip_no_such_module (not installed); install with: pip install aeromanip-no-such-module"
    )
    assert registry.unavailable_reason("geometric") is None
    with pytest.raises(
        registry.ControllerUnavailable, match="is unavailable: needs aeromanip_no_such_module"
    ):
        registry.make_controller(missing_dependency, load_config("paper"))
    assert main(["controllers"]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(missing_dependency)]
    assert line and "[unavailable: needs aeromanip_no_such_module" in line[0]
    code = main(["run", "hover", "--controller", missing_dependency, "--duration", "0.1", "--out", "/tmp/x"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install aeromanip-no-such-module" in err
