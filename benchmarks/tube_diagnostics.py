"""Where the attitude tube's containment misses come from, and the measurements behind the tube's settings.

Produces the figures of docs/controllers.md and docs/plant.md (RK4 against implicitfast). Prints JSON:

  integrator        {controller: {state: [IAE RK4, IAE implicitfast]}}: paper-s1, 40 s, seed 0
  containment       {scenario: ...}: lpv-mpc, 40 s, seed 0: containment, misses, misses within 0.25 s
                    after a joint-reference step, per-axis outside fractions, median |q̈| (differences of
                    the measured q̇) at misses and hits, the arm's one-step q̇ prediction error per joint
                    (median, p99), the error of the rotor torque the attitude's lag model assumed against
                    the plant's (p99, max per axis, N·m), the misses per axis that follow a period whose
                    commanded torque the allocation cut by > 1e-3 N·m, and the count of such periods
  ablation          {variant: {run: containment, θ IAE}}: lpv-mpc with and without the rotor-lag model
                    and the settle step, on paper-s1 15 s, paper-s1 and paper-s2 40 s
  attitude_gain     {K_η: {controller: {scenario: ...}}}: lpv-mpc(-nolag), ertf at controller.attitude_gain
                    6, 8, 10, 12: peak-to-peak pitch error over [2, 5) s of paper-s1 (the arm at rest),
                    IAE of x, z, θ, q1, containment, over 40 s
  ancillary         {scale: {scenario: attitude statuses, K's ω diagonal with and without the lag state}}:
                    controller.attitude.ancillary_R_scale 1 and 4
  corners           {check_samples: ...}: the arm design with 0 and the default check samples: the largest
                    spectral radius of A_K at 500 random q-corners of the envelope, the share of 1000
                    fresh uniform envelope samples at which (49) fails, the gain's α
  rate_margin       {margin: {scenario: joint-rate violations}}: controller.arm_rate_margin 0 and 1
  wrench_mode       {scenario: containment}: lpv-mpc-nolag on the plant without rotors or motor lag
  exact_allocation  {controller.exact_allocation: {scenario: containment, IAE of φ, θ, ψ, periods whose
                    commanded yaw torque the allocation cut by > 1e-3 N·m}}: lpv-mpc, 40 s, seed 0
  offset_errors     {scenario: {domega | ddq_qp | ddq_settled: per axis/joint p50, p99, max of the error,
                    share of steps above the assumed bound, the bound}}: lpv-mpc, seed 0: the ω̇ the arm's T
                    is evaluated at (controller.tube.domega_error), the q̈ of the attitude QP's τ̄ and of
                    the settle step (ddq_error), against the period's mean from the measured ω and q̇
  terminal_region   {design: robust, rows, Chebyshev radius of X_f, box of its disturbance (the
                    input-offset error), design note, whether X_f holds over the envelope samples, box of
                    the residual disturbance that covers them, its note}: the attitude (with and
                    without the rotor lag) and arm terminal sets
  envelope          {design: {set: [violations, worst margin]}}: X_f, and the set invariant on the hull of
                    its family's loops alone (9, or as many as the design grew it to), at 1000 fresh
                    uniform envelope samples (seed 1): samples at which A_K(θ) X_f ⊕ W leaves X_f, and
                    the largest max_r (F_r A_K(θ) v + h_W(F_r) − f_r) over the vertices v of X_f; for a
                    computed-torque terminal law, X_f under A_cl, the samples' largest |A_K(θ) − A_cl|
                    and the largest |K_f(θ) x| on X_f over the samples, per input, relative to its share
  terminal_law      {law: robust, rows, Chebyshev radius, P_source, ||P||, design s, note}: the arm's
                    terminal set for the ancillary K and for the computed-torque law with joint-rate
                    weights 100, 10 and 1, and with 10 at 95 % of the input share, each designed afresh
  terminal_box      {scenario: {loop: rows of X_f, periods, periods whose terminal error x~(N) - r lies
                    in the box the compiled terminal check tries first (inner_box of the rows' own
                    offsets, or of the 10 % floor where the step tightened), the two boxes' half-widths}}:
                    lpv-mpc, seed 0

Usage: python benchmarks/tube_diagnostics.py [--duration 40] [--only SECTION ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
from scipy.spatial import HalfspaceIntersection

from aeromanip import load_config
from aeromanip.controllers.actuators import hover_torque_box
from aeromanip.controllers.arm import ArmParameters, arm_design, symplectic_parameters
from aeromanip.controllers.arm import design as arm_design_module
from aeromanip.controllers.attitude import AttitudeParameters, attitude_design, attitude_lag, lag_theta
from aeromanip.controllers.envelope import envelope_signals, envelope_state
from aeromanip.controllers.lpv_mpc import make_lpv_mpc
from aeromanip.controllers.tube import design as tube_module
from aeromanip.experiment import run
from aeromanip.metrics import compute_metrics
from aeromanip.metrics.tracking import tube_containment
from aeromanip.modelling import UAMModel
from aeromanip.plant.allocation import Allocator
from aeromanip.sets import HPolytope

SECTIONS = (
    "integrator",
    "containment",
    "ablation",
    "attitude_gain",
    "ancillary",
    "corners",
    "rate_margin",
    "wrench_mode",
    "exact_allocation",
    "offset_errors",
    "terminal_region",
    "envelope",
    "terminal_law",
    "terminal_box",
)
STATES = ("x", "y", "z", "phi", "theta", "psi", "q1", "q2", "q3")
SCENARIOS = ("paper-s1", "paper-s2")


def _containment(rec) -> float:
    return round(tube_containment(rec)["attitude_containment"], 4)


def _arm_error(rec) -> list[list[float]]:
    """Median and p99 of |q̇_j − q̇̃_j(1|k−1)| per joint, rad/s: the arm's one-step prediction error."""
    nom = rec["tube.arm.nominal"]
    ok = np.isfinite(nom[:, 0])
    n = rec["meas.q"].shape[1]
    err = np.abs(rec["meas.dq"][ok] - nom[ok, n:])
    return np.round(np.percentile(err, [50, 99], axis=0), 4).tolist()


