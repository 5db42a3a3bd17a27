"""The closed loop: a cascade against the plant, multi-rate with zero-order hold (Algorithm 1).

Every base control period ``dt`` (the GCD of the loop periods; 0.025 s with the paper config):

1. read the measurement, the reference at t and the acting wrench; record them;
2. check the true state: non-finite -> ``NAN``; outside :class:`DivergenceLimits` -> ``DIVERGED``;
3. call the controller (a cascade's loops run on their own grids, holding their commands in between);
4. hold the command on the plant for ``dt`` (``dt / physics_dt`` physics steps). With ``sim.compute_delay``
   the previous command stays on the plant for that long first (rounded up to whole physics steps, at most
   ``dt``; "measured": the wall time of this step's controller call), for every controller alike; the first
   command of a run acts at once.

A controller's command is a body wrench (:class:`~aeromanip.types.Inputs`, allocated to the rotors by the
plant) or rotor thrusts (:class:`~aeromanip.plant.RotorCommand`, clipped to the thrust limits; on a
wrench-mode plant the wrench they produce is applied). Its info may lack an attitude target, an LMPC force
or coupling signals (``None``): those signals stay NaN in the record. A cascade's reaction estimate is
recorded from the recorded signals, a block of samples at a time (:meth:`Cascade.reaction_rows`); a
controller without one leaves ``reaction.*`` NaN.

A run that stops early keeps its record up to and including the sample that stopped it.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import hashlib
import json
import math
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

from aeromanip.config import load_config
from aeromanip.controllers.cascade import Cascade, code_path, loop_rates
from aeromanip.experiment.output import atomic_dir
from aeromanip.experiment.records import LOOPS, Record, RecordBuilder, RunMeta, write_atomic
from aeromanip.experiment.status import ExitStatus
from aeromanip.experiment.stream import META_FILE, RECORD_FILE, ParquetSink, RecordFile
from aeromanip.params import Config, ConfigError
from aeromanip.plant.allocation import allocation_matrix
from aeromanip.plant.plant import RotorCommand
from aeromanip.scenarios import ScenarioReference, ScenarioSpec, get_scenario
from aeromanip.types import Reference, State

__all__ = [
    "DivergenceLimits",
    "run",
    "git_commit",
    "package_versions",
    "catch_stop_signals",
    "stop_signals_held",
    "STOP_SIGNALS",
    "config_digest",
]

_PACKAGES = ("aeromanip", "numpy", "scipy", "sympy", "mujoco", "daqp", "crocoddyl", "pin")

#: Samples per streamed chunk (a Parquet row group): 4096 periods of 25 ms are 102 s simulated.
CHUNK_SAMPLES = 4096

#: ``progress(t, duration)``: called about every simulated half second.
ProgressFn = Callable[[float, float], None]


@dataclass(frozen=True)
class DivergenceLimits:
    """When a run counts as diverged.

    Parameters
    ----------
    position_error : float
        Largest |ζ − ζ_r| (Euclidean), m.
    tilt : float
        Largest angle between body z and inertial z, rad.
    body_rate : float
        Largest |ω| (Euclidean), rad/s.
    """

    position_error: float = 5.0
    tilt: float = 1.4
    body_rate: float = 30.0


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """Commit of the source tree the package runs from (``+dirty`` with local changes), or "unknown"."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


@functools.lru_cache(maxsize=1)
def package_versions() -> dict[str, str]:
    """Versions of the packages that shape the numbers, and of Python."""
    out = {"python": sys.version.split()[0]}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def config_digest(cfg: Config) -> str:
    """Hash (16 hex digits) of a configuration's parsed values: equal for equal parameters, whatever file
    or code produced them.

    Parameters
    ----------
    cfg : the configuration.

    Returns
    -------
    str : the digest.
    """
    doc = json.dumps(
        {"uam": asdict(cfg.uam), "controller": asdict(cfg.controller), "sim": asdict(cfg.sim)},
        sort_keys=True,
        default=lambda x: x.tolist() if hasattr(x, "tolist") else repr(x),
    )
    return hashlib.sha256(doc.encode()).hexdigest()[:16]


