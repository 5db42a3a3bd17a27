"""Up-front checks of a run: what can be known wrong before anything is simulated.

Each check raises :class:`~aeromanip.params.ConfigError` naming the field, what it should be and how to
fix it; the command line prints it as one line and exits with code 2. What these checks cannot rule out
(a controller that loses the UAM, a rotor that fails mid-flight) shows at run time as the record's status.

Checks
------
- :func:`check_config`: physically realisable inertias of the UAV and of every link (principal moments
  positive and satisfying the triangle inequality ``I_a <= I_b + I_c``).
- :func:`check_hover`: the rotors' total thrust holds the UAM (and a payload) at the translational
  controller's largest tilt, and their minimum thrust lets it descend.
- :func:`check_scenario`: the scenario against a configuration: rotor indices of rotor failures; hover
  thrust margin with the scenario's payload; joint references and the initial joint state within the joint
  limits; the initial state within the divergence limits.
- :func:`check_duration`: a whole, positive number of base control periods (the error names the two
  nearest valid durations).
- :func:`check_seed`: an integer in ``[0, 2**63)``.
- :func:`estimate_record` and :func:`check_record_fits`: the record's size against free memory (a
  record built in memory grows with the duration; a streamed one holds one chunk) and free disk space at
  the output folder.
- :func:`check_environment`: ``AEROMANIP_CODEGEN`` and the compiler it asks for.
- :func:`validate_run`: all of the above but the environment, for one run;
  :func:`check_controllers`: controller names; :func:`check_files`: configuration and scenario files
  (``aeromanip check``).
"""

from __future__ import annotations

import math
import os
import shutil
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aeromanip.params import Config, ConfigError

if TYPE_CHECKING:
    from aeromanip.experiment.runner import DivergenceLimits
    from aeromanip.scenarios.spec import ScenarioSpec

__all__ = [
    "SEED_MAX",
    "INERTIA_RTOL",
    "MEMORY_FRACTION",
    "HoverMargin",
    "RecordEstimate",
    "RunPlan",
    "ControllerSelection",
    "FileCheck",
    "check_inertia",
    "check_config",
    "hover_margin",
    "check_hover",
    "check_scenario",
    "nearest_durations",
    "check_duration",
    "check_seed",
    "estimate_record",
    "check_record_fits",
    "validate_run",
    "check_environment",
    "check_controllers",
    "check_file",
    "check_files",
]

#: Seeds are integers in ``[0, SEED_MAX)`` (a drawn seed is below it too).
SEED_MAX = 2**63
#: Relative tolerance of the triangle inequality (a thin rod, I_a = I_b + I_c, is a valid limit).
INERTIA_RTOL = 1e-9
#: A record may take at most this fraction of the memory available when the run starts.
MEMORY_FRACTION = 0.8
#: How many copies of the record the runner holds at its peak (the buffers and the finished record).
_RECORD_COPIES = 2
#: Relative tolerance of "a whole number of control periods" (absorbs decimal round-off, 0.3 / 0.025).
_PERIOD_RTOL = 1e-9


# ------------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------------
def check_inertia(moments: Sequence[float], field_path: str) -> None:
    """Raise :class:`ConfigError` unless ``moments`` can belong to a rigid body.

    A rigid body's principal moments are positive and each is at most the sum of the other two
    (``I_xx = ∫(y² + z²) dm`` etc.); equality is a body with no extent along one axis (relative
    tolerance :data:`INERTIA_RTOL`).

    Parameters
    ----------
    moments : sequence of float
        The 3 principal moments, kg·m².
    field_path : str
        The field the error names, e.g. ``uam.uav.inertia``.

    Raises
    ------
    ConfigError
        Not 3 positive finite moments, or one exceeds the sum of the other two.
    """
    m = [float(v) for v in moments]
    if len(m) != 3 or not all(math.isfinite(v) and v > 0.0 for v in m):
        raise ConfigError(field_path, "3 positive principal moments (kg m^2)", m)
    for i in range(3):
        others = m[(i + 1) % 3] + m[(i + 2) % 3]
        if m[i] > others * (1.0 + INERTIA_RTOL):
            names = "xyz"
            raise ConfigError(
                field_path,
                "principal moments a rigid body can have (each at most the sum of the other two): "
                f"I_{names[i]} = {m[i]:g} exceeds I_{names[(i + 1) % 3]} + I_{names[(i + 2) % 3]} = "
                f"{others:g} kg m^2",
                m,
            )