def _allocation_cuts(rec, allocator: Allocator) -> np.ndarray:
    """(K, 3) how much of each period's commanded torque the allocation gave up (rotors saturated), N·m."""
    return np.array(
        [allocator.allocate(f, tau)[1].wrench_error[1:] for f, tau in zip(rec["cmd.f_z"], rec["cmd.tau"])]
    )


def _joint_steps(rec) -> np.ndarray:
    """Times of the joint-reference steps, s."""
    return rec["t"][1:][np.any(np.abs(np.diff(rec["ref.q"], axis=0)) > 1e-9, axis=1)]


def integrator(duration: float) -> dict:
    out = {}
    for ctrl in ("geometric", "lpv-mpc", "ertf"):
        iae = {}
        for integ in ("RK4", "implicitfast"):
            cfg = load_config("paper", overrides={"sim": {"integrator": integ}})
            iae[integ] = compute_metrics(run("paper-s1", ctrl, cfg, duration=duration, seed=0), cfg).iae
        out[ctrl] = {k: [round(iae["RK4"][k], 4), round(iae["implicitfast"][k], 4)] for k in STATES}
    return out


class _LagEstimates:
    """The lpv-mpc attitude loop, keeping the rotor torque its lag model assumed at each step."""

    def __init__(self, loop):
        self._loop, self.values = loop, []

    def __getattr__(self, name):
        return getattr(self._loop, name)

    def reset(self) -> None:
        self._loop.reset()
        self.values.clear()

    def __call__(self, *args):
        out = self._loop(*args)
        self.values.append(self._loop._tau_act.copy())
        return out