def _excursion(s: State, ref: Reference) -> tuple[float, float, float]:
    """Position error |ζ − ζ_r| (m), tilt (rad) and |ω| (rad/s) of the true state: the divergence test.

    On Python floats: a handful of scalar operations instead of half a dozen NumPy calls.
    """
    px, py, pz = s.pos.tolist()
    rx, ry, rz = ref.pos.tolist()
    phi, theta, _ = s.euler.tolist()
    p, q, r = s.omega.tolist()
    dx, dy, dz = px - rx, py - ry, pz - rz
    c = math.cos(phi) * math.cos(theta)  # cos(tilt) = R[2, 2]: the angle between body z and inertial z
    return (
        math.sqrt(dx * dx + dy * dy + dz * dz),
        math.acos(max(-1.0, min(1.0, c))),
        math.sqrt(p * p + q * q + r * r),
    )


_STATE_FIELDS = ("pos", "vel", "euler", "omega", "q", "dq")

#: The signals of a sample known before the controller runs, packed into one row per sample.
_SAMPLE_SIGNALS = ("t", "ref.pos", "ref.vel", "ref.acc", "ref.yaw", "ref.q", "ref.dq")
#: A tube loop's sample goes in as its row, [nominal, lo, hi, inside] (``TubeSample.row``), in one write.
_TUBE_PACKS = {
    f"tube.{lp}": tuple(f"tube.{lp}.{part}" for part in ("nominal", "lo", "hi", "inside"))
    for lp in ("attitude", "arm")
}

#: Samples whose reference is evaluated in one batch (1.6 s at 40 Hz).
_REF_AHEAD = 64


