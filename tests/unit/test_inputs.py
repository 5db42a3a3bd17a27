"""Inputs: the validated constructor and the one for arrays a controller owns."""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import Inputs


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