def containment(duration: float) -> dict:
    cfg = load_config("paper")
    allocator = Allocator(cfg.uam.uav.rotors)
    out = {}
    for sc in SCENARIOS:
        cascade = make_lpv_mpc(cfg)
        cascade.attitude = estimates = _LagEstimates(cascade.attitude)
        rec = run(sc, cascade, cfg, duration=duration, seed=0, name="lpv-mpc")
        est = np.array(estimates.values)
        lag_error = np.abs(est - rec["applied.tau"][: len(est)])
        t, ins = rec["t"], rec["tube.attitude.inside"]
        ok = np.isfinite(ins)
        miss = ok & (ins < 0.5)
        near = t < 0.1
        for ts in _joint_steps(rec):
            near |= (t >= ts - 1e-9) & (t < ts + 0.25)
        nom, lo, hi = rec["tube.attitude.nominal"], rec["tube.attitude.lo"], rec["tube.attitude.hi"]
        outside = (np.abs(rec["meas.omega"] - nom) > 0.5 * (hi - lo)) & ok[:, None]
        ddq = np.abs(np.gradient(rec["meas.dq"], rec["t"], axis=0)).max(axis=1)
        # Periods whose commanded torque the allocation cut, per axis, by > 1e-3 N·m.
        cut = _allocation_cuts(rec, allocator)
        after_cut = np.vstack([np.zeros((1, 3), bool), np.abs(cut[:-1]) > 1e-3])
        out[sc] = {
            "containment": _containment(rec),
            "samples": int(ok.sum()),
            "misses": int(miss.sum()),
            "joint_steps": int(len(_joint_steps(rec))),
            "misses_within_0.25_s_of_a_step": int((miss & near).sum()),
            "outside_fraction_p_q_r": [round(float(v), 4) for v in outside.sum(axis=0) / ok.sum()],
            "median_abs_ddq_at_miss_hit": [
                round(float(np.median(ddq[miss])), 2) if miss.any() else None,
                round(float(np.median(ddq[ok & ~miss])), 2),
            ],
            "misses_after_an_allocation_cut_p_q_r": (outside & after_cut).sum(axis=0).tolist(),
            "allocation_cut_periods_p_q_r": (after_cut & ok[:, None]).sum(axis=0).tolist(),
            "arm_dq_error_median_p99": _arm_error(rec),
            "lag_model_torque_error_p99_max": np.round(
                [np.percentile(lag_error, 99, axis=0), lag_error.max(axis=0)], 3
            ).tolist(),
        }
    return out


def ablation(duration: float) -> dict:
    cfg = load_config("paper")
    variants = {
        "lag+settle (lpv-mpc)": {},
        "lag only": {"settle": False},
        "settle only (lpv-mpc-nolag)": {"actuator_lag": False},
        "neither": {"actuator_lag": False, "settle": False},
    }
    out = {}
    for name, kw in variants.items():
        out[name] = {}
        for sc, dur in (("paper-s1", 15.0), ("paper-s1", duration), ("paper-s2", duration)):
            rec = run(sc, make_lpv_mpc(cfg, **kw), cfg, duration=dur, seed=0, name="lpv-mpc")
            iae = compute_metrics(rec, cfg).iae
            out[name][f"{sc} {dur:g} s"] = {
                "containment": _containment(rec),
                "iae_theta": round(iae["theta"], 3),
            }
    return out


def attitude_gain(duration: float) -> dict:
    out = {}
    for gain in (6.0, 8.0, 10.0, 12.0):
        cfg = load_config("paper", overrides={"controller": {"attitude_gain": gain}})
        out[str(gain)] = {}
        for ctrl in ("lpv-mpc", "lpv-mpc-nolag", "ertf"):
            res = {}
            for sc in SCENARIOS:
                rec = run(sc, ctrl, cfg, duration=duration, seed=0)
                m = compute_metrics(rec, cfg).to_json()
                t = rec["t"]
                rest = (t >= 2.0) & (t < 5.0)
                err = rec["state.euler"][rest, 1] - rec["target.euler"][rest, 1]
                res[sc] = {
                    "status": rec.meta.status,
                    "pitch_error_p2p_2_5_s": round(float(np.ptp(err)), 4),
                    "iae": {k: round(m["iae"][k], 3) for k in ("x", "z", "theta", "q1")},
                    "containment": m["tube"]["attitude_containment"] if m.get("tube") else None,
                }
            out[str(gain)][ctrl] = res
    return out


def ancillary(duration: float) -> dict:
    out = {}
    for scale in (1.0, 4.0):
        cfg = load_config("paper", overrides={"controller": {"attitude": {"ancillary_R_scale": scale}}})
        model = UAMModel(cfg.uam, "paper")
        res = {
            sc: compute_metrics(run(sc, "lpv-mpc", cfg, duration=duration, seed=0), cfg).statuses["attitude"]
            for sc in SCENARIOS
        }
        # The ancillary gain's ω diagonal, with the lag state and without it.
        for name, lag in (("K_omega_diag_lag", attitude_lag(cfg)), ("K_omega_diag_nolag", None)):
            res[name] = np.round(np.diag(attitude_design(cfg, model, lag=lag).tube.K[:, :3]), 2).tolist()
        out[str(scale)] = res
    return out