def _finite_sum(x: float, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether ``x`` plus the sums of ``a`` and ``b`` is finite: true when every entry is finite, and then
    all are unless the finite entries overflow (a NaN or an infinity makes the sum non-finite)."""
    return math.isfinite(x + sum(a.tolist()) + sum(b.tolist()))


def _finite(*arrays: np.ndarray) -> bool:
    """Whether every entry of ``arrays`` is finite (elementwise: the test where the sum is not)."""
    return bool(np.isfinite(np.concatenate(arrays)).all())


def run(
    scenario: ScenarioSpec | str,
    controller: str | Cascade,
    cfg: Config | None = None,
    *,
    duration: float | None = None,
    seed: int | None = 0,
    limits: DivergenceLimits | None = None,
    progress: ProgressFn | None = None,
    name: str | None = None,
    out: str | Path | None = None,
    chunk: int = CHUNK_SAMPLES,
    plant_cfg: Config | None = None,
) -> Record | RecordFile:
    """Run ``controller`` on ``scenario`` against the MuJoCo plant.

    Parameters
    ----------
    scenario : a :class:`ScenarioSpec`, a registered name or a scenario TOML path.
    controller : a registered controller name or a built :class:`Cascade` (it is reset first).
    cfg : configuration (default: ``paper``).
    duration : s (default: the scenario's).
    seed : seed of the plant's random streams; None draws one (recorded, so the run can be repeated).
    limits : divergence limits.
    progress : called with (t, duration) about every simulated half second.
    name : the controller's name in the record (default: the registered name, or ``cascade.name``).
    out : stream the record to this folder as the run goes (``record.parquet`` in chunks of ``chunk``
        samples, and ``meta.json``; see :mod:`aeromanip.experiment.stream`), written atomically: the folder
        appears complete when the run ends, however it ends. None: keep the record in memory.
    chunk : samples per streamed chunk (Parquet row group); memory holds one chunk.
    plant_cfg : the plant's configuration when it differs from the controllers' (model mismatch): the
        plant's physics, step and sensor noise come from it, the controllers and their limits from ``cfg``
        (default: ``cfg``). The record stores both configurations and their digests.

    Returns
    -------
    Record or RecordFile : the signals and metadata (in memory), or, with ``out``, the streamed record
        on disk; ``.status`` says how the run ended.

    Raises
    ------
    ConfigError : a loop period is not a whole multiple of ``sim.physics_dt``, or an up-front check of
        :func:`aeromanip.validation.validate_run` fails (the scenario does not fit the arm or the rotors,
        the duration is not a whole number of control periods, a bad seed, ...; the message names the field).
    UnknownScenario, UnknownController : unknown names.
    """
    from aeromanip.controllers.registry import make_controller
    from aeromanip.plant import Plant

    cfg = load_config("paper") if cfg is None else cfg
    spec = get_scenario(scenario) if isinstance(scenario, str) else scenario
    limits = DivergenceLimits() if limits is None else limits
    rates = loop_rates(cfg)  # rejects periods that are not whole multiples of the physics step
    dt = rates.control_dt
    from aeromanip.validation import validate_run

    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ConfigError("chunk", "a positive whole number of samples per streamed chunk", chunk)
    plan = validate_run(
        cfg, spec, duration=duration, seed=seed, limits=limits, out=out, streamed=out is not None, chunk=chunk
    )
    T = float(spec.duration if duration is None else duration)
    n = cfg.uam.n_joints
    reference = ScenarioReference(spec, n)
    x0 = spec.initial.state(n)
    cascade = make_controller(controller, cfg) if isinstance(controller, str) else controller
    if name is None:
        name = controller if isinstance(controller, str) else (cascade.name or type(cascade).__name__)
    if abs(cascade.dt - dt) > 1e-12:
        raise ConfigError("controller", f"a cascade with the configured base period {dt} s", cascade.dt)
    if seed is None:
        seed = int(np.random.SeedSequence().entropy % (2**63))
    plant_cfg = cfg if plant_cfg is None else plant_cfg
    if plant_cfg.uam.n_joints != n:
        raise ConfigError(
            "plant_cfg.uam.arm.links", f"{n} links (as the controllers' config)", plant_cfg.uam.n_joints
        )
    plant = Plant(plant_cfg, spec.disturbances.plant_options(plant_cfg.sim.integrator))

    # Entered as the loop ends: a stop signal then waits until the record is complete (and its folder in
    # place), and the handlers are restored last.
    finishing = contextlib.ExitStack()
    with finishing, contextlib.ExitStack() as stack:
        steps = plan.steps
        n_rotors = cfg.uam.uav.rotors.count
        # The true state and the acting wrench go in as one raw plant row per sample; without sensor noise
        # the measurement is the true state and its signals are copied when the rows are decoded.
        layout = dict(
            samples=plant.sample_layout,
            meas_from_state=not plant.noise.active,
            packs={"sample": _SAMPLE_SIGNALS, "status": tuple(f"status.{lp}" for lp in LOOPS), **_TUBE_PACKS},
            derive=_reaction_signals(cascade),
        )
        if out is None:
            rec = RecordBuilder(steps + 1, n, n_rotors, **layout)
        else:
            tmp = stack.enter_context(atomic_dir(out))
            sink = ParquetSink(tmp / RECORD_FILE, RecordBuilder(1, n, n_rotors).buf)
            stack.callback(sink.close)
            rec = RecordBuilder(min(chunk, steps + 1), n, n_rotors, sink=sink, **layout)
        b, raw = rec.buf, rec.raw
        cascade.reset()
        meas = plant.reset(x0, seed=int(seed))
        status, message = ExitStatus.COMPLETE, ""
        report_every = max(1, round(0.5 / dt))
        # Per-step work is a few small array copies; bind the buffers once (no f-string keys per step).
        meas_rows = [] if rec.meas_from_state else [(b[f"meas.{key}"], key) for key in _STATE_FIELDS]
        meas_is_state = rec.meas_from_state  # without noise the plant's measurement is its true State
        b_euler = b["state.euler"]
        # The reference is a pure function of t: it is evaluated a batch of samples ahead, straight into
        # the record's rows of t and ref.* (a batch never crosses a streamed chunk: the chunk's rows are
        # reset when it is handed on). Rows past the sample that ends a run are not part of the record.
        ref_rows = rec.packs["sample"]
        refs: list[Reference] = []
        ahead0 = ahead_end = 0
        capacity = rec.capacity
        cmd_rows = _CommandRows(rec, cfg)
        h = rates.physics_dt
        delay_setting = cfg.sim.compute_delay
        # A fixed setting gives the same delay every period: only "measured" depends on the call's time.
        fixed_delay = None if delay_setting == "measured" else _delay_steps(delay_setting, 0.0, h, rates.base)
        period_steps = rates.base
        wrench_plant = plant.mode == "wrench"
        held = None  # the command on the plant (None before the first)
        pos_limit, tilt_limit, rate_limit = limits.position_error, limits.tilt, limits.body_rate
        k = 0
        rows = 0  # samples whose state and reference are written: what the record keeps, however it ends
        wall0 = time.perf_counter()
        finishing.callback(catch_stop_signals())
        try:
            while True:
                t = k * dt
                j = k - rec.base  # the buffer row of sample k; past the chunk, slot() starts a new one
                if j >= capacity:
                    with stop_signals_held():  # the chunk is written and counted, or neither
                        j = rec.slot(k)
                if k >= ahead_end:
                    ahead = min(_REF_AHEAD, capacity - j, steps + 1 - k)
                    times = [(k + i) * dt for i in range(ahead)]
                    block = ref_rows[j : j + ahead]
                    block[:, 0] = times
                    refs = reference.evaluate(times, block[:, 1:])
                    ahead0, ahead_end = k, k + ahead
                ref = refs[k - ahead0]
                finite = plant.write_sample(raw[j])
                s = meas if meas_is_state else plant.state()
                b_euler[j] = s.euler
                for buf, key in meas_rows:
                    buf[j] = getattr(meas, key)
                rows = k + 1  # a stop signal before this line leaves sample k out (its row is incomplete)
                if not finite:
                    status, message = ExitStatus.NAN, f"non-finite true state at t = {t:.3f} s"
                    break
                err, tilt, rate = _excursion(s, ref)
                if err > pos_limit or tilt > tilt_limit or rate > rate_limit:
                    status = ExitStatus.DIVERGED
                    message = (
                        f"diverged at t = {t:.3f} s: position error {err:.3g} m "
                        f"(limit {limits.position_error}), tilt {tilt:.3g} rad (limit {limits.tilt}), "
                        f"body rate {rate:.3g} rad/s "
                        f"(limit {limits.body_rate})"
                    )
                    break
                if k >= steps:
                    break
                try:
                    if fixed_delay is None:  # the call's own wall time sets the delay
                        call0 = time.perf_counter()
                        u, info = cascade(t, meas, ref, preview=reference)
                        call_s = time.perf_counter() - call0
                    else:
                        u, info = cascade(t, meas, ref, preview=reference)
                except Exception as exc:  # the record up to here is the useful output of a failing controller
                    status = ExitStatus.CONTROLLER_ERROR
                    message = f"{type(exc).__name__} at t = {t:.3f} s: {exc}"
                    break
                if not cmd_rows.record(j, u, info):  # written, and whether it is finite
                    status, message = ExitStatus.CONTROLLER_ERROR, f"non-finite command at t = {t:.3f} s"
                    break
                if wrench_plant and isinstance(u, RotorCommand):
                    u = cmd_rows.wrench_of(j, u)
                try:
                    if held is None:
                        delay = 0
                    elif fixed_delay is None:
                        delay = _delay_steps(delay_setting, call_s, h, period_steps)
                    else:
                        delay = fixed_delay
                    if delay:
                        plant.step(held, delay * h)
                    meas = plant.step(u, (period_steps - delay) * h)
                    held = u
                except Exception as exc:
                    status, message = ExitStatus.PLANT_ERROR, f"{type(exc).__name__} at t = {t:.3f} s: {exc}"
                    break
                k += 1
                if progress is not None and k % report_every == 0:
                    progress(k * dt, T)
        except KeyboardInterrupt as exc:
            how = f" by {exc.args[0]}" if exc.args else ""
            status, message = ExitStatus.INTERRUPTED, f"interrupted{how} at t = {k * dt:.3f} s"
        finishing.enter_context(stop_signals_held())
        wall = time.perf_counter() - wall0
        raw = None  # the builder frees its raw rows once decoded: the record's copy does not add to them
        plant.close()
        sim_time = k * dt
        meta = RunMeta(
            scenario=spec.name,
            scenario_version=spec.version,
            scenario_digest=spec.digest(),
            scenario_params=dict(spec.raw),
            scenario_source=spec.source,
            controller=name,
            seed=int(seed),
            duration_s=T,
            control_dt_s=dt,
            rates={
                "outer": rates.outer * rates.physics_dt,
                "attitude": rates.attitude * rates.physics_dt,
                "arm": rates.arm * rates.physics_dt,
                "physics": rates.physics_dt,
            },
            status=status.value,
            message=message,
            steps=rows,
            wall_time_s=wall,
            real_time_factor=sim_time / wall if wall > 0 else float("inf"),
            config=dict(cfg.raw),
            config_source=cfg.source,
            commit=git_commit(),
            packages=package_versions(),
            created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            actuator_limits=_limits_of(cascade),
            config_digest=config_digest(cfg),
            plant_config=None if plant_cfg is cfg else dict(plant_cfg.raw),
            plant_config_digest=config_digest(plant_cfg),
            code_path={**code_path(cascade), "plant": plant.code_path},
        )
        if out is None:
            return rec.finish(rows, meta)
        rec.finish_stream(rows)
        write_atomic(tmp / META_FILE, (json.dumps(meta.to_json(), indent=2, allow_nan=True) + "\n").encode())
    return RecordFile(path=Path(out), meta=meta)


#: The recorded signals the reaction estimate is computed from, in ``Cascade.reaction_rows``'s order.
_REACTION_ARGS = ("meas.q", "meas.dq", "signals.ddq", "meas.omega", "signals.domega", "cmd.f_z")


def _reaction_signals(cascade: Cascade) -> Callable[[dict[str, np.ndarray], int], None] | None:
    """The record's ``derive`` step that fills ``reaction.*`` from the measured state, the signals and the
    thrust of each sample the cascade ran (:meth:`Cascade.reaction_rows`); None for a controller without
    a reaction estimate.

    The estimate is a recorded diagnostic: where the model fails on a block, its rows stay NaN and a
    ``RuntimeWarning`` (once per run) names the error, and the run's record is kept."""
    rows_of = getattr(cascade, "reaction_rows", None)
    if rows_of is None:
        return None
    warned = False

    def derive(b: dict[str, np.ndarray], rows: int) -> None:
        nonlocal warned
        ran = np.flatnonzero(np.isfinite(b["cmd.f_z"][:rows]))  # the last sample has no command
        if ran.size == 0:
            return
        args = [b[name][ran] for name in _REACTION_ARGS]
        try:
            force, torque = rows_of(*args)
        except Exception as exc:  # noqa: BLE001 - the record matters more than this diagnostic
            if not warned:
                warned = True
                warnings.warn(
                    f"reaction.force, reaction.torque: the controller's model failed to estimate them "
                    f"({type(exc).__name__}: {exc}); they stay NaN in this record",
                    RuntimeWarning,
                    stacklevel=2,
                )
            return
        b["reaction.force"][ran], b["reaction.torque"][ran] = force, torque

    return derive


def _limits_of(cascade: Cascade) -> dict | None:
    limits = getattr(cascade, "limits", None)
    return None if limits is None else limits.to_json()


#: Signals that end a run as Ctrl-C does (partial record, INTERRUPTED): ``timeout``, a closed terminal.
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


class _StopSignals:
    """The handler of the stop signals: ``KeyboardInterrupt`` at once, or at the end of a :meth:`held`
    block for a signal that arrives inside one."""

    def __init__(self) -> None:
        self._depth = 0
        self._pending: int | None = None

    def handle(self, signum: int, frame: object) -> None:
        if self._depth:
            self._pending = signum
            return
        raise self.interrupt(signum)

    @staticmethod
    def interrupt(signum: int) -> KeyboardInterrupt:
        # SIGINT as Python's own handler raises it; the others carry their name for the run's message.
        if signum == signal.SIGINT:
            return KeyboardInterrupt()
        return KeyboardInterrupt(signal.Signals(signum).name)

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            # Raised however the block ends (over an exception of its own, which becomes its context), so
            # that a held stop is never left over for a later block.
            if not self._depth and self._pending is not None:
                signum, self._pending = self._pending, None
                raise self.interrupt(signum)


_STOPS = _StopSignals()


def catch_stop_signals() -> Callable[[], None]:
    """Make SIGTERM and SIGHUP raise ``KeyboardInterrupt(signal name)`` as SIGINT does; returns the
    function that restores the previous handlers.

    SIGINT is taken over too where Python's own handler has it (it still raises a bare
    ``KeyboardInterrupt``), so that :func:`stop_signals_held` can hold back any of the three. Only in the
    main thread (Python delivers signals there); elsewhere nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    taken = list(STOP_SIGNALS)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        taken.append(signal.SIGINT)
    previous = {s: signal.signal(s, _STOPS.handle) for s in taken}

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h)

    return restore


def stop_signals_held() -> contextlib.AbstractContextManager[None]:
    """A block that a stop signal caught by :func:`catch_stop_signals` does not interrupt: its
    ``KeyboardInterrupt`` is raised when the outermost such block ends, however it ends (an exception of
    the block's own becomes the interrupt's context). The runner hands a full chunk to the record's file
    inside one, so a stop never leaves the chunk written but not counted.

    Returns
    -------
    contextlib.AbstractContextManager
        The block.
    """
    return _STOPS.held()


def _delay_steps(setting: str | float, call_s: float, h: float, period_steps: int) -> int:
    """Physics steps the previous command stays on: ``sim.compute_delay`` rounded up, at most a period."""
    if setting == "none":
        return 0
    seconds = call_s if setting == "measured" else float(setting)
    return min(period_steps, max(0, math.ceil(seconds / h - 1e-9)))


class _CommandRows:
    """The command, target and loop signals of one sample, written into the record buffers."""

    def __init__(self, rec: RecordBuilder, cfg: Config):
        b = rec.buf
        self.fz, self.tau, self.tau_arm, self.u_star = (
            b["cmd.f_z"],
            b["cmd.tau"],
            b["cmd.tau_arm"],
            b["cmd.u_star"],
        )
        self.thrusts = b["cmd.thrusts"]
        rot = cfg.uam.uav.rotors
        self._A = allocation_matrix(rot)
        self._t_min, self._t_max = rot.thrust_min, rot.thrust_max
        self.euler, self.omega = b["target.euler"], b["target.omega"]
        self.domega, self.ddq, self.step = b["signals.domega"], b["signals.ddq"], b["time.step"]
        # The statuses go in as codes (a float write costs less than a string's); the builder decodes them.
        self._status_rows, status_cols = rec.packs["status"], rec.columns("status")
        self._status_code, self._codes = rec.status_code, {}
        tubes = {
            lp: (rec.packs[f"tube.{lp}"], b[f"rate.{lp}.exceeded"], b[f"offset.{lp}.exceeded"])
            for lp in ("attitude", "arm")
        }
        # Per loop its time, status column, fallback and (the tube loops) tube buffers: one pass per info.
        self.loops = [
            (lp, b[f"time.{lp}"], status_cols[f"status.{lp}"].start, b[f"fallback.{lp}"], tubes.get(lp))
            for lp in LOOPS
        ]

    def record(self, k: int, u, info) -> bool:
        """Write row ``k`` of command ``u`` and its info; return whether every entry of ``u`` is finite."""
        if isinstance(u, RotorCommand):
            finite = _finite_sum(0.0, u.thrusts, u.tau_arm) or _finite(u.thrusts, u.tau_arm)
            thrusts = np.clip(u.thrusts, self._t_min, self._t_max)
            w = self._A @ thrusts  # the wrench the (clipped) thrusts produce
            self.thrusts[k] = thrusts
            self.fz[k], self.tau[k] = w[0], w[1:]
        else:
            finite = _finite_sum(u.f_z, u.tau, u.tau_arm) or (
                math.isfinite(u.f_z) and _finite(u.tau, u.tau_arm)
            )
            self.fz[k], self.tau[k] = u.f_z, u.tau
        self.tau_arm[k] = u.tau_arm
        if (u_star := getattr(info, "u_star", None)) is not None:
            self.u_star[k] = u_star
        if (target := getattr(info, "target", None)) is not None:
            self.euler[k], self.omega[k] = target.euler, target.omega
        if (sig := getattr(info, "signals", None)) is not None:
            self.domega[k], self.ddq[k] = sig.domega, sig.ddq
        self.step[k] = info.step_time_s
        status_row, codes = self._status_rows[k], self._codes
        for lp, b_time, c_status, b_fallback, tube in self.loops:
            li = getattr(info, lp, None)
            if li is None:
                continue
            b_time[k] = li.solve_time_s
            code = codes.get(li.status)
            if code is None:
                code = codes[li.status] = self._status_code(li.status)
            status_row[c_status] = code
            b_fallback[k] = li.fallback
            if tube is None or not (details := li.details):
                continue
            samples, exceeded, offset_exceeded = tube
            sample = details.get("tube_now")
            if sample is not None:
                samples[k] = sample.row
            if "rate_exceeded" in details:
                exceeded[k] = details["rate_exceeded"]
            if "offset_exceeded" in details:
                offset_exceeded[k] = details["offset_exceeded"]
        return finite

    def wrench_of(self, k: int, u: RotorCommand):
        """The body-wrench command of row ``k`` (the wrench ``u``'s thrusts produce), for a wrench plant."""
        from aeromanip.types import Inputs

        return Inputs(f_z=self.fz[k], tau=self.tau[k].copy(), tau_arm=u.tau_arm)
