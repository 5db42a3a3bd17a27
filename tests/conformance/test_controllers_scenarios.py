"""Every registered controller on every registered scenario for 2 s: finite outputs, command shapes,
identical records from identical seeds (and different ones from different seeds, so the check can fail).
A controller whose optional packages are missing is skipped with its reason. A controller commands either a
body wrench (with an LMPC force and an attitude target) or rotor thrusts (with neither): exactly one."""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.controllers.registry import controller_names, make_controller, unavailable_reason
from aeromanip.experiment import ExitStatus, run
from aeromanip.scenarios import scenario_names

DURATION = 2.0


@pytest.fixture(scope="module")
def noisy_cfg():
    # Sensor noise makes the seed matter (identical seeds must still give identical records).
    return load_config("paper", overrides={"sim": {"noise_pos": 1e-3, "noise_omega": 1e-3, "noise_q": 1e-4}})


@pytest.mark.parametrize("controller", controller_names())
@pytest.mark.parametrize("scenario", scenario_names())
def test_controller_on_scenario(controller, scenario, noisy_cfg):
    if (reason := unavailable_reason(controller)) is not None:
        pytest.skip(reason)
    cfg = noisy_cfg
    n = cfg.uam.n_joints
    cascade = make_controller(controller, cfg)
    a = run(scenario, cascade, cfg, duration=DURATION, seed=11)
    assert a.status is ExitStatus.COMPLETE, a.meta.message
    K = round(DURATION / cascade.dt) + 1
    assert a.t.size == K
    assert a["cmd.tau"].shape == (K, 3) and a["cmd.tau_arm"].shape == (K, n) and a["cmd.f_z"].shape == (K,)
    thrust_command = bool(np.isfinite(a["cmd.thrusts"][:-1]).all())
    own = ("cmd.thrusts",) if thrust_command else ("cmd.u_star", "target.euler")
    for name in ("cmd.f_z", "cmd.tau", "cmd.tau_arm", "state.pos", "state.q", "applied.thrusts", *own):
        assert np.isfinite(a[name][:-1]).all(), name  # the last sample has no command (the run ended)
    absent = ("cmd.u_star", "target.euler") if thrust_command else ("cmd.thrusts",)
    for name in absent:
        assert np.isnan(a[name]).all(), name
    assert np.isfinite(a["state.pos"]).all()
    b = run(scenario, cascade, cfg, duration=DURATION, seed=11)  # same cascade object: reset must be complete
    assert a.equal_signals(b)
    c = run(scenario, make_controller(controller, cfg), cfg, duration=DURATION, seed=12)
    assert not np.array_equal(a["meas.pos"], c["meas.pos"])