def check_config(cfg: Config) -> None:
    """Physical checks of a configuration alone (see the module docstring): the inertias of the UAV and
    of every link.

    Parameters
    ----------
    cfg : Config
        The configuration.

    Raises
    ------
    ConfigError
        An inertia no rigid body can have; the message names the field.
    """
    check_inertia(cfg.uam.uav.inertia, "uam.uav.inertia")
    for i, link in enumerate(cfg.uam.arm.links):
        check_inertia(link.inertia, f"uam.arm.links[{i}].inertia")


# ------------------------------------------------------------------------------------------------
# Scenario against a configuration
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HoverMargin:
    """Whether the rotors can hold the UAM (with a payload) in hover and tilt.

    Attributes
    ----------
    weight_n : float
        (UAM mass + payload mass) · g, N.
    thrust_max_n : float
        Sum of the rotors' maximum thrusts, N.
    thrust_min_n : float
        Sum of the rotors' minimum thrusts, N.
    tilt_max_rad : float
        The largest tilt the translational controller commands, rad.
    needed_n : float
        ``weight_n / cos(tilt_max_rad)``: the total thrust that holds the weight at that tilt, N.
    """

    weight_n: float
    thrust_max_n: float
    thrust_min_n: float
    tilt_max_rad: float
    needed_n: float

    @property
    def ratio(self) -> float:
        """Thrust-to-weight ratio ``thrust_max_n / weight_n``."""
        return self.thrust_max_n / self.weight_n

    @property
    def ok(self) -> bool:
        """The rotors hover and tilt by ``tilt_max_rad``, and their minimum thrust lets the UAM descend."""
        return self.thrust_max_n >= self.needed_n and self.thrust_min_n < self.weight_n


def hover_margin(cfg: Config, payload_mass: float = 0.0) -> HoverMargin:
    """The hover thrust margin of ``cfg`` carrying ``payload_mass``.

    Parameters
    ----------
    cfg : Config
        The configuration.
    payload_mass : float, default 0.0
        Mass carried besides the UAM, kg.

    Returns
    -------
    HoverMargin
        Weight, thrust limits, the tilt (``controller.translation.tilt_max``, capped just below π/2) and
        the thrust needed at it.
    """
    rotors = cfg.uam.uav.rotors
    weight = (cfg.uam.m_total + float(payload_mass)) * cfg.uam.gravity
    tilt = min(float(cfg.controller.translation.tilt_max), 0.5 * math.pi - 1e-6)
    return HoverMargin(
        weight_n=weight,
        thrust_max_n=rotors.count * rotors.thrust_max,
        thrust_min_n=rotors.count * rotors.thrust_min,
        tilt_max_rad=tilt,
        needed_n=weight / math.cos(tilt),
    )


def _tilt(euler: Sequence[float]) -> float:
    # Angle between body z and inertial z: cos(tilt) = R[2, 2] = cos(phi) cos(theta) (as the runner's).
    return math.acos(max(-1.0, min(1.0, math.cos(euler[0]) * math.cos(euler[1]))))


def _check_rotor_failures(spec: ScenarioSpec, cfg: Config) -> None:
    count = cfg.uam.uav.rotors.count
    for i, f in enumerate(spec.disturbances.rotor_failures):
        if not 0 <= f.rotor < count:
            raise ConfigError(
                f"scenario.disturbances.rotor_failures[{i}].rotor",
                f"a rotor index 0..{count - 1} (uam.uav.rotors.count = {count})",
                f.rotor,
            )