def corners(duration: float) -> dict:
    out = {}
    default = load_config("paper").controller.tube.check_samples
    for count in (0, default):
        cfg = load_config("paper", overrides={"controller": {"tube": {"check_samples": count}}})
        model = UAMModel(cfg.uam, "paper")
        d = arm_design(cfg, model).tube
        env, c = cfg.controller.tube, cfg.controller.arm
        params = ArmParameters(model, float(c.dt), False)
        mg = model.uam.m_total * model.uam.gravity
        QK = np.diag(c.Q) + d.K.T @ np.diag(c.R) @ d.K
        rng = np.random.default_rng(7)
        radius, fails = 0.0, 0
        for k in range(1500):
            s = envelope_state(rng, model.n, env)
            if k < 500:  # q at a corner of the envelope, the rest uniform
                s = s.replace(q=env.q * rng.choice((-1.0, 1.0), model.n))
            dw = rng.uniform(-env.domega, env.domega, 3)
            f_z = float(rng.uniform(env.f_z[0] * mg, env.f_z[1] * mg))
            A, B = d.matrices(symplectic_parameters(params.lpv(s, dw, f_z).phi))
            AK = A + B @ d.K
            if k < 500:
                radius = max(radius, float(np.abs(np.linalg.eigvals(AK)).max()))
            else:
                L = AK.T @ d.P @ AK - d.P + QK
                fails += bool(np.linalg.eigvalsh(0.5 * (L + L.T)).max() > 1e-9 * np.linalg.norm(d.P, 2))
        out[str(count)] = {
            "stability_degree": d.report["stability_degree"],
            "P_source": d.P_source,
            "q_corner_spectral_radius_max": round(radius, 4),
            "definition1_fail_share_fresh": fails / 1000,
        }
    return out


def rate_margin(duration: float) -> dict:
    out = {}
    for margin in (0.0, 1.0):
        cfg = load_config("paper", overrides={"controller": {"arm_rate_margin": margin}})
        res = {}
        for sc in SCENARIOS:
            m = compute_metrics(run(sc, "lpv-mpc", cfg, duration=duration, seed=0), cfg).to_json()
            res[sc] = {k: round(v, 3) for k, v in m["constraint_violations"].items() if v}
        out[str(margin)] = res
    return out


def wrench_mode(duration: float) -> dict:
    cfg = load_config("paper", overrides={"sim": {"mode": "wrench"}})
    return {sc: _containment(run(sc, "lpv-mpc-nolag", cfg, duration=duration, seed=0)) for sc in SCENARIOS}


def offset_errors(duration: float) -> dict:
    """Errors of the accelerations the input offsets are evaluated at, against the period's actual mean."""
    cfg = load_config("paper")
    env = cfg.controller.tube
    out = {}
    for sc in SCENARIOS:
        cascade = make_lpv_mpc(cfg)
        arm, att = cascade.arm, cascade.attitude
        logs: dict[str, list] = {"domega": [], "ddq_qp": [], "ddq_settled": []}

        def logged(source, log):
            def wrapped():
                value = source()
                log.append(value.copy())
                return value

            return wrapped

        arm.domega_source = logged(arm.domega_source, logs["domega"])
        att.ddq_source = logged(att.ddq_source, logs["ddq_qp"])
        arm.current_ddq = logged(arm.current_ddq, logs["ddq_settled"])
        rec = run(sc, cascade, cfg, duration=duration, seed=0, name="lpv-mpc")
        dt = float(rec["t"][1] - rec["t"][0])
        ddq = np.diff(rec["meas.dq"], axis=0) / dt
        actual = {"domega": np.diff(rec["meas.omega"], axis=0) / dt, "ddq_qp": ddq, "ddq_settled": ddq}
        bound = {"domega": env.domega_error, "ddq_qp": env.ddq_error, "ddq_settled": env.ddq_error}
        res = {}
        for key, values in logs.items():
            k = min(len(values), len(actual[key]))
            err = np.abs(np.array(values[:k]) - actual[key][:k])
            res[key] = {
                "p50_p99_max": np.round(np.percentile(err, [50, 99, 100], axis=0), 2).tolist(),
                "share_above_bound": np.round((err > bound[key]).mean(axis=0), 4).tolist(),
                "bound": bound[key],
            }
        out[sc] = res
    return out


