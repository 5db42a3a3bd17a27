"""The ERTF attitude loop's disturbance: the RNE reaction torque at the step's accelerations, or at
ω̇ = q̈ = 0 for the quasi-static variant, and at the thrust of the step."""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip.config import load_config
from aeromanip.controllers.baselines.ertf import make_ertf
from aeromanip.controllers.contracts import AttitudeTarget, CouplingSignals
from aeromanip.modelling import UAMModel
from aeromanip.types import State


@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


@pytest.mark.parametrize("accelerations", ["measured", "quasi-static"])
def test_attitude_offset_is_the_rne_torque_at_the_chosen_accelerations(cfg, accelerations):
    """Reference: an independent UAMModel's reaction torque at the same state and thrust, with the step's
    ω̇, q̈ (measured) or zeros (quasi-static), to 1e-12 N·m (the same RNE, evaluated twice). The two
    variants differ at these accelerations (by more than 1e-3 N·m), so the choice is visible."""
    n = cfg.uam.n_joints
    s = State.hover(n)
    s = State(
        pos=s.pos,
        vel=s.vel,
        euler=s.euler,
        omega=np.array([0.1, -0.2, 0.05]),
        q=s.q + 0.3,
        dq=np.full(n, 0.4),
    )
    sig = CouplingSignals(
        f_z=55.0, domega=np.array([2.0, -1.0, 0.5]), ddq=np.full(n, 3.0), ddq_ref=np.zeros(n)
    )
    z = np.zeros(3)
    target = AttitudeTarget(euler=z, omega=z, domega=z)
    cascade = make_ertf(cfg, accelerations=accelerations)
    cascade.reset()
    _, info = cascade.attitude(0.0, s, target, sig)
    model = UAMModel(cfg.uam, coupling="exact")
    measured = model.reaction_wrench(s, sig.ddq, sig.domega, sig.f_z)[1]
    quasi_static = model.reaction_wrench(s, np.zeros(n), np.zeros(3), sig.f_z)[1]
    assert np.max(np.abs(measured - quasi_static)) > 1e-3
    expected = quasi_static if accelerations == "quasi-static" else measured
    np.testing.assert_allclose(info.details["input_offset"], expected, rtol=0, atol=1e-12)
