"""Regression: 5 s of paper-s1 with lpv-mpc reproduce the stored golden record.

Tolerance: 1e-6 absolute + 1e-6 relative per sample. The closed loop is deterministic on one machine
(seeded plant, no threads), so a run on the machine that wrote the file matches to the last bit; the
tolerance leaves room for a different BLAS or CPU rounding the small dense solves differently over
5 s of feedback. A deliberate change regenerates the file (see ``golden.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from golden import GOLDEN, SIGNALS, golden_signals


@pytest.fixture(scope="module")
def fresh():
    return golden_signals()


def test_lpv_mpc_reproduces_the_golden_record(fresh):
    if not GOLDEN.is_file():
        pytest.fail(f"golden record missing: run .venv/bin/python tests/regression/golden.py ({GOLDEN})")
    stored = np.load(GOLDEN)
    worst = (0.0, "", 0)
    for name in SIGNALS:
        a, b = fresh[name], stored[name.replace(".", "__")]
        assert a.shape == b.shape, f"{name}: shape {a.shape} != golden {b.shape}"
        excess = np.abs(a - b) - (1e-6 + 1e-6 * np.abs(b))
        k = int(np.argmax(excess.reshape(len(a), -1).max(axis=1)))
        d = float(np.abs(a - b).max())
        if excess.max() > 0 and d > worst[0]:
            worst = (d, name, k)
    assert worst[0] == 0.0, (
        f"largest difference {worst[0]:.3e} in {worst[1]} at sample {worst[2]} "
        f"(t = {fresh['t'][worst[2]]:.3f} s); tolerance 1e-6 abs + 1e-6 rel"
    )
