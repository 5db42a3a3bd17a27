"""How far the ``paper`` coupling is from ``exact`` away from hover (the numbers of docs/model.md).

Prints JSON with, for each set of 200 states, the median and max over states of the largest component of
|Δζ̈| (m/s², inertial), |Δω̇| (rad/s², body) and |Δq̈| (rad/s²), Δ = exact − paper forward dynamics under
the same inputs, and the median of the exact accelerations' largest components for scale:
  random      the states and inputs of tests/unit/test_model.py::test_paper_coupling_gap_away_from_hover
              (seed 7, scale 0.5: ω ~ N(0, 0.5²) rad/s, q ∈ [-1.5, 1.5] rad, q̇ ~ N(0, 1), f_z ∈ [20, 90] N)
  paper_s1    a paper-s1-like condition: every joint moving at 2 rad/s (random signs), body rates 0.5 rad/s
              per axis (random signs), q ∈ [-0.33, 0.33] rad, attitude within ±0.1 rad,
              f_z = m_total g (±10 %), small body torques, joint torques = gravity compensation + N(0, 0.1)
Usage: python benchmarks/coupling_gap.py
"""

from __future__ import annotations

import json

import numpy as np

from aeromanip import Inputs, State, load_config
from aeromanip.modelling import UAMModel


def _random_case(rng, n, exact):
    scale = 0.5
    s = State(
        pos=rng.normal(size=3),
        vel=scale * rng.normal(size=3),
        euler=rng.uniform(-0.8, 0.8, 3) * scale,
        omega=scale * rng.normal(size=3),
        q=rng.uniform(-1.5, 1.5, n),
        dq=2 * scale * rng.normal(size=n),
    )
    return s, Inputs(f_z=rng.uniform(20.0, 90.0), tau=rng.normal(size=3), tau_arm=rng.normal(size=n))


def _s1_case(rng, n, exact):
    uam = exact.uam
    signs = lambda k: rng.choice([-1.0, 1.0], k)  # noqa: E731
    s = State(
        pos=rng.normal(size=3),
        vel=rng.normal(size=3),
        euler=rng.uniform(-0.1, 0.1, 3),
        omega=0.5 * signs(3),
        q=rng.uniform(-0.33, 0.33, n),
        dq=2.0 * signs(n),
    )
    f_z = uam.m_total * uam.gravity * rng.uniform(0.9, 1.1)
    G = exact.arm_terms(s, np.zeros(3), f_z).G
    return s, Inputs(f_z=f_z, tau=0.1 * rng.normal(size=3), tau_arm=G + 0.1 * rng.normal(size=n))


def _gaps(case, exact, paper, n, seed, count=200):
    rng = np.random.default_rng(seed)
    gaps, mags = [], []
    for _ in range(count):
        s, u = case(rng, n, exact)
        a, b = exact.forward_dynamics(s, u), paper.forward_dynamics(s, u)
        gaps.append(
            [np.abs(a.acc - b.acc).max(), np.abs(a.domega - b.domega).max(), np.abs(a.ddq - b.ddq).max()]
        )
        mags.append([np.abs(a.acc).max(), np.abs(a.domega).max(), np.abs(a.ddq).max()])
    gaps, mags = np.array(gaps), np.array(mags)
    out = {}
    for j, key in enumerate(("acc_m_s2", "domega_rad_s2", "ddq_rad_s2")):
        out[key] = {
            "median": float(np.median(gaps[:, j])),
            "max": float(gaps[:, j].max()),
            "exact_median_magnitude": float(np.median(mags[:, j])),
        }
    return out


def main() -> None:
    cfg = load_config("paper")
    exact, paper = UAMModel(cfg.uam, "exact"), UAMModel(cfg.uam, "paper")
    n = cfg.uam.n_joints
    out = {
        "random": _gaps(_random_case, exact, paper, n, seed=7),
        "paper_s1": _gaps(_s1_case, exact, paper, n, seed=11),
        "states": 200,
        "definition": "per state: max over components of |exact - paper|; then median / max over states",
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