def check_hover(cfg: Config, payload_mass: float = 0.0) -> None:
    """Raise :class:`ConfigError` unless :func:`hover_margin` of ``cfg`` with ``payload_mass`` is ok.

    Parameters
    ----------
    cfg : Config
        The configuration.
    payload_mass : float, default 0.0
        Mass carried besides the UAM, kg.

    Raises
    ------
    ConfigError
        ``uam.uav.rotors.thrust_max`` cannot hold the weight at the tilt, or ``thrust_min`` cannot let the
        UAM descend; the message says the thrust that would.
    """
    h = hover_margin(cfg, payload_mass)
    with_payload = f" with the scenario's {payload_mass:g} kg payload" if payload_mass > 0.0 else ""
    if h.thrust_max_n < h.needed_n:
        count = cfg.uam.uav.rotors.count
        raise ConfigError(
            "uam.uav.rotors.thrust_max",
            f"rotors that can hold the UAM{with_payload}: {count} x {cfg.uam.uav.rotors.thrust_max:g} N = "
            f"{h.thrust_max_n:.4g} N, but its weight {h.weight_n:.4g} N at the controller's tilt_max "
            f"{h.tilt_max_rad:g} rad needs {h.needed_n:.4g} N; fix: thrust_max >= "
            f"{h.needed_n / count:.4g} N, or lighter masses",
            show_got=False,
        )
    if h.thrust_min_n >= h.weight_n:
        raise ConfigError(
            "uam.uav.rotors.thrust_min",
            f"a minimum thrust below the weight{with_payload} ({h.weight_n:.4g} N): "
            f"{cfg.uam.uav.rotors.count} x {cfg.uam.uav.rotors.thrust_min:g} N = {h.thrust_min_n:.4g} N "
            "cannot descend; fix: lower thrust_min",
            show_got=False,
        )


def _check_joints(spec: ScenarioSpec, cfg: Config) -> None:
    links = cfg.uam.arm.links
    j = spec.joints
    signs = j.signs or (0.0,) * len(links)
    for i, (s, link) in enumerate(zip(signs, links)):
        values = {s * j.amplitude, -s * j.amplitude} | ({0.0} if j.start > 0.0 else set())
        bad = [v for v in sorted(values) if not link.q_min <= v <= link.q_max]
        if bad:
            raise ConfigError(
                "scenario.joints.amplitude",
                f"joint references within the joint limits: joint {i + 1} would be sent to {bad[0]:g} rad, "
                f"outside [q_min, q_max] = [{link.q_min:g}, {link.q_max:g}] rad (uam.arm.links[{i}]); "
                f"fix: amplitude <= {min(abs(link.q_min), abs(link.q_max)):g} rad",
                j.amplitude,
            )
    x0 = spec.initial.state(len(links))
    for i, link in enumerate(links):
        if not link.q_min <= x0.q[i] <= link.q_max:
            raise ConfigError(
                f"scenario.initial.q[{i}]",
                f"an angle within joint {i + 1}'s limits [{link.q_min:g}, {link.q_max:g}] rad",
                float(x0.q[i]),
            )
        if abs(x0.dq[i]) > link.dq_max:
            raise ConfigError(
                f"scenario.initial.dq[{i}]",
                f"a rate within joint {i + 1}'s limit |dq| <= dq_max = {link.dq_max:g} rad/s",
                float(x0.dq[i]),
            )


def _check_initial(spec: ScenarioSpec, cfg: Config, limits: DivergenceLimits) -> None:
    from aeromanip.scenarios.references import ScenarioReference

    x0 = spec.initial.state(cfg.uam.n_joints)
    ref0 = ScenarioReference(spec, cfg.uam.n_joints)(0.0)
    err = float(np.linalg.norm(x0.pos - ref0.pos))
    if not err < limits.position_error:
        raise ConfigError(
            "scenario.initial.pos",
            f"a start within the divergence limit of the reference: |pos - ref(0)| = {err:.4g} m, limit "
            f"{limits.position_error:g} m (ref(0) = {[round(float(v), 6) for v in ref0.pos]}); "
            "fix: start closer to the reference",
            list(spec.initial.pos),
        )
    tilt = _tilt(x0.euler)
    if not tilt < limits.tilt:
        raise ConfigError(
            "scenario.initial.euler",
            f"a tilt within the divergence limit: {tilt:.4g} rad, limit {limits.tilt:g} rad; "
            "fix: smaller roll and pitch",
            list(spec.initial.euler),
        )
    rate = float(np.linalg.norm(x0.omega))
    if not rate < limits.body_rate:
        raise ConfigError(
            "scenario.initial.omega",
            f"a body rate within the divergence limit: |omega| = {rate:.4g} rad/s, limit "
            f"{limits.body_rate:g} rad/s",
            list(spec.initial.omega),
        )


