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
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from aeromanip.experiment.records import LOOPS, Record
from aeromanip.modelling.kinematics import end_effector_position
from aeromanip.params import Config

if TYPE_CHECKING:
    from aeromanip.experiment.stream import RecordFile

__all__ = [
    "iae",
    "rmse",
    "max_abs",
    "tracking_errors",
    "TASK_STATES",
    "task_terms",
    "task_cost",
    "DIAGNOSTIC_STATES",
    "end_effector_error",
    "tube_containment",
    "envelope_exceedances",
    "TUBE_IMPOSED",
    "TimingStats",
    "ConstraintViolations",
    "Metrics",
    "MetricsAccumulator",
    "compute_metrics",
]


def _trapezoid(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """∫a dt by the trapezoidal rule over (K,) times ``t`` (K >= 2) of (K,) or (K, m) samples ``a``."""
    dt = np.diff(t).reshape((-1,) + (1,) * (a.ndim - 1))
    return (0.5 * (a[1:] + a[:-1]) * dt).sum(axis=0)


def iae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of |e| dt by the trapezoidal rule.

    Parameters
    ----------
    t : numpy.ndarray
        (K,) sample times, s.
    e : numpy.ndarray
        (K,) or (K, m) errors.

    Returns
    -------
    numpy.ndarray
        () or (m,) the integrals (units of e times s).
    """
    a = np.abs(np.asarray(e, dtype=float))
    if t.size < 2:
        return np.zeros(a.shape[1:])
    return _trapezoid(t, a)


def rmse(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Root mean square over time, sqrt(∫e² dt / T) (trapezoidal).

    Parameters
    ----------
    t : numpy.ndarray
        (K,) sample times, s.
    e : numpy.ndarray
        (K,) or (K, m) errors.

    Returns
    -------
    numpy.ndarray
        () or (m,) the RMS values (units of e).
    """
    e = np.asarray(e, dtype=float)
    if t.size < 2:
        return np.abs(e[0]) if e.shape[0] else np.zeros(e.shape[1:])
    return np.sqrt(_trapezoid(t, e**2) / (t[-1] - t[0]))


def max_abs(e: np.ndarray) -> np.ndarray:
    """max |e| over time.

    Parameters
    ----------
    e : numpy.ndarray
        (K,) or (K, m) errors.

    Returns
    -------
    numpy.ndarray
        () or (m,) the largest magnitudes.
    """
    e = np.abs(np.asarray(e, dtype=float))
    return e.max(axis=0) if e.shape[0] else np.zeros(e.shape[1:])


#: Task metrics every controller shares (the headline ranking), besides the end effector's.
TASK_STATES = ("x", "y", "z", "psi")
#: Errors against a cascade's own outer-loop target: diagnostics of its inner loop.
DIAGNOSTIC_STATES = ("phi", "theta")


def _is_task_state(name: str) -> bool:
    return name in TASK_STATES or (name[:1] == "q" and name[1:].isdigit())


def task_terms(iae: Mapping[str, float | None], names: Iterable[str] | None = None) -> dict[str, float]:
    """The terms of the task cost: the IAE of x, y, z, ψ and every joint.

    Parameters
    ----------
    iae : mapping of str to float or None
        IAE per state (``metrics.json``'s ``iae``), m·s or rad·s.
    names : iterable of str or None, optional
        The metrics to take, in order; those that are not task states (roll, pitch, the end effector's
        ``"ee"``) are not terms. None: the task states of ``iae``, in its order.

    Returns
    -------
    dict of str to float
        IAE per task state, m·s or rad·s; NaN where ``iae`` has none.
    """
    names = iae if names is None else names
    return {k: math.nan if iae.get(k) is None else float(iae[k]) for k in names if _is_task_state(k)}


def task_cost(iae: Mapping[str, float | None], names: Iterable[str] | None = None) -> float:
    """The task cost J: the sum of the task IAE (x, y, z, ψ, every joint), in SI units as they are.

    Roll and pitch (errors against each cascade's own target) are not part of it, nor is the end
    effector's error (it is made of the same errors).

    Parameters
    ----------
    iae : mapping of str to float or None
        IAE per state (``metrics.json``'s ``iae``), m·s or rad·s.
    names : iterable of str or None, optional
        The metrics to sum (:func:`task_terms`); None: every task state of ``iae``.

    Returns
    -------
    float
        J, m·s and rad·s summed (exactly rounded, so independent of the order); NaN where a term is.
    """
    return math.fsum(task_terms(iae, names).values())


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


@dataclass(frozen=True)
class TimingStats:
    """Wall time of one loop's steps.

    Parameters
    ----------
    median : float
        Median, ms.
    p99 : float
        99th percentile, ms.
    max : float
        Largest, ms.
    count : int
        Steps timed.
    """

    median: float
    p99: float
    max: float
    count: int

    @classmethod
    def of(cls, seconds: np.ndarray) -> TimingStats:
        """The statistics of ``seconds`` (wall times, s; NaN where the loop did not run).

        Parameters
        ----------
        seconds : numpy.ndarray
            (K,) wall times, s.

        Returns
        -------
        TimingStats
            The statistics, ms (NaN and count 0 when nothing ran).
        """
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

    Parameters
    ----------
    velocity : int
        Samples with |ζ̇_i| > vel_max.
    velocity_max_excess : float
        Largest excess, m/s.
    tilt : int or None
        Samples with the tilt of the LMPC force u* above tilt_max; None for a controller that plans no
        such force.
    tilt_max_excess : float or None
        Largest excess, rad (None as ``tilt``).
    joint_angle : int
        Samples with q outside [q_min, q_max].
    joint_angle_max_excess : float
        Largest excess, rad.
    joint_rate : int
        Samples with |q̇| > dq_max.
    joint_rate_max_excess : float
        Largest excess, rad/s.
    joint_torque : int
        Samples with a commanded |τ_arm| above the torque limit (the plant clips it).
    joint_torque_max_excess : float
        Largest excess, N·m.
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


def _one_chunk(acc: Any, record: Record) -> Any:
    """What the accumulator ``acc`` (``add(chunk)``, ``result()``) gives for ``record`` as one chunk."""
    acc.add(record)
    return acc.result()


def _excess(x: np.ndarray, bound: np.ndarray | float) -> tuple[int, float]:
    ex = np.nan_to_num(np.abs(x) - bound, nan=0.0)
    ex = ex.reshape(ex.shape[0], -1).max(axis=1) if ex.ndim > 1 else ex
    bad = ex > 1e-9
    return int(bad.sum()), float(ex[bad].max()) if bad.any() else 0.0


class _Excess:
    """Count and max excess of :func:`_excess`, fed chunk by chunk."""

    def __init__(self) -> None:
        self.count, self.max = 0, 0.0

    def add(self, counted: tuple[int, float]) -> None:
        self.count += counted[0]
        self.max = max(self.max, counted[1])


class _ConstraintCounts:
    """:func:`constraint_violations` of a record fed one chunk of consecutive samples at a time.

    Parameters
    ----------
    cfg : the configuration the run used (its limits).
    """

    def __init__(self, cfg: Config):
        self.cfg = cfg
        kinds = ("velocity", "tilt", "joint_angle", "joint_rate", "joint_torque")
        self.excess = {k: _Excess() for k in kinds}
        self.any_tilt = False  # a controller that plans no force u* has no tilt to violate

    def add(self, chunk: Record) -> None:
        """Account for the samples of ``chunk`` (the next rows of the record)."""
        links = self.cfg.uam.arm.links
        tr = self.cfg.controller.translation
        self.excess["velocity"].add(_excess(chunk["state.vel"], tr.vel_max))
        u = chunk["cmd.u_star"]
        if np.isfinite(u).any():
            self.any_tilt = True
            tilt = np.arctan2(np.hypot(u[:, 0], u[:, 1]), u[:, 2])
            self.excess["tilt"].add(_excess(tilt, tr.tilt_max))
        q = chunk["state.q"]
        lo = np.array([lk.q_min for lk in links])
        hi = np.array([lk.q_max for lk in links])
        self.excess["joint_angle"].add(_excess(np.maximum(np.maximum(q - hi, lo - q), 0.0), 0.0))
        self.excess["joint_rate"].add(_excess(chunk["state.dq"], np.array([lk.dq_max for lk in links])))
        self.excess["joint_torque"].add(_excess(chunk["cmd.tau_arm"], self.cfg.uam.arm.torque_limits))

    def result(self) -> ConstraintViolations:
        """The violations of everything added."""
        x = self.excess
        return ConstraintViolations(
            velocity=x["velocity"].count,
            velocity_max_excess=x["velocity"].max,
            tilt=x["tilt"].count if self.any_tilt else None,
            tilt_max_excess=x["tilt"].max if self.any_tilt else None,
            joint_angle=x["joint_angle"].count,
            joint_angle_max_excess=x["joint_angle"].max,
            joint_rate=x["joint_rate"].count,
            joint_rate_max_excess=x["joint_rate"].max,
            joint_torque=x["joint_torque"].count,
            joint_torque_max_excess=x["joint_torque"].max,
        )


def constraint_violations(record: Record, cfg: Config) -> ConstraintViolations:
    """Count constraint violations of ``record`` against the limits of ``cfg``.

    Parameters
    ----------
    record : a run's record.
    cfg : the configuration it ran with (velocity, tilt, joint angle, rate and torque limits).

    Returns
    -------
    ConstraintViolations : samples over each limit and the largest excess.
    """
    return _one_chunk(_ConstraintCounts(cfg), record)


@dataclass(frozen=True)
class Metrics:
    """Metrics of one run (``to_json`` gives the ``metrics.json`` shape).

    Parameters
    ----------
    status : the run's exit status.
    scenario : the scenario's name.
    controller : the controller's name.
    iae : per state, ∫|e| dt (m·s or rad·s; None where a diagnostic does not exist).
    rmse : per state (m or rad).
    max_error : per state (m or rad).
    end_effector : ``iae`` (m·s), ``rmse`` (m), ``max`` (m) of the end effector's distance from its
        reference position.
    control_step : wall time of the whole controller call.
    loops : per loop ("outer", "attitude", "arm").
    real_time_factor : simulated / wall time of the closed loop.
    fallbacks : loop steps that fell back (their QP failed: infeasible or not solved).
    infeasible : loop steps whose QP failed (the fallbacks; other outcomes are counted by status).
    fallbacks_by_loop : fallbacks per loop.
    infeasible_by_loop : failed QPs per loop.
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


@dataclass
class _TubeCount:
    """Running counts of :func:`tube_containment` for one loop."""

    finite: bool = False
    prev: str | None = None  # status of the last loop step seen (it predicted the next step's sample)
    counted: int = 0
    inside: float = 0.0
    clamped: int = 0
    steps: int = 0


class _TubeContainment:
    """:func:`tube_containment` of a record fed one chunk of consecutive samples at a time; a loop step's
    prediction is checked at the next loop step, in the next chunk where the step ends one."""

    def __init__(self) -> None:
        self.loops: dict[str, _TubeCount] = {}

    def add(self, chunk: Record) -> None:
        """Account for the samples of ``chunk`` (the next rows of the record)."""
        for lp in ("attitude", "arm"):
            name = f"tube.{lp}.inside"
            if name not in chunk.signals:
                continue
            acc = self.loops.setdefault(lp, _TubeCount())
            acc.finite = acc.finite or bool(np.isfinite(chunk[name]).any())
            status = chunk[f"status.{lp}"]
            steps = np.flatnonzero(status != "")
            if steps.size == 0:
                continue
            st, inside = status[steps], chunk[name][steps]
            if acc.prev is None:  # the first loop step of the run predicts nothing that is recorded
                prev, inside = st[:-1], inside[1:]
            else:
                prev = np.concatenate(([acc.prev], st[:-1]))
            imposed = np.isin(prev, TUBE_IMPOSED) & np.isfinite(inside)
            acc.counted += int(imposed.sum())
            acc.inside += float(inside[imposed].sum())
            acc.clamped += int((st == "tube_clamped").sum())
            acc.steps += int(steps.size)
            acc.prev = str(st[-1])

    def result(self) -> dict[str, Any] | None:
        """The containment of everything added (:func:`tube_containment`'s form)."""
        out: dict[str, Any] = {}
        for lp, acc in self.loops.items():
            if not acc.finite:
                continue
            share = acc.inside / acc.counted if acc.counted else None
            out[f"{lp}_containment"] = None if acc.clamped > 0.5 * acc.steps else share
            out[f"{lp}_imposed"] = acc.counted
            out[f"{lp}_clamped"] = acc.clamped
        return out or None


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
    return _one_chunk(_TubeContainment(), record)


@dataclass
class _EnvelopeLoop:
    """Running counts of :func:`envelope_exceedances` for one loop."""

    finite: bool = False  # its rate monitor was seen with a value (the loop has a tube design)
    outside: int = 0  # loop steps outside the envelope


class _EnvelopeCount:
    """:func:`envelope_exceedances` of a record fed one chunk of consecutive samples at a time.

    Parameters
    ----------
    cfg : the configuration the run used (the envelope).
    """

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.loops: dict[str, _EnvelopeLoop] = {}

    def add(self, chunk: Record) -> None:
        """Account for the samples of ``chunk`` (the next rows of the record)."""
        env = self.cfg.controller.tube
        w, q, dq = chunk["meas.omega"], chunk["meas.q"], chunk["meas.dq"]
        outside = (np.abs(w) > env.omega).any(axis=1) | (np.abs(q) > env.q).any(axis=1)
        outside |= (np.abs(dq) > env.dq).any(axis=1)
        f_total = self.cfg.uam.m_total * self.cfg.uam.gravity
        f_z = chunk["cmd.f_z"]
        arm = outside | (np.abs(chunk["signals.domega"]) > env.domega).any(axis=1)
        arm |= (f_z < env.f_z[0] * f_total) | (f_z > env.f_z[1] * f_total)
        for lp, bad in (("attitude", outside), ("arm", arm)):
            name = f"rate.{lp}.exceeded"
            if name not in chunk.signals:
                continue
            acc = self.loops.setdefault(lp, _EnvelopeLoop())
            acc.finite = acc.finite or bool(np.isfinite(chunk[name]).any())
            acc.outside += int((bad & (chunk[f"status.{lp}"] != "")).sum())

    def result(self) -> dict[str, int] | None:
        """Steps outside the envelope per loop of everything added (:func:`envelope_exceedances`' form)."""
        return {lp: acc.outside for lp, acc in self.loops.items() if acc.finite} or None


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
    return _one_chunk(_EnvelopeCount(cfg), record)


class _BoundCount:
    """:func:`bound_exceedances` of a record fed one chunk of consecutive samples at a time.

    Parameters
    ----------
    signal : ``"rate"`` or ``"offset"``.
    """

    def __init__(self, signal: str):
        self.signal = signal
        self.loops: dict[str, int] = {}

    def add(self, chunk: Record) -> None:
        """Account for the samples of ``chunk`` (the next rows of the record)."""
        for lp in ("attitude", "arm"):
            name = f"{self.signal}.{lp}.exceeded"
            if name in chunk.signals:
                v = chunk[name]
                v = v[np.isfinite(v)]
                if v.size:
                    self.loops[lp] = self.loops.get(lp, 0) + int(v.sum())

    def result(self) -> dict[str, int] | None:
        """Steps per loop of everything added (:func:`bound_exceedances`' form)."""
        return dict(self.loops) or None


def bound_exceedances(record: Record, signal: str) -> dict[str, int] | None:
    """Steps at which a loop's assumed bound was exceeded, per loop, from ``{signal}.{loop}.exceeded``.

    Parameters
    ----------
    record : a run's record.
    signal : ``"rate"``: the measured parameter change left Δθ̄; ``"offset"``: the period's acceleration
        left the input offset's error bound.

    Returns
    -------
    dict or None : steps per loop; None where the record has no such data.
    """
    return _one_chunk(_BoundCount(signal), record)


class _Integral:
    """IAE, RMSE and max |e| of one error signal fed chunk by chunk, over its finite samples (a diagnostic
    is undefined at some: the sample that ended a run). The trapezoid across a chunk boundary joins the
    last finite sample of one chunk to the first of the next; with a single chunk these are
    :func:`iae`, :func:`rmse` and :func:`max_abs` of the finite samples."""

    def __init__(self) -> None:
        self.iae, self.sq, self.max = 0.0, 0.0, -math.inf
        self.first_t = self.last_t = self.first_e = self.last_e = math.nan
        self.count = 0

    def add(self, t: np.ndarray, e: np.ndarray) -> None:
        """Account for the next samples: (K,) times ``t``, s, and (K,) errors ``e``."""
        ok = np.isfinite(e)
        if not ok.all():
            t, e = t[ok], e[ok]
        if e.size == 0:
            return
        n = int(e.size)
        if self.count == 0:
            self.first_t, self.first_e = float(t[0]), float(e[0])
        else:
            t, e = np.concatenate(([self.last_t], t)), np.concatenate(([self.last_e], e))
        if t.size >= 2:
            self.iae += float(iae(t, e))
            self.sq += float(_trapezoid(t, e**2))
        self.max = max(self.max, float(max_abs(e)))
        self.count += n
        self.last_t, self.last_e = float(t[-1]), float(e[-1])

    def result(self) -> tuple[float, float, float]:
        """(IAE, RMSE, max |e|); NaN for a signal with no finite sample."""
        if self.count == 0:
            return math.nan, math.nan, math.nan
        if self.count < 2:
            return 0.0, abs(self.first_e), self.max
        return self.iae, float(np.sqrt(self.sq / (self.last_t - self.first_t))), self.max


class MetricsAccumulator:
    """The metrics of a record fed one chunk of consecutive samples at a time.

    Memory is independent of the run's length except for the timing quantiles, which
    :meth:`result` computes from one column at a time (``column(name)``, 8 bytes per sample). One chunk
    holding the whole record gives exactly the numbers of :func:`tube_containment`,
    :func:`envelope_exceedances`, :func:`bound_exceedances` and :func:`constraint_violations` (each is
    one chunk of the same accumulator); more chunks agree to round-off (the integrals sum per chunk).

    Parameters
    ----------
    cfg : the configuration the run used (constraint limits, envelope, arm geometry).
    """

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.errors: dict[str, _Integral] = {}
        self.ee = _Integral()
        self.loops: list[str] | None = None
        self.fallbacks: dict[str, int] = {}
        self.statuses: dict[str, dict[str, int]] = {}
        self.constraints = _ConstraintCounts(cfg)
        self.tube = _TubeContainment()
        self.envelope = _EnvelopeCount(cfg)
        self.bounds = {signal: _BoundCount(signal) for signal in ("rate", "offset")}
        self.first_t = self.last_t = math.nan
        self.samples = 0

    def add(self, chunk: Record) -> None:
        """Account for the samples of ``chunk`` (the next rows of the record).

        Parameters
        ----------
        chunk : Record
            The next rows of the record.
        """
        t = chunk.t
        if t.size == 0:
            return
        if self.samples == 0:
            self.first_t = float(t[0])
        self.last_t = float(t[-1])
        self.samples += int(t.size)
        for k, e in tracking_errors(chunk).items():
            self.errors.setdefault(k, _Integral()).add(t, e)
        self.ee.add(t, end_effector_error(chunk, self.cfg))
        if self.loops is None:  # records older than a loop lack it
            self.loops = [lp for lp in LOOPS if f"status.{lp}" in chunk.signals]
        for lp in self.loops:
            status = chunk[f"status.{lp}"]
            self.fallbacks[lp] = self.fallbacks.get(lp, 0) + int(chunk[f"fallback.{lp}"].sum())
            names, counts = np.unique(status[status != ""], return_counts=True)
            seen = self.statuses.setdefault(lp, {})
            for k, c in zip(names, counts, strict=True):
                seen[str(k)] = seen.get(str(k), 0) + int(c)
        self.constraints.add(chunk)
        self.tube.add(chunk)
        self.envelope.add(chunk)
        for bound in self.bounds.values():
            bound.add(chunk)

    def result(self, meta: Any, column: Callable[[str], np.ndarray]) -> Metrics:
        """The metrics of everything added.

        Parameters
        ----------
        meta : the record's :class:`~aeromanip.experiment.records.RunMeta`.
        column : name -> (K,) the whole signal (only the wall-time signals ``time.*`` are asked for).
        """
        loops = self.loops or []
        stats = {k: v.result() for k, v in self.errors.items()}
        ee = self.ee.result()
        fb = {lp: self.fallbacks.get(lp, 0) for lp in loops}
        statuses = {lp: dict(sorted(self.statuses.get(lp, {}).items())) for lp in loops}
        return Metrics(
            status=meta.status,
            scenario=meta.scenario,
            controller=meta.controller,
            iae={k: _finite_or_none(v[0]) for k, v in stats.items()},
            rmse={k: _finite_or_none(v[1]) for k, v in stats.items()},
            max_error={k: _finite_or_none(v[2]) for k, v in stats.items()},
            end_effector={"iae": ee[0], "rmse": ee[1], "max": ee[2]},
            control_step=TimingStats.of(column("time.step")),
            loops={lp: TimingStats.of(column(f"time.{lp}")) for lp in loops},
            real_time_factor=float(meta.real_time_factor),
            fallbacks=sum(fb.values()),
            infeasible=sum(fb.values()),
            fallbacks_by_loop=fb,
            infeasible_by_loop=dict(fb),
            statuses=statuses,
            constraints=self.constraints.result(),
            duration_s=self.last_t - self.first_t if self.samples else 0.0,
            tube=self.tube.result(),
            rate_bound_exceeded=self.bounds["rate"].result(),
            offset_bound_exceeded=self.bounds["offset"].result(),
            envelope_exceeded=self.envelope.result(),
        )


def compute_metrics(record: Record | RecordFile, cfg: Config) -> Metrics:
    """All metrics of ``record``.

    Parameters
    ----------
    record : a run's record in memory, or a streamed one on disk (read one chunk at a time, and one
        wall-time column at a time for the timing quantiles).
    cfg : the configuration it ran with (constraint limits, envelope, arm geometry).

    Returns
    -------
    Metrics : the metrics.
    """
    acc = MetricsAccumulator(cfg)
    if isinstance(record, Record):
        acc.add(record)
        return acc.result(record.meta, record.__getitem__)
    for chunk in record.chunks():
        acc.add(chunk)
    return acc.result(record.meta, record.column)
