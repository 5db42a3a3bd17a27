"""Plant faults on every registered controller: whatever the outcome, the record is complete and consistent.

Faults (from t = 0.5 s of a 2 s hover with the arm stepping from t = 0.25 s): a 0.5 kg payload grasped at
the end effector, a gusty wind, rotor 0 losing 30 % of its thrust, sensor noise on every measured state,
rotor 0 stopping. For each (controller, fault) the test asserts what a record must hold however the run
ended: a status with a message when it stopped early, the sample times of the simulated part, signals of
that length, metrics over that part (IAE against an independent trapezoid sum, to 1e-12 relative), and a
save/load round trip that changes nothing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.controllers.registry import controller_names, make_controller
from aeromanip.experiment import run
from aeromanip.experiment.records import SIGNALS, load_record, save_record
from aeromanip.experiment.status import ExitStatus
from aeromanip.metrics import compute_metrics
from aeromanip.scenarios.spec import scenario_from_dict

DURATION = 2.0  # s
FAULT_TIME = 0.5  # s

NOISE = {
    "noise_pos": 0.01,
    "noise_vel": 0.02,
    "noise_euler": 0.005,
    "noise_omega": 0.02,
    "noise_q": 0.005,
    "noise_dq": 0.02,
}

FAULTS: dict[str, dict] = {
    "payload": {"payload": {"mass": 0.5, "time": FAULT_TIME}},
    "gust": {"wind": {"mean": [2.0, 0.0, 0.0], "gust_std": [3.0, 3.0, 1.0], "gust_time_constant": 0.3}},
    "rotor-30%": {"rotor_failures": [{"rotor": 0, "fraction": 0.3, "time": FAULT_TIME}]},
    "sensor-noise": {},
    "rotor-lost": {"rotor_failures": [{"rotor": 0, "fraction": 1.0, "time": FAULT_TIME}]},
}


def _scenario(fault: str):
    return scenario_from_dict(
        {
            "name": f"fault-{fault}",
            "duration": DURATION,
            "initial": {"pos": [0.0, 0.0, 1.0]},
            "uav": {"z": {"offset": 1.0}},
            "joints": {"amplitude": 0.33, "period": 1.0, "signs": [1, -1, 1], "start": 0.25},
            "disturbances": FAULTS[fault],
        }
    )


_built: dict = {}


def _controller(name: str, noisy: bool):
    cfg = load_config("paper", overrides={"sim": NOISE} if noisy else None)
    key = (name, noisy)
    if key not in _built:
        _built[key] = make_controller(name, cfg)
    return _built[key], cfg


def _trapezoid(t: np.ndarray, e: np.ndarray) -> float:
    total = 0.0
    for k in range(t.size - 1):
        total += 0.5 * (abs(e[k]) + abs(e[k + 1])) * (t[k + 1] - t[k])
    return total


@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("controller", controller_names())
def test_a_fault_gives_a_complete_consistent_record(tmp_path, controller, fault):
    cascade, cfg = _controller(controller, fault == "sensor-noise")
    rec = run(_scenario(fault), cascade, cfg, seed=3, name=controller)
    status, meta, t = rec.status, rec.meta, rec.t
    dt = meta.control_dt_s
    # Status and duration.
    assert status in set(ExitStatus)
    assert meta.duration_s == DURATION and meta.steps == t.size
    if status is ExitStatus.COMPLETE:
        assert meta.message == "" and t[-1] == pytest.approx(DURATION, abs=1e-12)
    else:
        assert meta.message and t[-1] <= DURATION + 1e-12, meta.message
        assert status is not ExitStatus.INTERRUPTED
    # The simulated part: evenly sampled, every signal as long as the time axis.
    np.testing.assert_allclose(t, dt * np.arange(t.size), rtol=0, atol=1e-12)
    assert set(rec.signals) == set(SIGNALS)
    assert all(v.shape[0] == t.size for v in rec.signals.values())
    if status is not ExitStatus.NAN:
        for key in ("state.pos", "state.euler", "state.q", "meas.pos", "ref.pos"):
            assert np.isfinite(rec[key]).all(), key
    # Metrics over exactly that part.
    m = compute_metrics(rec, cfg)
    assert m.status == status.value and m.duration_s == pytest.approx(t[-1] - t[0], abs=1e-12)
    for name, col in (("x", 0), ("y", 1), ("z", 2)):
        e = rec["state.pos"][:, col] - rec["ref.pos"][:, col]
        assert m.iae[name] == pytest.approx(_trapezoid(t, e), rel=1e-12, abs=1e-15)
    for i in range(cfg.uam.n_joints):
        e = rec["state.q"][:, i] - rec["ref.q"][:, i]
        assert m.iae[f"q{i + 1}"] == pytest.approx(_trapezoid(t, e), rel=1e-12, abs=1e-15)
    # Every metric is a finite number, or None where the controller has no such quantity (roll and pitch
    # of a controller without an attitude target).
    assert all(v is None or math.isfinite(v) for v in m.iae.values())
    # The record survives a save and load unchanged.
    save_record(rec, tmp_path)
    back = load_record(tmp_path)
    assert back.meta == meta and back.equal_signals(rec, ignore=())