def exact_allocation(duration: float) -> dict:
    out = {}
    for flag in (False, True):
        cfg = load_config("paper", overrides={"controller": {"exact_allocation": flag}})
        allocator = Allocator(cfg.uam.uav.rotors)
        runs = {}
        for sc in SCENARIOS:
            rec = run(sc, "lpv-mpc", cfg, duration=duration, seed=0)
            iae = compute_metrics(rec, cfg).iae
            cut = _allocation_cuts(rec, allocator)[:, 2]
            runs[sc] = {
                "containment": _containment(rec),
                "iae_phi_theta_psi": [round(iae[k], 4) for k in ("phi", "theta", "psi")],
                "yaw_cut_periods": int(np.sum(np.abs(cut) > 1e-3)),
            }
        out[f"exact_allocation={str(flag).lower()}"] = runs
    return out


def terminal_region(duration: float) -> dict:
    cfg = load_config("paper")
    model = UAMModel(cfg.uam, "paper")
    designs = {
        "attitude": attitude_design(cfg, model).tube,
        "attitude_lag": attitude_design(cfg, model, lag=attitude_lag(cfg)).tube,
        "arm": arm_design(cfg, model).tube,
    }
    return {
        name: {
            "robust": d.terminal_robust,
            "rows": d.X_f.n_rows,
            "chebyshev_radius": round(float(d.X_f.chebyshev_ball()[1]), 4),
            "w_terminal_box": np.round(d.W_terminal.interval_hull(), 4).tolist(),
            "note": d.report.get("terminal_note", ""),
            "envelope": d.terminal_envelope,
            "residual_box": np.round(d.report["terminal_residual_box"], 4).tolist(),
            "envelope_note": d.report["terminal_envelope_note"],
        }
        for name, d in designs.items()
    }


def _terminal_designs(cfg, model) -> dict:
    """The three designs of ``terminal_region`` with what the checks below need: a θ sampler
    ``thetas(rng, corner)`` of the design's envelope and the actuator box."""
    n, env = model.n, cfg.controller.tube
    f_hover = model.uam.m_total * model.uam.gravity
    att, lag = AttitudeParameters(model), attitude_lag(cfg)
    arm_params = ArmParameters(model, float(cfg.controller.arm.dt), False)
    zero_n, zero3 = np.zeros(n), np.zeros(3)

    def attitude_theta(rng, corner=False):
        return att.theta(envelope_state(rng, n, env, corner), zero_n, zero3, f_hover)

    def arm_theta(rng, corner=False):
        return symplectic_parameters(arm_params.lpv(*envelope_signals(rng, n, env, f_hover, corner)).phi)

    tau_max = hover_torque_box(model.uam.uav.rotors, f_hover)
    return {
        "attitude": (attitude_design(cfg, model).tube, attitude_theta, tau_max),
        "attitude_lag": (
            attitude_design(cfg, model, lag=lag).tube,
            lambda rng, corner=False: lag_theta(attitude_theta(rng, corner)),
            tau_max,
        ),
        "arm": (arm_design(cfg, model).tube, arm_theta, np.asarray(model.uam.arm.torque_limits, float)),
    }


def _closed_loops(d, thetas) -> np.ndarray:
    """The terminal law's closed loops A(θ) + B(θ) K_f(θ) (K_f = K unless the design's law is matched)."""
    return np.array([d.terminal_closed_loop(th) for th in thetas])


def _invariance(X_f: HPolytope, W, AKs: np.ndarray, block: int = 2000) -> list:
    """[samples at which A_K X_f ⊕ W leaves X_f (1e-9), worst margin] over the vertices of X_f (Qhull; a
    block of vertices at a time)."""
    V = HalfspaceIntersection(np.hstack([X_f.F, -X_f.f[:, None]]), X_f.chebyshev_ball()[0]).intersections
    slack = X_f.f - (0.0 if W is None else W.support(X_f.F))
    margin = np.array(
        [
            (
                np.max(
                    [(X_f.F @ A @ V[i : i + block].T).max(axis=1) for i in range(0, len(V), block)], axis=0
                )
                - slack
            )
            for A in AKs
        ]
    ).max(axis=1)
    return [int((margin > 1e-9).sum()), round(float(margin.max()), 4)]


