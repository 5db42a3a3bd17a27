"""Tracking, constraint, certificate and timing metrics of a record (Table III and beyond).

Errors are of the true state against the reference. The *task* metrics are the ones every controller
shares: position against the scenario's ζ_r, yaw against ψ_r (wrapped to (−π, π]), joints against q_r,
and the end effector against the position that the reference pose (ζ_r, level, ψ_r) and the reference
joint angles put it at. Roll and pitch are measured against the cascade's own outer-loop target η_r, a
*diagnostic* of its inner loop (a controller without such a target has none: NaN in the record, null in
``metrics.json``). Integrals use the trapezoidal rule on the record's sample times.

Certificates: a tube loop's containment counts only the samples whose tube was imposed at the step that
predicted it (status ``ok`` or ``no_terminal``: the tightened sets were in the problem); a loop clamped at
more than half of its steps reports no containment. ``envelope_exceeded`` counts the loop steps whose
scheduling signals left the envelope the designs are certified over (``[controller.tube]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from aeromanip.experiment.records import LOOPS, Record
from aeromanip.modelling.kinematics import end_effector_position
from aeromanip.params import Config

__all__ = [
    "iae",
    "rmse",
    "max_abs",
    "tracking_errors",
    "TASK_STATES",
    "DIAGNOSTIC_STATES",
    "end_effector_error",
    "tube_containment",
    "envelope_exceedances",
    "TUBE_IMPOSED",
    "TimingStats",
    "ConstraintViolations",
    "Metrics",
    "compute_metrics",
]


def iae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of |e| dt by the trapezoidal rule. t : (K,) s; e : (K,) or (K, m). Returns () or (m,)."""
    a = np.abs(np.asarray(e, dtype=float))
    if t.size < 2:
        return np.zeros(a.shape[1:])
    dt = np.diff(t).reshape((-1,) + (1,) * (a.ndim - 1))
    return (0.5 * (a[1:] + a[:-1]) * dt).sum(axis=0)


