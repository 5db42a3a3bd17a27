"""The golden record of the regression test: 5 s of ``paper-s1`` with ``lpv-mpc``, seed 0.

Regenerate (after a change that is meant to alter the closed loop) with::

    .venv/bin/python tests/regression/golden.py

and commit ``tests/golden/lpv-mpc_paper-s1_5s.npz`` with a message saying why it changed.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from aeromanip import load_config
from aeromanip.experiment import run

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "lpv-mpc_paper-s1_5s.npz"
SCENARIO, CONTROLLER, DURATION, SEED = "paper-s1", "lpv-mpc", 5.0, 0
#: Signals compared: the closed loop's states and commands (timings are machine-dependent).
SIGNALS = (
    "t",
    "state.pos",
    "state.vel",
    "state.euler",
    "state.omega",
    "state.q",
    "state.dq",
    "cmd.f_z",
    "cmd.tau",
    "cmd.tau_arm",
)


def golden_signals() -> dict[str, np.ndarray]:
    """The compared signals of a fresh run."""
    record = run(SCENARIO, CONTROLLER, load_config("paper"), duration=DURATION, seed=SEED)
    return {k: np.asarray(record[k], dtype=float) for k in SIGNALS}


def main() -> int:
    sig = golden_signals()
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=GOLDEN.parent, suffix=".npz")
    os.close(fd)
    np.savez_compressed(tmp, **{k.replace(".", "__"): v for k, v in sig.items()})
    os.replace(tmp, GOLDEN)
    print(f"wrote {GOLDEN} ({len(sig['t'])} samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
