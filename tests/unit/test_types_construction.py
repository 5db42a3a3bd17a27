"""Construction of the named types: Inputs validated or from a controller's own arrays, and records filled
without their dataclass __init__."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aeromanip import Inputs
from aeromanip.controllers.contracts import LoopInfo
from aeromanip.types import filled


def test_owned_inputs_equal_the_validated_ones_and_hold_the_arrays():
    tau, tau_arm = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -3.0])
    checked, owned = Inputs(f_z=52, tau=tau, tau_arm=tau_arm), Inputs.owned(52, tau, tau_arm)
    assert owned.f_z == checked.f_z == 52.0 and isinstance(owned.f_z, float)
    assert np.array_equal(owned.tau, checked.tau) and np.array_equal(owned.tau_arm, checked.tau_arm)
    assert owned.tau is tau and owned.tau_arm is tau_arm  # no copies
    with pytest.raises(ValueError, match="read-only"):
        tau[0] = 1.0  # the caller gave them up


def test_validated_inputs_reject_a_wrong_shape():
    with pytest.raises(ValueError, match="tau: expected 3 values, got 2"):
        Inputs(f_z=1.0, tau=[0.0, 0.0], tau_arm=[0.0])


def test_filled_record_equals_the_dataclass_and_stays_frozen():
    fields = {"solve_time_s": 1e-5, "status": "ok", "fallback": False, "details": {"x": 1}}
    made, init = filled(LoopInfo, **fields), LoopInfo(**fields)
    assert made == init and dataclasses.asdict(made) == fields
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.status = "changed"