def rmse(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Root mean square over time, sqrt(∫e² dt / T) (trapezoidal). Returns () or (m,)."""
    e = np.asarray(e, dtype=float)
    if t.size < 2:
        return np.abs(e[0]) if e.shape[0] else np.zeros(e.shape[1:])
    dt = np.diff(t).reshape((-1,) + (1,) * (e.ndim - 1))
    return np.sqrt((0.5 * (e[1:] ** 2 + e[:-1] ** 2) * dt).sum(axis=0) / (t[-1] - t[0]))


def max_abs(e: np.ndarray) -> np.ndarray:
    """max |e| over time. Returns () or (m,)."""
    e = np.abs(np.asarray(e, dtype=float))
    return e.max(axis=0) if e.shape[0] else np.zeros(e.shape[1:])


#: Task metrics every controller shares (the headline ranking), besides the end effector's.
TASK_STATES = ("x", "y", "z", "psi")
#: Errors against a cascade's own outer-loop target: diagnostics of its inner loop.
DIAGNOSTIC_STATES = ("phi", "theta")


def tracking_errors(record: Record) -> dict[str, np.ndarray]:
    """Error signals per state.

    Parameters
    ----------
    record : a run's record.

    Returns
    -------
    dict : (K,) errors x, y, z (m), phi, theta (rad, against the outer-loop target; NaN where there is
        none, e.g. the sample that ended a run), psi (rad, against ψ_r), q1..qn (rad).
    """
    pos = record["state.pos"] - record["ref.pos"]
    eta = record["state.euler"][:, :2] - record["target.euler"][:, :2]
    psi = record["state.euler"][:, 2] - record["ref.yaw"]
    psi = np.remainder(psi + math.pi, 2.0 * math.pi) - math.pi
    q = record["state.q"] - record["ref.q"]
    out = {"x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "phi": eta[:, 0], "theta": eta[:, 1], "psi": psi}
    out |= {f"q{i + 1}": q[:, i] for i in range(q.shape[1])}
    return out


def end_effector_error(record: Record, cfg: Config) -> np.ndarray:
    """Distance of the end effector from where the reference puts it, per sample.

    The reference position is the forward kinematics of the reference pose (ζ_r, level, ψ_r) and the
    reference joint angles q_r.

    Parameters
    ----------
    record : a run's record.
    cfg : the configuration it ran with (arm geometry).

    Returns
    -------
    numpy.ndarray : (K,) |p_ee − p_ee,r|, m.
    """
    uam = cfg.uam
    actual = end_effector_position(uam, record["state.pos"], record["state.euler"], record["state.q"])
    yaw = record["ref.yaw"]
    level = np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), yaw])
    wanted = end_effector_position(uam, record["ref.pos"], level, record["ref.q"])
    return np.linalg.norm(actual - wanted, axis=1)


def _integrals(t: np.ndarray, e: np.ndarray) -> tuple[float, float, float]:
    """IAE, RMSE and max |e| over the finite samples of ``e`` (NaN for none)."""
    ok = np.isfinite(e)
    if not ok.any():
        return math.nan, math.nan, math.nan
    if not ok.all():  # a diagnostic undefined at some samples (the one that ended a run)
        t, e = t[ok], e[ok]
    return float(iae(t, e)), float(rmse(t, e)), float(max_abs(e))


@dataclass(frozen=True)
class TimingStats:
    """Wall time of one loop's steps, ms: median, 99th percentile, max; ``count`` steps."""

    median: float
    p99: float
    max: float
    count: int

    @classmethod
    def of(cls, seconds: np.ndarray) -> TimingStats:
        s = np.asarray(seconds, dtype=float)
        s = s[np.isfinite(s)] * 1e3
        if s.size == 0:
            return cls(median=math.nan, p99=math.nan, max=math.nan, count=0)
        return cls(
            median=float(np.median(s)), p99=float(np.percentile(s, 99)), max=float(s.max()), count=int(s.size)
        )


@dataclass(frozen=True)
class ConstraintViolations:
    """Samples (count) where a constraint of the configuration was exceeded, and by how much (max excess).

    velocity : |ζ̇_i| > vel_max (m/s).  tilt : tilt of the LMPC force u* above tilt_max (rad); None (and
    its excess None) for a controller that plans no such force.
    joint_angle : q outside [q_min, q_max] (rad).  joint_rate : |q̇| > dq_max (rad/s).
    joint_torque : commanded |τ_arm| above the torque limit (N·m; the plant clips it).
    """

    velocity: int
    velocity_max_excess: float
    tilt: int | None
    tilt_max_excess: float | None
    joint_angle: int
    joint_angle_max_excess: float
    joint_rate: int
    joint_rate_max_excess: float
    joint_torque: int
    joint_torque_max_excess: float


def _excess(x: np.ndarray, bound: np.ndarray | float) -> tuple[int, float]:
    ex = np.nan_to_num(np.abs(x) - bound, nan=0.0)
    ex = ex.reshape(ex.shape[0], -1).max(axis=1) if ex.ndim > 1 else ex
    bad = ex > 1e-9
    return int(bad.sum()), float(ex[bad].max()) if bad.any() else 0.0


def constraint_violations(record: Record, cfg: Config) -> ConstraintViolations:
    """Count constraint violations of ``record`` against the limits of ``cfg``."""
    links = cfg.uam.arm.links
    tr = cfg.controller.translation
    v_n, v_x = _excess(record["state.vel"], tr.vel_max)
    u = record["cmd.u_star"]
    t_n, t_x = None, None
    if np.isfinite(u).any():
        tilt = np.arctan2(np.hypot(u[:, 0], u[:, 1]), u[:, 2])
        t_n, t_x = _excess(tilt, tr.tilt_max)
    q = record["state.q"]
    lo = np.array([lk.q_min for lk in links])
    hi = np.array([lk.q_max for lk in links])
    q_ex = np.maximum(q - hi, lo - q)
    qa_n, qa_x = _excess(np.maximum(q_ex, 0.0), 0.0)
    qr_n, qr_x = _excess(record["state.dq"], np.array([lk.dq_max for lk in links]))
    tq_n, tq_x = _excess(record["cmd.tau_arm"], cfg.uam.arm.torque_limits)
    return ConstraintViolations(
        velocity=v_n,
        velocity_max_excess=v_x,
        tilt=t_n,
        tilt_max_excess=t_x,
        joint_angle=qa_n,
        joint_angle_max_excess=qa_x,
        joint_rate=qr_n,
        joint_rate_max_excess=qr_x,
        joint_torque=tq_n,
        joint_torque_max_excess=tq_x,
    )


@dataclass(frozen=True)
class Metrics:
    """Metrics of one run (``to_json`` gives the ``metrics.json`` shape).

    Parameters
    ----------
    status : the run's exit status.
    scenario, controller : names.
    iae : per state, ∫|e| dt (m·s or rad·s; None where a diagnostic does not exist).
    rmse, max_error : per state (m or rad).
    end_effector : ``iae`` (m·s), ``rmse`` (m), ``max`` (m) of the end effector's distance from its
        reference position.
    control_step : wall time of the whole controller call.
    loops : per loop ("outer", "attitude", "arm").
    real_time_factor : simulated / wall time of the closed loop.
    fallbacks : loop steps that fell back (their QP failed: infeasible or not solved).
    infeasible : loop steps whose QP failed (the fallbacks; other outcomes are counted by status).
    fallbacks_by_loop, infeasible_by_loop : the same per loop.
    statuses : per loop, how many steps ended with each status.
    constraints : violations.
    duration_s : simulated time, s.
    tube : containment per tube loop (:func:`tube_containment`), None without tubes.
    rate_bound_exceeded : steps whose measured parameter change left the assumed bound, per loop.
    offset_bound_exceeded : periods whose acceleration left the input offset's error bound, per loop.
    envelope_exceeded : steps whose scheduling signals left the certified envelope, per loop.
    """

    status: str
    scenario: str
    controller: str
    iae: Mapping[str, float | None]
    rmse: Mapping[str, float | None]
    max_error: Mapping[str, float | None]
    control_step: TimingStats
    loops: Mapping[str, TimingStats]
    real_time_factor: float
    fallbacks: int
    infeasible: int
    fallbacks_by_loop: Mapping[str, int]
    infeasible_by_loop: Mapping[str, int]
    statuses: Mapping[str, Mapping[str, int]]
    constraints: ConstraintViolations
    duration_s: float
    end_effector: Mapping[str, float] | None = None
    tube: Mapping[str, Any] | None = None
    rate_bound_exceeded: Mapping[str, int] | None = None
    offset_bound_exceeded: Mapping[str, int] | None = None
    envelope_exceeded: Mapping[str, int] | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``metrics.json`` document (NaN as null)."""
        step = asdict(self.control_step)
        doc = {
            "status": self.status,
            "scenario": self.scenario,
            "controller": self.controller,
            "duration_s": self.duration_s,
            "iae": dict(self.iae),
            "rmse": dict(self.rmse),
            "max_error": dict(self.max_error),
            "end_effector": dict(self.end_effector) if self.end_effector else None,
            "timing": {
                "control_step_ms": {k: step[k] for k in ("median", "p99", "max")},
                "loops_ms": {k: asdict(v) for k, v in self.loops.items()},
                "real_time_factor": self.real_time_factor,
            },
            "fallbacks": self.fallbacks,
            "infeasible": self.infeasible,
            "fallbacks_by_loop": dict(self.fallbacks_by_loop),
            "infeasible_by_loop": dict(self.infeasible_by_loop),
            "statuses": {lp: dict(v) for lp, v in self.statuses.items()},
            "constraint_violations": asdict(self.constraints),
            "tube": dict(self.tube) if self.tube else None,
            "rate_bound_exceeded": dict(self.rate_bound_exceeded) if self.rate_bound_exceeded else None,
            "offset_bound_exceeded": dict(self.offset_bound_exceeded) if self.offset_bound_exceeded else None,
            "envelope_exceeded": dict(self.envelope_exceeded) if self.envelope_exceeded else None,
        }
        return _nan_to_none(doc)


def _finite_or_none(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _nan_to_none(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    return x


#: Loop statuses at which the tightened sets were in the problem: the tube was imposed.
TUBE_IMPOSED = ("ok", "no_terminal")


def tube_containment(record: Record) -> dict[str, Any] | None:
    """How often the measured state lay in the tube predicted for it, per tube loop.

    A sample counts only when the step that predicted it imposed the tube (its status is in
    :data:`TUBE_IMPOSED`); a loop whose tube was clamped at more than half of its steps has no containment.

    Parameters
    ----------
    record : a run's record.

    Returns
    -------
    dict or None : per loop with tube data, ``{loop}_containment`` (fraction, or None when clamped at
        more than half of its steps), ``{loop}_imposed`` (samples counted) and ``{loop}_clamped`` (steps
        with status ``tube_clamped``); None for a record without tube data.
    """
    out: dict[str, Any] = {}
    for lp in ("attitude", "arm"):
        name = f"tube.{lp}.inside"
        if name not in record.signals or not np.isfinite(record[name]).any():
            continue
        status = record[f"status.{lp}"]
        steps = np.flatnonzero(status != "")
        inside = record[name][steps[1:]]  # each predicted at the loop step before it
        imposed = np.isin(status[steps[:-1]], TUBE_IMPOSED) & np.isfinite(inside)
        clamped = int((status[steps] == "tube_clamped").sum())
        counted = int(imposed.sum())
        share = float(inside[imposed].mean()) if counted else None
        out[f"{lp}_containment"] = None if clamped > 0.5 * steps.size else share
        out[f"{lp}_imposed"] = counted
        out[f"{lp}_clamped"] = clamped
    return out or None


def envelope_exceedances(record: Record, cfg: Config) -> dict[str, int] | None:
    """Loop steps whose scheduling signals left the certified envelope, per tube loop.

    Attitude: |ω_i| > ``omega``, |q_i| > ``q``, |q̇_i| > ``dq``; arm: those and |ω̇_i| > ``domega`` (the
    backward-difference estimate) or f_z outside ``f_z`` · m_total g (``[controller.tube]``). The
    measured signals are used: they are what the loops schedule on.

    Parameters
    ----------
    record : a run's record.
    cfg : the configuration it ran with (the envelope).

    Returns
    -------
    dict or None : steps per loop with a tube design (a rate monitor in the record); None if none.
    """
    env = cfg.controller.tube
    w, q, dq = record["meas.omega"], record["meas.q"], record["meas.dq"]
    outside = (np.abs(w) > env.omega).any(axis=1) | (np.abs(q) > env.q).any(axis=1)
    outside |= (np.abs(dq) > env.dq).any(axis=1)
    f_total = cfg.uam.m_total * cfg.uam.gravity
    f_z = record["cmd.f_z"]
    arm = outside | (np.abs(record["signals.domega"]) > env.domega).any(axis=1)
    arm |= (f_z < env.f_z[0] * f_total) | (f_z > env.f_z[1] * f_total)
    out = {}
    for lp, bad in (("attitude", outside), ("arm", arm)):
        name = f"rate.{lp}.exceeded"
        if name not in record.signals or not np.isfinite(record[name]).any():
            continue
        runs = record[f"status.{lp}"] != ""
        out[lp] = int((bad & runs).sum())
    return out or None


def bound_exceedances(record: Record, signal: str) -> dict[str, int] | None:
    """Steps at which a loop's assumed bound was exceeded, per loop, from ``{signal}.{loop}.exceeded``
    (None: no data). ``"rate"``: the measured parameter change left Δθ̄; ``"offset"``: the period's
    acceleration left the input offset's error bound."""
    out = {}
    for lp in ("attitude", "arm"):
        name = f"{signal}.{lp}.exceeded"
        if name in record.signals:
            v = record[name]
            v = v[np.isfinite(v)]
            if v.size:
                out[lp] = int(v.sum())
    return out or None


def compute_metrics(record: Record, cfg: Config) -> Metrics:
    """All metrics of ``record``.

    Parameters
    ----------
    record : a run's record.
    cfg : the configuration it ran with (constraint limits, envelope, arm geometry).

    Returns
    -------
    Metrics : the metrics.
    """
    t = record.t
    errs = tracking_errors(record)
    loops = [lp for lp in LOOPS if f"status.{lp}" in record.signals]  # records older than a loop lack it
    runs = {lp: record[f"status.{lp}"] != "" for lp in loops}
    fb = {lp: int(record[f"fallback.{lp}"].sum()) for lp in loops}
    statuses = {}
    for lp in loops:
        names, counts = np.unique(record[f"status.{lp}"][runs[lp]], return_counts=True)
        statuses[lp] = {str(k): int(c) for k, c in zip(names, counts, strict=True)}
    stats = {k: _integrals(t, e) for k, e in errs.items()}
    ee = _integrals(t, end_effector_error(record, cfg))
    return Metrics(
        status=record.meta.status,
        scenario=record.meta.scenario,
        controller=record.meta.controller,
        iae={k: _finite_or_none(v[0]) for k, v in stats.items()},
        rmse={k: _finite_or_none(v[1]) for k, v in stats.items()},
        max_error={k: _finite_or_none(v[2]) for k, v in stats.items()},
        end_effector={"iae": ee[0], "rmse": ee[1], "max": ee[2]},
        control_step=TimingStats.of(record["time.step"]),
        loops={lp: TimingStats.of(record[f"time.{lp}"]) for lp in loops},
        real_time_factor=float(record.meta.real_time_factor),
        fallbacks=sum(fb.values()),
        infeasible=sum(fb.values()),
        fallbacks_by_loop=fb,
        infeasible_by_loop=dict(fb),
        statuses=statuses,
        constraints=constraint_violations(record, cfg),
        duration_s=float(t[-1] - t[0]) if t.size else 0.0,
        tube=tube_containment(record),
        rate_bound_exceeded=bound_exceedances(record, "rate"),
        offset_bound_exceeded=bound_exceedances(record, "offset"),
        envelope_exceeded=envelope_exceedances(record, cfg),
    )