def check_scenario(spec: ScenarioSpec, cfg: Config, limits: DivergenceLimits | None = None) -> None:
    """Check ``spec`` against ``cfg`` (see the module docstring).

    Parameters
    ----------
    spec : ScenarioSpec
        The scenario.
    cfg : Config
        The configuration.
    limits : DivergenceLimits or None, optional
        The divergence limits of the run; None: the runner's defaults.

    Raises
    ------
    ConfigError
        The first failing check: the arm's size, rotor failure indices, the hover margin with the
        scenario's payload, joint references and initial joint state within the limits, the initial
        state within the divergence limits.
    """
    from aeromanip.experiment.runner import DivergenceLimits

    spec.check_arm(cfg.uam.n_joints)
    _check_rotor_failures(spec, cfg)
    payload = spec.disturbances.payload
    check_hover(cfg, payload.mass if payload is not None else 0.0)
    _check_joints(spec, cfg)
    _check_initial(spec, cfg, DivergenceLimits() if limits is None else limits)


# ------------------------------------------------------------------------------------------------
# Duration, seed, record size
# ------------------------------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return f"{x:.10g}"


def nearest_durations(duration: float, dt: float) -> tuple[float, float]:
    """The two whole, positive multiples of ``dt`` nearest to ``duration``.

    Parameters
    ----------
    duration : float
        A duration, s (any float; a non-finite or non-positive one gives ``(dt, 2 dt)``).
    dt : float
        The control period, s.

    Returns
    -------
    tuple of float
        Ascending, s, rounded to 12 decimals: the pair that brackets ``duration``, or ``(dt, 2 dt)`` below
        one period.
    """
    k = max(1, math.floor(duration / dt)) if math.isfinite(duration) and duration > 0 else 1
    return round(k * dt, 12), round((k + 1) * dt, 12)


#: The most control periods a run may have: 2**53, the largest count float64 sample times hold exactly.
_MAX_PERIODS = 2**53


def check_duration(duration: Any, dt: float, field_path: str = "duration") -> int:
    """The number of control periods of ``duration``.

    Parameters
    ----------
    duration : object
        The duration as given, s.
    dt : float
        The base control period, s.
    field_path : str, default "duration"
        The field the error names.

    Returns
    -------
    int
        The whole number of periods (>= 1; a relative round-off of 1e-9 is absorbed).

    Raises
    ------
    ConfigError
        Not a number, not finite, longer than 2**53 periods, shorter than one period ``dt`` or not a whole
        number of them; the message names the two nearest valid durations.
    """
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration):
        raise ConfigError(field_path, "a finite number of seconds", duration)
    d = float(duration)
    periods = d / dt
    if periods > _MAX_PERIODS:  # sample times and counts stop being exact (and sizes overflow) beyond it
        raise ConfigError(
            field_path, f"at most {_fmt(_MAX_PERIODS * dt)} s (2**53 control periods of {_fmt(dt)} s)", d
        )
    k = round(periods)
    if k >= 1 and abs(periods - k) <= _PERIOD_RTOL * max(1.0, periods):
        return int(k)
    lo, hi = nearest_durations(d, dt)
    what = "at least one control period" if d < dt else "a whole number of control periods"
    raise ConfigError(
        field_path,
        f"{what} ({_fmt(dt)} s), got {_fmt(d)} s; nearest valid durations: {_fmt(lo)} s or {_fmt(hi)} s",
        show_got=False,
    )


