"""Where the attitude tube's containment misses come from, and what the plant integrator changes.

Produces the figures of docs/controllers.md ("Where the remaining misses are") and docs/plant.md
(RK4 against implicitfast). Prints JSON:

  integrator        {controller: {state: [IAE RK4, IAE implicitfast]}}: paper-s1, 40 s, seed 0
  containment       {scenario: ...}: lpv-mpc, 40 s, seed 0: containment, misses, misses within 0.25 s
                    after a joint-reference step, per-axis outside fractions, median |q̈| (backward
                    differences of the measured q̇) at misses and hits, the share of misses with a
                    saturated arm torque or a flagged parameter rate, the arm's one-step q̇1 prediction
                    error (median, p99)
  ddq_error         {value: {containment, attitude statuses}}: paper-s1 with controller.tube.ddq_error
  wrench_mode       {scenario: containment}: the plant without rotors or motor lag
  zoh_arm           {scenario: {containment, dq1 error}}: the arm model discretised exactly (matrix
                    exponential of the frozen LPV model) instead of the symplectic step (an experiment:
                    the arm loop's model is replaced for this run only)
  terminal_region   {input_fraction: design terminal note}: the attitude terminal-set design

Usage: python benchmarks/tube_diagnostics.py [--duration 40] [--only SECTION ...]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import scipy.linalg

from aeromanip import load_config
from aeromanip.controllers.attitude import attitude_design
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run
from aeromanip.metrics import compute_metrics
from aeromanip.modelling import UAMModel
from aeromanip.modelling.lpv import ArmLPV, inverse

SECTIONS = ("integrator", "containment", "ddq_error", "wrench_mode", "zoh_arm", "terminal_region")
STATES = ("x", "y", "z", "phi", "theta", "psi", "q1", "q2", "q3")


def _containment(rec) -> float:
    ins = rec["tube.attitude.inside"]
    return float(ins[np.isfinite(ins)].mean())


def _arm_error(rec) -> list[float]:
    """Median and p99 of |q̇1 − q̇̃1(1|k−1)|, rad/s: the arm's one-step prediction error of joint 1."""
    nom = rec["tube.arm.nominal"]
    ok = np.isfinite(nom[:, 0])
    n = rec["meas.q"].shape[1]
    err = np.abs(rec["meas.dq"][ok, 0] - nom[ok, n])
    return [round(float(v), 4) for v in np.percentile(err, [50, 99])]


def integrator(duration: float) -> dict:
    out = {}
    for ctrl in ("geometric", "lpv-mpc", "ertf"):
        iae = {}
        for integ in ("RK4", "implicitfast"):
            cfg = load_config("paper", overrides={"sim": {"integrator": integ}})
            iae[integ] = compute_metrics(run("paper-s1", ctrl, cfg, duration=duration, seed=0), cfg).iae
        out[ctrl] = {k: [round(iae["RK4"][k], 4), round(iae["implicitfast"][k], 4)] for k in STATES}
    return out