def envelope(duration: float) -> dict:
    cfg = load_config("paper")
    out = {}
    for name, (d, theta, u_max) in _terminal_designs(cfg, UAMModel(cfg.uam, "paper")).items():
        rng = np.random.default_rng(1)
        thetas = [theta(rng) for _ in range(1000)]
        AKs = _closed_loops(d, thetas)
        W = d.W_terminal if d.terminal_robust else None
        if d.terminal_loop is not None:  # matched law: every loop is A_cl up to round-off
            # The input share is imposed at the design's samples only: its largest use on X_f here.
            V = d.X_f._vertex_view().points
            u_f = cfg.controller.tube.input_fraction * u_max
            use = np.max([np.abs(d.terminal_gain(th) @ V.T).max(axis=1) for th in thetas], axis=0)
            out[name] = {
                "X_f under A_cl": _invariance(d.X_f, W, d.terminal_loop[None]),
                "largest |A_K(θ) - A_cl| at the samples": float(np.abs(AKs - d.terminal_loop).max()),
                "largest |K_f(θ) x| on X_f / input share, per input": np.round(use / u_f, 4).tolist(),
            }
            continue
        res = {"X_f": _invariance(d.X_f, W, AKs)}
        if d.terminal_envelope:  # X_f shrank: the hull set of its family alone, for comparison
            X, U_K = tube_module.terminal_constraints(d.x_env, d.K, u_max, cfg.controller.tube.input_fraction)
            hull_set, _, _ = tube_module._terminal_set(d.vertices, d.W_terminal, X, U_K)
            res[f"hull of the {d.vertices.shape[0]} loops"] = _invariance(hull_set, W, AKs)
        out[name] = res
    return out


def terminal_law(duration: float) -> dict:
    """The arm's terminal set for the ancillary K (no computed torque) and for the computed-torque law
    with joint-rate weights 100 (Table II's), 10 (`paper`'s) and 1, and with 10 at 95 % of the input share
    (``controller.tube.input_fraction``), each designed afresh (uncached)."""
    cfg = load_config("paper")
    model = UAMModel(cfg.uam, "paper")
    out = {}
    share = cfg.controller.tube.input_fraction
    for weight, fraction in (
        (None, share),
        (100.0, share),
        (10.0, share),
        (1.0, share),
        (10.0, 0.95 * share),
    ):
        arm = dataclasses.replace(cfg.controller.arm, terminal_rate_weight=weight)
        tube = dataclasses.replace(cfg.controller.tube, input_fraction=fraction)
        c = dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller, arm=arm, tube=tube))
        t0 = time.perf_counter()
        d = arm_design_module._arm_design(c, model, False)  # afresh: design_s is the cold design time
        name = "ancillary K" if weight is None else f"computed torque, rate weight {weight:g}"
        out[name + ("" if fraction == share else f", {fraction / share:.0%} of the input share")] = {
            "robust": d.terminal_robust,
            "rows": d.X_f.n_rows,
            "chebyshev_radius": round(float(d.X_f.chebyshev_ball()[1]), 4),
            "P_source": d.P_source,
            "P_norm": float(f"{np.linalg.norm(d.P, 2):.4g}"),
            "design_s": round(time.perf_counter() - t0, 1),
            "note": d.report["terminal_note"],
        }
    return out


def terminal_box(duration: float) -> dict:
    """How often the compiled terminal check stops at its inner box: ``lpv-mpc``, both scenarios, seed 0.
    The box test is repeated here on the error the check wrote (``term_e``) and the step's tightening."""
    cfg = load_config("paper")
    out = {}
    for scenario in SCENARIOS:
        cascade = make_lpv_mpc(cfg)
        counts = {}
        for name in ("attitude", "arm"):
            mpc = getattr(cascade, name).mpc
            keep = mpc._fused._keep  # the compiled step's constants and work arrays
            tally = counts[name] = {"rows": int(keep["Ff"].shape[0]), "periods": 0, "inside_box": 0}
            complete = mpc.complete

            def counted(flags, call_time_s, mpc=mpc, keep=keep, tally=tally, complete=complete):
                step = complete(flags, call_time_s)
                box = keep["box_tight"] if mpc._terminal_tight else keep["box_own"]
                tally["periods"] += 1
                tally["inside_box"] += bool(np.all(np.abs(keep["term_e"]) <= box))
                return step

            mpc.complete = counted
            tally["box_own"] = [float(f"{h:.4g}") for h in keep["box_own"]]
            tally["box_tight"] = [float(f"{h:.4g}") for h in keep["box_tight"]]
        run(scenario, cascade, cfg, duration=duration, seed=0)
        out[scenario] = counts
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    args = ap.parse_args()
    print(json.dumps({name: globals()[name](args.duration) for name in args.only}, indent=2))


if __name__ == "__main__":
    main()