def check_seed(seed: Any, field_path: str = "seed") -> int:
    """``seed`` as an int.

    Parameters
    ----------
    seed : object
        The seed as given (a Python or NumPy integer).
    field_path : str, default "seed"
        The field the error names.

    Returns
    -------
    int
        The seed.

    Raises
    ------
    ConfigError
        Not an integer in ``[0, SEED_MAX)`` (a boolean is not one).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < SEED_MAX:
        raise ConfigError(field_path, "an integer from 0 to 2**63 - 1 (seed of noise and gusts)", seed)
    return int(seed)


@dataclass(frozen=True)
class RecordEstimate:
    """Size of a run's record.

    Attributes
    ----------
    samples : int
        Samples recorded (periods + 1).
    row_bytes : int
        Bytes per sample in memory.
    memory_bytes : int
        Peak memory of the record while running: in memory, the buffers and the finished copy; streamed,
        one chunk of buffers and its Parquet table (independent of the duration), bytes.
    disk_bytes : int
        Upper bound of the record file: ``record.npz`` (uncompressed signals), or, streamed,
        ``record.parquet`` (uncompressed column values and the per-row-group overhead), bytes.
    streamed : bool
        The record is streamed to disk in chunks.
    """

    samples: int
    row_bytes: int
    memory_bytes: int
    disk_bytes: int
    streamed: bool = False


def _row_bytes(n_joints: int) -> int:
    from aeromanip.experiment.records import RecordBuilder

    return int(sum(a.nbytes for a in RecordBuilder(1, n_joints).buf.values()))


#: Parquet bytes per value, uncompressed (an upper bound): float64 8, a status (dictionary index, int32)
#: 4, a fallback flag 1 (bit-packed in fact).
_PARQUET_VALUE_BYTES = {"status.": 4, "fallback.": 1}
#: Parquet bytes per column and row group besides the values (page headers, statistics, a status
#: dictionary of at most a few dozen short strings, the column's footer entry): an upper bound.
_PARQUET_COLUMN_OVERHEAD = 4096
#: Bytes of the file besides its row groups (magic, schema): an upper bound.
_PARQUET_FILE_OVERHEAD = 1 << 16


def _parquet_row_bytes(n_joints: int) -> tuple[int, int]:
    """(bytes per sample of the uncompressed Parquet values, number of columns)."""
    from aeromanip.experiment.records import RecordBuilder

    row = 0
    buf = RecordBuilder(1, n_joints).buf
    for name, a in buf.items():
        per = next((v for k, v in _PARQUET_VALUE_BYTES.items() if name.startswith(k)), 8)
        row += per * a.size
    return row, len(buf)


def estimate_record(
    steps: int, n_joints: int, *, streamed: bool = False, chunk: int | None = None
) -> RecordEstimate:
    """The size of the record of a run of ``steps`` control periods of an arm with ``n_joints`` joints.

    Parameters
    ----------
    steps : int
        Control periods of the run.
    n_joints : int
        Number of arm joints.
    streamed : bool, default False
        The runner streams the record to disk (``run(..., out=...)``).
    chunk : int or None, optional
        Samples per streamed chunk (default: the runner's ``CHUNK_SAMPLES``).

    Returns
    -------
    RecordEstimate
        Samples, bytes per sample, peak memory and the disk bound.
    """
    row = _row_bytes(n_joints)
    samples = int(steps) + 1
    if not streamed:
        return RecordEstimate(samples, row, _RECORD_COPIES * row * samples, row * samples)
    from aeromanip.experiment.runner import CHUNK_SAMPLES

    chunk = CHUNK_SAMPLES if chunk is None else int(chunk)
    pq_row, columns = _parquet_row_bytes(n_joints)
    groups = -(-samples // chunk)
    disk = pq_row * samples + groups * columns * _PARQUET_COLUMN_OVERHEAD + _PARQUET_FILE_OVERHEAD
    memory = _RECORD_COPIES * row * min(chunk, samples)
    return RecordEstimate(samples, row, memory, disk, streamed=True)


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check_record_fits(
    estimate: RecordEstimate,
    out: str | Path | None = None,
    *,
    field_path: str = "duration",
    available_memory: int | None = None,
    free_disk: int | None = None,
) -> None:
    """Refuse a record that would not fit in memory, or on the disk of ``out`` (when given).

    Parameters
    ----------
    estimate : RecordEstimate
        The record's size.
    out : str or pathlib.Path or None, optional
        The output folder (it need not exist: its nearest existing parent's disk is checked); None: the
        disk is not checked unless ``free_disk`` is given.
    field_path : str, default "duration"
        The field the error names.
    available_memory : int or None, optional
        Memory available, bytes; None: what the system reports now. The record may take at most
        :data:`MEMORY_FRACTION` of it.
    free_disk : int or None, optional
        Free disk space at ``out``, bytes; None: what the system reports now.

    Raises
    ------
    ConfigError
        With the estimate and the limit.
    """
    mem = _available_memory() if available_memory is None else available_memory
    if mem is not None and estimate.memory_bytes > MEMORY_FRACTION * mem:
        raise ConfigError(
            field_path,
            f"a record that fits in memory: {estimate.samples} samples x {estimate.row_bytes} B need about "
            f"{_gb(estimate.memory_bytes)}, {_gb(mem)} available; fix: a shorter duration",
            show_got=False,
        )
    if out is None and free_disk is None:
        return
    disk = free_disk
    if disk is None:
        probe = Path(out).resolve()
        while not probe.exists():
            probe = probe.parent
        disk = shutil.disk_usage(probe).free
    if estimate.disk_bytes > disk:
        raise ConfigError(
            field_path,
            f"a record that fits on the disk: {estimate.samples} samples need up to "
            f"{_gb(estimate.disk_bytes)}, {_gb(disk)} free at "
            f"{out}; fix: a shorter duration or another --out",
            show_got=False,
        )


# ------------------------------------------------------------------------------------------------
# One run
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunPlan:
    """What a validated run will do.

    Attributes
    ----------
    duration_s : float
        Simulated time, s (a whole number of periods).
    steps : int
        Control periods.
    control_dt_s : float
        Base control period, s.
    seed : int or None
        Plant seed (None: drawn at run time).
    record : RecordEstimate
        The record's size.
    """

    duration_s: float
    steps: int
    control_dt_s: float
    seed: int | None
    record: RecordEstimate


def validate_run(
    cfg: Config,
    spec: ScenarioSpec,
    *,
    duration: float | None = None,
    seed: int | None = 0,
    limits: DivergenceLimits | None = None,
    out: str | Path | None = None,
    duration_field: str | None = None,
    seed_field: str = "seed",
    streamed: bool = False,
    chunk: int | None = None,
) -> RunPlan:
    """Every up-front check of one run (config, scenario, duration, seed, record size).

    Parameters
    ----------
    cfg : Config
        The configuration.
    spec : ScenarioSpec
        The scenario.
    duration : float or None, optional
        Simulated time, s; None: the scenario's.
    seed : int or None, default 0
        Plant seed; None is allowed (drawn at run time).
    limits : DivergenceLimits or None, optional
        Divergence limits; None: the runner's.
    out : str or pathlib.Path or None, optional
        Output folder (its disk is checked); None: no disk check.
    duration_field : str or None, optional
        Name of the duration field in error messages (the CLI passes its option); None: ``duration``, or
        ``scenario.duration`` when ``duration`` is None.
    seed_field : str, default "seed"
        Name of the seed field in error messages.
    streamed : bool, default False
        The record is streamed to ``out`` in chunks (its memory does not grow with the duration; the disk
        check uses the Parquet size).
    chunk : int or None, optional
        Samples per streamed chunk.

    Returns
    -------
    RunPlan
        The duration, steps, base period, seed and record size of the run.

    Raises
    ------
    ConfigError
        The first failing check.
    """
    from aeromanip.controllers.cascade import loop_rates

    check_config(cfg)
    check_scenario(spec, cfg, limits)
    dt = loop_rates(cfg).control_dt
    if duration_field is None:
        duration_field = "scenario.duration" if duration is None else "duration"
    steps = check_duration(spec.duration if duration is None else duration, dt, duration_field)
    seed = None if seed is None else check_seed(seed, seed_field)
    est = estimate_record(steps, cfg.uam.n_joints, streamed=streamed, chunk=chunk)
    check_record_fits(est, out, field_path=duration_field)
    return RunPlan(duration_s=steps * dt, steps=steps, control_dt_s=dt, seed=seed, record=est)


def check_environment() -> None:
    """The environment variables that choose how code is generated (``AEROMANIP_CODEGEN``, ``CC``).

    Raises
    ------
    ConfigError
        An unknown ``AEROMANIP_CODEGEN``, or ``c`` with no working compiler.
    """
    from aeromanip.modelling.codegen import default_backend

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the fallback warning comes again, once, where the code is built
        default_backend()


# ------------------------------------------------------------------------------------------------
# Controller names
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerSelection:
    """Controllers asked for, split into those to run and those skipped.

    Attributes
    ----------
    run : tuple of str
        The registered, available controllers, in the order asked, each once.
    skipped : dict of str to str
        The registered but unavailable ones, each mapped to why (a note).
    """

    run: tuple[str, ...]
    skipped: dict[str, str] = field(default_factory=dict)


def check_controllers(names: Sequence[str], field_path: str = "controller") -> ControllerSelection:
    """Split controller names into those to run and those skipped with a note.

    A registered name runs; a registered controller that is unavailable here (an optional dependency
    missing) is skipped with a note; any other name is an error, so a typo never shrinks a study.

    Parameters
    ----------
    names : sequence of str
        Controller names as asked for (repeats are ignored).
    field_path : str, default "controller"
        The field the error names.

    Returns
    -------
    ControllerSelection
        Those to run and those skipped with a note.

    Raises
    ------
    UnknownController
        An unknown name (the message names the field and lists the registered ones).
    """
    from aeromanip.controllers.registry import UnknownController, controller_names, unavailable_reason

    registered = controller_names()
    run: list[str] = []
    skipped: dict[str, str] = {}
    for n in names:
        if n in run or n in skipped:
            continue
        if n in registered and unavailable_reason(n) is None:
            run.append(n)
        elif n in registered:
            skipped[n] = f"not available: {unavailable_reason(n)}"
        else:
            raise UnknownController(
                f"{field_path}: unknown controller {n!r}; registered: {', '.join(registered)}"
            )
    return ControllerSelection(tuple(run), skipped)


# ------------------------------------------------------------------------------------------------
# Files (aeromanip check)
# ------------------------------------------------------------------------------------------------
_CONFIG_KEYS = frozenset({"base", "uam", "controller", "sim"})
_SCENARIO_KEYS = frozenset(
    {"name", "version", "description", "duration", "initial", "uav", "joints", "disturbances"}
)


@dataclass(frozen=True)
class FileCheck:
    """The outcome of checking one file or registered name.

    Attributes
    ----------
    target : str
        What was checked (as given).
    kind : str
        "config" or "scenario" ("" when undecidable).
    error : str or None
        None when valid, else the one-line reason.
    name : str
        The scenario's name or the config's source ("" when invalid).
    """

    target: str
    kind: str
    error: str | None
    name: str = ""

    @property
    def ok(self) -> bool:
        """True when the target is valid (no ``error``)."""
        return self.error is None


def _kind(target: str) -> str:
    from aeromanip.config import read_toml, registered_configs
    from aeromanip.scenarios.registry import scenario_names

    if target in scenario_names():
        return "scenario"
    if target in registered_configs():
        return "config"
    p = Path(target)
    if not p.is_file():
        raise ConfigError(
            "file",
            "a config or scenario TOML file, or a registered name (configs: "
            f"{', '.join(registered_configs())}; scenarios: {', '.join(scenario_names())})",
            target,
        )
    raw = read_toml(p, what="file")
    keys = set(raw)
    if keys and keys <= _CONFIG_KEYS:
        return "config"
    if keys & _SCENARIO_KEYS and not keys & (_CONFIG_KEYS - {"base"}):
        return "scenario"
    raise ConfigError(
        str(p),
        "a config (tables uam, controller, sim) or a scenario (name, duration, uav, joints, ...)",
        sorted(keys),
    )


def check_file(target: str | Path, cfg: Config | None = None) -> FileCheck:
    """Validate one configuration or scenario (a file or a registered name); nothing is simulated.

    A configuration is loaded and given :func:`check_config` and :func:`check_hover`; a scenario is
    checked against ``cfg`` with :func:`validate_run`, with its own duration.

    Parameters
    ----------
    target : str or pathlib.Path
        A configuration or scenario TOML file, or a registered name.
    cfg : Config or None, optional
        The configuration a scenario is checked against; None: the ``paper`` configuration.

    Returns
    -------
    FileCheck
        The outcome; a :class:`ConfigError` becomes its ``error``, never raised.
    """
    from aeromanip.config import load_config
    from aeromanip.scenarios.registry import get_scenario

    target = str(target)
    kind = ""
    try:
        kind = _kind(target)
        if kind == "config":
            c = load_config(target)
            from aeromanip.controllers.cascade import loop_rates

            loop_rates(c)
            check_config(c)
            check_hover(c)
            return FileCheck(target, kind, None, c.source)
        spec = get_scenario(target)
        c = load_config("paper") if cfg is None else cfg
        validate_run(c, spec)
        return FileCheck(target, kind, None, spec.name)
    except ConfigError as exc:
        return FileCheck(target, kind, str(exc))


def check_files(targets: Sequence[str | Path], cfg: Config | None = None) -> list[FileCheck]:
    """:func:`check_file` of each target, in order.

    Parameters
    ----------
    targets : sequence of str or pathlib.Path
        Configuration or scenario files, or registered names.
    cfg : Config or None, optional
        The configuration scenarios are checked against; None: the ``paper`` configuration.

    Returns
    -------
    list of FileCheck
        One per target, in order.
    """
    return [check_file(t, cfg) for t in targets]
