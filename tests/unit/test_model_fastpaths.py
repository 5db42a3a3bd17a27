"""The model's partial evaluations return exactly (bit for bit) what the full ones return."""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import State
from aeromanip.modelling import UAMModel
from aeromanip.modelling.codegen import leading_source
from conftest import OTHER_ARMS, config_with_arm


@pytest.mark.parametrize("coupling", ["paper", "exact"])
@pytest.mark.parametrize("arm", ["paper", "xy2-offset"])
def test_arm_mcg_and_force_terms_equal_full_evaluation(arm, coupling, paper_cfg):
    cfg = paper_cfg if arm == "paper" else config_with_arm(OTHER_ARMS[arm])
    model = UAMModel(cfg.uam, coupling)
    n = cfg.uam.n_joints
    rng = np.random.default_rng(5)
    for _ in range(100):
        s = State(
            pos=rng.normal(size=3),
            vel=rng.normal(size=3),
            euler=rng.uniform(-1, 1, 3),
            omega=rng.normal(size=3),
            q=rng.uniform(-2, 2, n),
            dq=3 * rng.normal(size=n),
        )
        domega, ddq, f_z = rng.normal(size=3), rng.normal(size=n), rng.uniform(0, 90)
        full = model.arm_terms(s, domega, f_z)
        M, C, G = model.arm_mcg(s, domega, f_z)
        assert np.array_equal(M, full.M) and np.array_equal(C, full.C) and np.array_equal(G, full.G)
        r = model.reaction(s, ddq, domega, f_z)
        M_f, f_bar = model.reaction_force_terms(s, ddq, domega)
        assert np.array_equal(M_f, r.M_f) and np.array_equal(f_bar, r.f_bar)


def test_leading_source_rejects_other_functions():
    def f(a):
        return a

    with pytest.raises(ValueError, match="returned list"):
        leading_source(f, 1, "g")