def containment(duration: float) -> dict:
    cfg = load_config("paper")
    out = {}
    for sc in ("paper-s1", "paper-s2"):
        rec = run(sc, "lpv-mpc", cfg, duration=duration, seed=0)
        t, ins = rec["t"], rec["tube.attitude.inside"]
        ok = np.isfinite(ins)
        miss = ok & (ins < 0.5)
        steps = t[1:][np.any(np.abs(np.diff(rec["ref.q"], axis=0)) > 1e-9, axis=1)]
        near = t < 0.1
        for ts in steps:
            near |= (t >= ts - 1e-9) & (t < ts + 0.25)
        nom, lo, hi = rec["tube.attitude.nominal"], rec["tube.attitude.lo"], rec["tube.attitude.hi"]
        outside = (np.abs(rec["meas.omega"] - nom) > 0.5 * (hi - lo)) & ok[:, None]
        ddq = np.abs(np.gradient(rec["meas.dq"], rec["t"], axis=0)).max(axis=1)
        sat = (np.abs(rec["cmd.tau_arm"]) >= 0.998 * cfg.uam.arm.torque_limits).any(axis=1)
        flagged = rec["rate.attitude.exceeded"] > 0.5
        out[sc] = {
            "containment": round(_containment(rec), 4),
            "samples": int(ok.sum()),
            "misses": int(miss.sum()),
            "joint_steps": int(len(steps)),
            "misses_within_0.25_s_of_a_step": int((miss & near).sum()),
            "outside_fraction_p_q_r": [round(float(v), 4) for v in outside.sum(axis=0) / ok.sum()],
            "median_abs_ddq_at_miss_hit": [
                round(float(np.median(ddq[miss])), 2),
                round(float(np.median(ddq[ok & ~miss])), 2),
            ],
            "arm_saturated_share_at_miss_all": [
                round(float(sat[miss].mean()), 3),
                round(float(sat[ok].mean()), 3),
            ],
            "rate_flag_share_at_miss_all": [
                round(float(flagged[miss].mean()), 3),
                round(float(flagged[ok].mean()), 3),
            ],
            "arm_dq1_error_median_p99": _arm_error(rec),
        }
    return out


def ddq_error(duration: float) -> dict:
    out = {}
    for value in (10.0, 30.0, 56.0):
        cfg = load_config("paper", overrides={"controller": {"tube": {"ddq_error": value}}})
        rec = run("paper-s1", "lpv-mpc", cfg, duration=duration, seed=0)
        statuses = compute_metrics(rec, cfg).statuses["attitude"]
        out[str(value)] = {"containment": round(_containment(rec), 4), "attitude_statuses": statuses}
    return out


def wrench_mode(duration: float) -> dict:
    cfg = load_config("paper", overrides={"sim": {"mode": "wrench"}})
    return {
        sc: round(_containment(run(sc, "lpv-mpc", cfg, duration=duration, seed=0)), 4)
        for sc in ("paper-s1", "paper-s2")
    }


def zoh_arm(duration: float) -> dict:
    cfg = load_config("paper")
    cascade = make_controller("lpv-mpc", cfg)
    params = cascade.arm._params

    def exact(s, domega, f_z):  # the frozen LPV model of (39), discretised exactly under a held input
        a = params.model.arm_terms(s, domega, f_z)
        n = a.M.shape[0]
        P3 = inverse(a.M)
        P1, P2 = -P3 @ a.C, -P3 @ a.Q
        Ac = np.zeros((3 * n, 3 * n))
        Ac[:n, n : 2 * n] = np.eye(n)
        Ac[n : 2 * n, :n], Ac[n : 2 * n, n : 2 * n], Ac[n : 2 * n, 2 * n :] = P2, P1, P3
        E = scipy.linalg.expm(Ac * params.dt)
        phi = np.concatenate([P2.ravel(), P1.ravel(), P3.ravel()])
        return ArmLPV(A=E[: 2 * n, : 2 * n], B=E[: 2 * n, 2 * n :], phi=phi, T=a.T)

    params.lpv = exact
    out = {}
    for sc in ("paper-s1", "paper-s2"):
        rec = run(sc, cascade, cfg, duration=duration, seed=0)
        out[sc] = {"containment": round(_containment(rec), 4), "arm_dq1_error_median_p99": _arm_error(rec)}
    return out


def terminal_region(duration: float) -> dict:
    out = {}
    for frac in (0.5, 0.8, 1.0):
        cfg = load_config("paper", overrides={"controller": {"tube": {"input_fraction": frac}}})
        d = attitude_design(cfg, UAMModel(cfg.uam, "paper"))
        out[str(frac)] = {"robust": d.terminal_robust, "note": d.report.get("terminal_note", "")}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    args = ap.parse_args()
    print(json.dumps({name: globals()[name](args.duration) for name in args.only}, indent=2))


if __name__ == "__main__":
    main()
