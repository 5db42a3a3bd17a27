"""Tracking, constraint and timing metrics of a record (DESIGN.md §7, Table III).

Errors are of the true state against the reference: position against the scenario's ζ_r, attitude against
the outer loop's attitude target η_r (the reference the attitude loop is asked to track; yaw wrapped to
(−π, π]), joints against q_r. Integrals use the trapezoidal rule on the record's sample times.

A metric a controller has no data for is None (``null`` in ``metrics.json``), never 0: the attitude errors
of a controller without an attitude target (the whole-body NMPC), the tilt of an LMPC force it does not
plan, tube containment without a tube.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from aeromanip.experiment.records import LOOPS, Record
from aeromanip.params import Config

__all__ = [
    "iae",
    "rmse",
    "max_abs",
    "tracking_errors",
    "TimingStats",
    "ConstraintViolations",
    "Metrics",
    "compute_metrics",
    "SOLVED_STATUSES",
]

#: Loop statuses of a problem solved as posed: the MPCs' "ok"; the NMPC's "converged" and "budget" (its
#: fixed iteration budget spent, the plan improved but not to tolerance). Every other status is infeasible.
SOLVED_STATUSES = ("ok", "converged", "budget")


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


def has_attitude_target(record: Record) -> bool:
    """Whether the controller of ``record`` gave an attitude target (at some sample)."""
    return bool(np.isfinite(record["target.euler"]).any())


def tracking_errors(record: Record) -> dict[str, np.ndarray]:
    """Error signals (K,) per state: x, y, z (m), phi, theta, psi (rad), q1..qn (rad).

    Samples where the attitude target is undefined (the sample that ended a run) are dropped from the
    attitude errors by setting them to 0. A record without any attitude target has no phi, theta, psi.
    """
    pos = record["state.pos"] - record["ref.pos"]
    q = record["state.q"] - record["ref.q"]
    out = {"x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}
    if has_attitude_target(record):
        eta = record["state.euler"] - record["target.euler"]
        eta[:, 2] = np.remainder(eta[:, 2] + math.pi, 2.0 * math.pi) - math.pi
        eta = np.nan_to_num(eta, nan=0.0)
        out |= {"phi": eta[:, 0], "theta": eta[:, 1], "psi": eta[:, 2]}
    out |= {f"q{i + 1}": q[:, i] for i in range(q.shape[1])}
    return out


_ATTITUDE = ("phi", "theta", "psi")


def _per_state(errs: Mapping[str, np.ndarray], fn) -> dict[str, float | None]:
    """``fn`` of each error signal, in Table III's order; None for the attitude a record lacks."""
    out: dict[str, float | None] = {k: float(fn(errs[k])) for k in ("x", "y", "z")}
    out |= {k: (float(fn(errs[k])) if k in errs else None) for k in _ATTITUDE}
    out |= {k: float(fn(e)) for k, e in errs.items() if k not in out}
    return out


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

    iae : per state, ∫|e| dt (m·s or rad·s).  rmse, max_error : per state (m or rad). None where the
    controller has no data for the state's error (phi, theta, psi without an attitude target).
    control_step : wall time of the whole cascade call.  loops : per loop ("outer", "attitude", "arm").
    real_time_factor : simulated / wall time of the closed loop.
    fallbacks : loop steps that fell back.  infeasible : loop steps whose problem could not be solved as
    posed (status not in :data:`SOLVED_STATUSES`: the tube MPC's "tube_clamped" (tightened sets empty,
    nominal problem solved instead) and "no_terminal", the LMPC's softened velocity bounds, every fallback).
    statuses : per loop, how many steps ended with each status.
    constraints : violations.  duration_s : simulated time.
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
    tube: Mapping[str, float] | None = None
    rate_bound_exceeded: Mapping[str, int] | None = None
    offset_bound_exceeded: Mapping[str, int] | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``metrics.json`` document."""
        step = asdict(self.control_step)
        return {
            "status": self.status,
            "scenario": self.scenario,
            "controller": self.controller,
            "duration_s": self.duration_s,
            "iae": dict(self.iae),
            "rmse": dict(self.rmse),
            "max_error": dict(self.max_error),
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
            **({"tube": dict(self.tube)} if self.tube else {}),
            **({"rate_bound_exceeded": dict(self.rate_bound_exceeded)} if self.rate_bound_exceeded else {}),
            **(
                {"offset_bound_exceeded": dict(self.offset_bound_exceeded)}
                if self.offset_bound_exceeded
                else {}
            ),
        }


def tube_containment(record: Record) -> dict[str, float] | None:
    """Fraction of the samples with a tube prediction where the actual state lay inside it, per loop.

    Keys ``attitude_containment`` and ``arm_containment``; None for a record without tube data.
    """
    out = {}
    for lp in ("attitude", "arm"):
        name = f"tube.{lp}.inside"
        if name not in record.signals:
            continue
        v = record[name]
        v = v[np.isfinite(v)]
        if v.size:
            out[f"{lp}_containment"] = float(v.mean())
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
    """All metrics of ``record``; ``cfg`` is the configuration it ran with (constraint limits)."""
    t = record.t
    errs = tracking_errors(record)
    loops = [lp for lp in LOOPS if f"status.{lp}" in record.signals]  # records older than a loop lack it
    runs = {lp: record[f"status.{lp}"] != "" for lp in loops}
    fb = {lp: int(record[f"fallback.{lp}"].sum()) for lp in loops}
    inf = {lp: int((~np.isin(record[f"status.{lp}"], SOLVED_STATUSES) & runs[lp]).sum()) for lp in loops}
    statuses = {}
    for lp in loops:
        names, counts = np.unique(record[f"status.{lp}"][runs[lp]], return_counts=True)
        statuses[lp] = {str(k): int(c) for k, c in zip(names, counts, strict=True)}
    return Metrics(
        status=record.meta.status,
        scenario=record.meta.scenario,
        controller=record.meta.controller,
        iae=_per_state(errs, lambda e: iae(t, e)),
        rmse=_per_state(errs, lambda e: rmse(t, e)),
        max_error=_per_state(errs, max_abs),
        control_step=TimingStats.of(record["time.step"]),
        loops={lp: TimingStats.of(record[f"time.{lp}"]) for lp in loops},
        real_time_factor=float(record.meta.real_time_factor),
        fallbacks=sum(fb.values()),
        infeasible=sum(inf.values()),
        fallbacks_by_loop=fb,
        infeasible_by_loop=inf,
        statuses=statuses,
        constraints=constraint_violations(record, cfg),
        duration_s=float(t[-1] - t[0]) if t.size else 0.0,
        tube=tube_containment(record),
        rate_bound_exceeded=bound_exceedances(record, "rate"),
        offset_bound_exceeded=bound_exceedances(record, "offset"),
    )
