"""The ``geometric`` baseline completes ``paper-s1`` on the MuJoCo plant with bounded error.

Measured (paper config, RK4 plant, seed 0, this machine): 10 s — IAE x, y, z = 0.427, 0.018, 0.089 m·s,
max |e_x| = 0.105 m, |e| at 10 s < 0.02 m; 40 s — IAE 0.508, 0.029, 0.108 m·s, max |e_x| = 0.105 m,
final |e| < 1 mm; joints settle to < 1e-3 rad between steps.

Why it is bounded: the only large error is the start-up transient. The reference starts at the UAM's
position but moving (ẋ_r(0) = 1.5 ω = 0.47 m/s) while the UAM is at rest; the LMPC closes that velocity
gap at its acceleration limit in about 0.5 s, which leaves a position lag of about v₀ × 0.25 s ≈ 0.12 m.
Afterwards the reference is smooth (|ẍ_r| <= 0.15 m/s²) and the LMPC's Δu formulation (integral action)
removes the steady lag; the arm steps are rejected by the RNE reaction feedforward and the attitude
loop. The bounds below leave ~2x margin on the measured values.
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import load_config
from aeromanip.experiment import ExitStatus, run
from aeromanip.metrics import compute_metrics


def _check(duration, iae_bound, final_bound):
    cfg = load_config("paper")
    rec = run("paper-s1", "geometric", cfg, duration=duration, seed=0)
    assert rec.status is ExitStatus.COMPLETE, rec.meta.message
    m = compute_metrics(rec, cfg)
    e = rec["state.pos"] - rec["ref.pos"]
    assert np.abs(e).max() < 0.2  # measured 0.105 m (start-up transient, see the module docstring)
    assert np.linalg.norm(e[-1]) < final_bound
    for axis, bound in zip("xyz", iae_bound, strict=True):
        assert m.iae[axis] < bound, (axis, m.iae[axis])
    # Joints: settled between steps (0.1 s before each switch), measured < 1e-3 rad.
    t = rec.t
    for ts in np.arange(7.4, duration, 2.5):
        k = int(np.searchsorted(t, ts))
        assert np.abs(rec["state.q"][k] - rec["ref.q"][k]).max() < 5e-3, ts
    assert m.fallbacks == 0 and m.infeasible == 0
    assert m.constraints.velocity == 0 and m.constraints.tilt == 0
    return m


def test_geometric_paper_s1_10s():
    _check(10.0, iae_bound=(0.9, 0.05, 0.2), final_bound=0.04)  # measured 0.427, 0.018, 0.089; 0.016 m


@pytest.mark.slow
def test_geometric_paper_s1_full_40s():
    _check(40.0, iae_bound=(1.0, 0.06, 0.22), final_bound=0.005)  # measured 0.508, 0.029, 0.108; < 1 mm
