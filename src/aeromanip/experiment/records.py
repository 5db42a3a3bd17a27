"""Trajectory records: named signals of one run, saved as ``record.npz`` plus ``meta.json``, or streamed
to ``record.parquet`` while the run goes (:mod:`aeromanip.experiment.stream`); :func:`load_record` reads both.

Signals are sampled once per base control period at ``t_k = k·dt`` (before the command computed at t_k
is applied). Every signal is an array whose first axis is time; the catalogue is :data:`SIGNALS`.
A loop that did not run at a sample has NaN time, empty status and ``False`` fallback there; a signal a
controller does not have (an attitude target, an LMPC force, a tube, commanded rotor thrusts of a wrench
command) is NaN throughout, and metrics built on it are null.

Commands come in two kinds: a body wrench ``(f_z, tau)`` that the plant allocates to the rotors (the
cascades), or rotor thrusts directly (``cmd.thrusts``; the whole-body NMPC). ``cmd.f_z`` and ``cmd.tau``
are the wrench commanded either way: for a thrust command, the wrench its thrusts (clipped to their limits)
produce.

Files are written atomically (a temporary file in the same folder, then ``os.replace``): a reader never
sees half a record, and an interrupted write leaves the previous file intact.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aeromanip.experiment.status import ExitStatus

__all__ = [
    "SIGNALS",
    "LOOPS",
    "RunMeta",
    "Record",
    "RecordBuilder",
    "save_record",
    "load_record",
    "write_atomic",
]

#: The loops whose time, status and fallback are recorded: the cascades' three loops and the whole-body NMPC.
LOOPS = ("outer", "attitude", "arm", "whole_body")

#: name -> (shape after the time axis; "n" = number of joints, "r" = number of rotors), unit, description.
SIGNALS: dict[str, tuple[tuple[str, ...], str, str]] = {
    "t": ((), "s", "sample time"),
    **{
        f"{kind}.{k}": (shape, unit, f"{what} {desc}")
        for kind, what in (("state", "true"), ("meas", "measured"))
        for k, shape, unit, desc in (
            ("pos", ("3",), "m", "position, inertial"),
            ("vel", ("3",), "m/s", "velocity, inertial"),
            ("euler", ("3",), "rad", "ZYX Euler angles (phi, theta, psi)"),
            ("omega", ("3",), "rad/s", "body rates"),
            ("q", ("n",), "rad", "joint angles"),
            ("dq", ("n",), "rad/s", "joint rates"),
        )
    },
    "ref.pos": (("3",), "m", "reference position"),
    "ref.vel": (("3",), "m/s", "reference velocity"),
    "ref.acc": (("3",), "m/s^2", "reference acceleration"),
    "ref.yaw": ((), "rad", "reference yaw"),
    "ref.q": (("n",), "rad", "reference joint angles"),
    "ref.dq": (("n",), "rad/s", "reference joint rates"),
    "target.euler": (("3",), "rad", "attitude target of the outer loop (eta_r)"),
    "target.omega": (("3",), "rad/s", "body-rate target of the outer loop (omega_r)"),
    "cmd.f_z": ((), "N", "commanded thrust"),
    "cmd.tau": (("3",), "N m", "commanded body torque"),
    "cmd.tau_arm": (("n",), "N m", "commanded joint torques"),
    "cmd.u_star": (("3",), "N", "LMPC force u* (inertial)"),
    "cmd.thrusts": (("r",), "N", "commanded rotor thrusts of a thrust-commanding controller (NaN otherwise)"),
    "applied.thrusts": (("r",), "N", "rotor thrusts acting (after allocation, motor lag, limits)"),
    "applied.f_z": ((), "N", "thrust acting (after allocation, motor lag, limits)"),
    "applied.tau": (("3",), "N m", "body torque acting"),
    "applied.tau_arm": (("n",), "N m", "joint torques acting (clipped)"),
    "reaction.force": (("3",), "N", "arm reaction force on the UAV, RNE estimate from measurements, body"),
    "reaction.torque": (
        ("3",),
        "N m",
        "arm reaction torque on the UAV, RNE estimate from measurements, body",
    ),
    "signals.domega": (("3",), "rad/s^2", "body angular acceleration estimate (backward difference)"),
    "signals.ddq": (("n",), "rad/s^2", "joint acceleration estimate (backward difference)"),
    "time.step": ((), "s", "wall time of the whole cascade call"),
    **{f"time.{lp}": ((), "s", f"wall time of the {lp} loop (NaN: not run)") for lp in LOOPS},
    **{f"status.{lp}": ((), "", f"status of the {lp} loop ('': not run)") for lp in LOOPS},
    **{f"fallback.{lp}": ((), "", f"the {lp} loop fell back") for lp in LOOPS},
    # Tube controllers only (NaN elsewhere): the cross-section of the tube at this sample as predicted one
    # loop period earlier — x̃(1|k−1) and the interval hull of x̃(1|k−1) ⊕ R(1|k−1) — and containment.
    **{
        f"tube.{lp}.{k}": ((size,), unit, f"{what} of the {lp} tube at this sample ({desc})")
        for lp, size, unit, desc in (
            ("attitude", "3", "rad/s", "p, q, r"),
            ("arm", "2n", "rad, rad/s", "q, dq"),
        )
        for k, what in (("nominal", "nominal prediction"), ("lo", "lower bound"), ("hi", "upper bound"))
    },
    **{
        f"tube.{lp}.inside": ((), "", f"1 when the {lp} state lay inside its tube, 0 outside")
        for lp in ("attitude", "arm")
    },
    **{
        f"rate.{lp}.exceeded": (
            (),
            "",
            f"1 when the measured {lp} parameter change exceeded the assumed bound",
        )
        for lp in ("attitude", "arm")
    },
    **{
        f"offset.{lp}.exceeded": (
            (),
            "",
            f"1 when the acceleration the {lp} input offset assumed for the period that just ended was off "
            "the measured mean by more than its bound (ddq_error, domega_error)",
        )
        for lp in ("attitude", "arm")
    },
}


@dataclass(frozen=True)
class RunMeta:
    """What a record needs to be understood and reproduced.

    Attributes
    ----------
    scenario : str
        Scenario name.
    scenario_version : int
        Its version.
    scenario_digest : str
        Hash of its parameters.
    scenario_params : Mapping
        The scenario's parameters (its TOML as a table).
    controller : str
        Registered controller name.
    seed : int
        Seed of the plant's random streams (noise, gusts).
    duration_s : float
        Requested duration, s.
    control_dt_s : float
        Base control period, s.
    rates : Mapping
        Loop periods, s (``outer``, ``attitude``, ``arm``, ``physics``).
    status : str
        :class:`ExitStatus` value.
    message : str
        Why the run stopped (empty when complete).
    steps : int
        Samples recorded.
    wall_time_s : float
        Wall time of the closed loop, s.
    real_time_factor : float
        Simulated time / wall time.
    config : Mapping
        The configuration as a table.
    config_source : str
        Its file or name.
    commit : str
        Git commit of the source tree (``+dirty`` when it had local changes; "unknown" outside git).
    packages : Mapping
        Versions of the packages that shape the numbers (and Python).
    created : str
        ISO 8601 time of the run.
    actuator_limits : Mapping or None
        The limits the controller imposed (``f_z``, ``tau``, ``tau_arm``, ``rotor_thrust``, each
        ``[[min..], [max..]]``; and ``tau_authority``, what the rotors could produce), None when unknown.
    scenario_source : str
        Where the scenario came from: ``registry:NAME`` or the absolute path of its file.
    config_digest : str
        Hash of the controllers' parsed configuration.
    plant_config : Mapping or None
        The plant's configuration as a table when it differs from ``config`` (model mismatch), else None.
    plant_config_digest : str
        Hash of the plant's parsed configuration (equal to ``config_digest`` without mismatch).
    code_path : Mapping or None
        Which implementation ran: the loops' and the model's (:func:`aeromanip.controllers.cascade.code_path`)
        and ``"plant"``, the plant's period (:attr:`aeromanip.plant.Plant.code_path`); None when unknown.
    """

    scenario: str
    scenario_version: int
    scenario_digest: str
    scenario_params: Mapping[str, Any]
    controller: str
    seed: int
    duration_s: float
    control_dt_s: float
    rates: Mapping[str, float]
    status: str
    message: str
    steps: int
    wall_time_s: float
    real_time_factor: float
    config: Mapping[str, Any]
    config_source: str
    commit: str
    packages: Mapping[str, str]
    created: str
    actuator_limits: Mapping[str, Any] | None = None
    scenario_source: str = ""
    config_digest: str = ""
    plant_config: Mapping[str, Any] | None = None
    plant_config_digest: str = ""
    code_path: Mapping[str, str] | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``meta.json`` document."""
        return _jsonable(asdict(self))

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> RunMeta:
        """Read a ``meta.json`` document (fields a record written earlier lacks take their defaults).

        Parameters
        ----------
        d : Mapping
            The parsed document.

        Returns
        -------
        RunMeta
            The metadata.
        """
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


@dataclass(frozen=True)
class Record:
    """The named signals of one run and its metadata (see :data:`SIGNALS`).

    ``record["state.pos"]`` is a (K, 3) array; :attr:`t` the (K,) sample times. Arrays are read-only.

    Parameters
    ----------
    signals : Mapping of str to numpy.ndarray
        Each signal, time along the first axis.
    meta : RunMeta
        The run's metadata.
    """

    signals: Mapping[str, np.ndarray]
    meta: RunMeta = field(compare=False)

    def __post_init__(self) -> None:
        for a in self.signals.values():
            a.setflags(write=False)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; signals: {', '.join(sorted(self.signals))}") from None

    @property
    def names(self) -> list[str]:
        return sorted(self.signals)

    @property
    def t(self) -> np.ndarray:
        """(K,) sample times, s."""
        return self.signals["t"]

    @property
    def status(self) -> ExitStatus:
        return ExitStatus(self.meta.status)

    @property
    def n_joints(self) -> int:
        return int(self.signals["state.q"].shape[1])

    def equal_signals(self, other: Record, *, ignore: tuple[str, ...] = ("time.",)) -> bool:
        """True when every signal (except wall-time ones, prefix ``time.``) is bit-identical.

        Parameters
        ----------
        other : Record
            The record to compare with.
        ignore : tuple of str
            Prefixes of the signals left out of the comparison.

        Returns
        -------
        bool
            Whether the two records' signals are equal.
        """
        keys = [k for k in self.signals if not k.startswith(ignore)]
        if sorted(keys) != sorted(k for k in other.signals if not k.startswith(ignore)):
            return False
        return all(
            np.array_equal(self.signals[k], other.signals[k], equal_nan=_numeric(self.signals[k]))
            for k in keys
        )


_STATE_KEYS = ("pos", "vel", "euler", "omega", "q", "dq")


def _numeric(a: np.ndarray) -> bool:
    return a.dtype.kind in "fc"


def _dim(token: str, n_joints: int, n_rotors: int) -> int:
    """A shape token of :data:`SIGNALS`: an integer, ``n`` (joints), ``kn`` (k times the joints) or ``r``
    (rotors)."""
    if token == "r":
        return n_rotors
    if token.endswith("n"):
        return n_joints * int(token[:-1] or 1)
    return int(token)


class RecordBuilder:
    """Buffers the runner fills sample by sample: the whole run in memory, or one chunk streamed to disk.

    Without a sink the buffers hold ``capacity`` samples and :meth:`finish` truncates them to what was
    run. With a sink they hold one chunk of ``capacity`` samples: :meth:`slot` hands the chunk to the sink
    when it is full and starts the next in the same (reset) buffers, so memory does not grow with the run.

    With ``samples`` the runner writes the true state and the acting wrench as raw plant rows
    (:attr:`raw`, one :meth:`~aeromanip.plant.Plant.write_sample` per sample) instead of signal by
    signal; they are decoded into ``state.*`` (all but ``state.euler``) and ``applied.*`` a block at a
    time, when a chunk is handed on or the record finished. With ``meas_from_state`` as well, the
    measurement is the true state (no sensor noise) and ``meas.*`` are copied from ``state.*`` then.

    With ``packs`` the signals of each named pack share one float row per sample (:attr:`packs`, the
    signals' flattened values side by side in the order given, NaN until written), so a sample's values
    go in with one row write; they are decoded with the raw plant rows. A packed ``status.*`` signal holds
    the code of its string (:meth:`status_code`), a packed ``fallback.*`` signal 0 or 1.

    Parameters
    ----------
    capacity : int
        Samples the buffers hold (the whole run without a sink, one chunk with one).
    n_joints : int
        Number of joints.
    n_rotors : int
        Number of rotors.
    sink : object or None
        Where full chunks go (``sink.write(buffers, rows)``), or None to keep everything.
    samples : SampleLayout or None
        The plant's raw sample layout (:attr:`aeromanip.plant.Plant.sample_layout`), or None to have
        every signal written directly.
    meas_from_state : bool
        Whether ``meas.*`` are copies of ``state.*`` (needs ``samples``).
    packs : Mapping of str to sequence of str, optional
        Pack name -> the signals it holds (each in at most one pack, none of the raw plant rows').
    derive : callable, optional
        ``derive(buffers, rows)`` fills signals computed from others (a block at a time, after the rows
        are decoded), for the first ``rows`` rows of ``buffers`` (signal name -> array).
    """

    def __init__(
        self,
        capacity: int,
        n_joints: int,
        n_rotors: int = 6,
        sink: Any = None,
        samples: Any = None,
        meas_from_state: bool = False,
        packs: Mapping[str, Sequence[str]] | None = None,
        derive: Callable[[dict[str, np.ndarray], int], None] | None = None,
    ):
        if meas_from_state and samples is None:
            raise ValueError("meas_from_state needs the raw plant samples")
        self.capacity = capacity
        self.sink = sink
        self.base = 0  # sample index of the first row of the buffers
        self.buf: dict[str, np.ndarray] = {}
        for name, (shape, _, _) in SIGNALS.items():
            dims = tuple(_dim(s, n_joints, n_rotors) for s in shape)
            if name.startswith("status."):
                self.buf[name] = np.full((capacity, *dims), "", dtype="<U32")
            elif name.startswith("fallback."):
                self.buf[name] = np.zeros((capacity, *dims), dtype=bool)
            else:
                self.buf[name] = np.full((capacity, *dims), np.nan)
        self.samples = samples
        self.meas_from_state = meas_from_state
        self._derive = derive
        # NaN until written: a sample cut short (an interrupt) decodes to NaN as unwritten signals are.
        self.raw = None if samples is None else np.full((capacity, samples.width), np.nan)
        #: pack name -> (capacity, width) float rows; :meth:`columns` says where each signal sits.
        self.packs: dict[str, np.ndarray] = {}
        self._columns: dict[str, dict[str, slice]] = {}
        seen: set[str] = set()
        for pack, names in (packs or {}).items():
            cols, start = {}, 0
            for name in names:
                if name in seen or name not in self.buf:
                    raise ValueError(f"packs: {name!r} is not a signal or is in two packs")
                seen.add(name)
                width = int(np.prod(self.buf[name].shape[1:], dtype=int))
                cols[name] = slice(start, start + width)
                start += width
            self.packs[pack] = np.full((capacity, start), np.nan)
            self._columns[pack] = cols
        self._statuses: list[str] = []  # packed status strings by code
        self._status_codes: dict[str, int] = {}

    def columns(self, pack: str) -> dict[str, slice]:
        """Where each signal of ``pack`` sits in its rows (signal name -> column slice).

        Parameters
        ----------
        pack : str
            A pack name given to the constructor.

        Returns
        -------
        dict of str to slice
            The columns of each signal, in the pack's order.
        """
        return dict(self._columns[pack])

    def status_code(self, status: str) -> int:
        """The code a packed ``status.*`` signal stores for ``status`` (a new code for a new string).

        Parameters
        ----------
        status : str
            A loop status.

        Returns
        -------
        int
            Its code, 0, 1, ... in order of first appearance.
        """
        code = self._status_codes.get(status)
        if code is None:
            code = self._status_codes[status] = len(self._statuses)
            self._statuses.append(status)
        return code

    def slot(self, k: int) -> int:
        """The buffer row of sample ``k`` (samples come in order); with a sink, flushes a full chunk first.

        Parameters
        ----------
        k : int
            Sample index from the start of the run.

        Returns
        -------
        int
            The row of the buffers to write it into.
        """
        j = k - self.base
        if j >= self.capacity and self.sink is not None:
            self._flush(self.capacity)
            j = k - self.base
        return j

    def _decode(self, rows: int) -> None:
        """Fill the signals kept as raw plant rows or packed, then the derived ones, for the first ``rows``
        rows."""
        if rows <= 0:
            return
        self._unpack(rows)
        b = self.buf
        if self.samples is not None:
            d = self.samples.decode(self.raw[:rows])
            for key in ("pos", "vel", "omega", "q", "dq"):
                b[f"state.{key}"][:rows] = getattr(d, key)
            for key in ("thrusts", "f_z", "tau", "tau_arm"):
                b[f"applied.{key}"][:rows] = getattr(d, key)
            if self.meas_from_state:
                for key in _STATE_KEYS:
                    b[f"meas.{key}"][:rows] = b[f"state.{key}"][:rows]
        if self._derive is not None:
            self._derive(b, rows)

    def _unpack(self, rows: int) -> None:
        """Copy the packed signals of the first ``rows`` rows into their buffers."""
        for pack, cols in self._columns.items():
            block = self.packs[pack][:rows]
            for name, sl in cols.items():
                dst = self.buf[name]
                part = block[:, sl].reshape((rows, *dst.shape[1:]))
                if dst.dtype.kind == "U":
                    # Codes index the strings; a row not written (NaN) is the empty status.
                    table = np.array([*self._statuses, ""], dtype=dst.dtype)
                    codes = np.where(np.isnan(part), len(self._statuses), part).astype(np.intp)
                    dst[:rows] = table[codes]
                elif dst.dtype.kind == "b":
                    dst[:rows] = np.nan_to_num(part, nan=0.0) != 0.0
                else:
                    dst[:rows] = part

    def _flush(self, rows: int) -> None:
        self._decode(rows)
        self.sink.write(self.buf, rows)
        self.base += rows
        for name, a in self.buf.items():
            if name.startswith("status."):
                a.fill("")
            elif name.startswith("fallback."):
                a.fill(False)
            else:
                a.fill(np.nan)
        if self.raw is not None:
            self.raw.fill(np.nan)
        for block in self.packs.values():
            block.fill(np.nan)

    def finish(self, steps: int, meta: RunMeta) -> Record:
        """The record of the first ``steps`` samples (in memory: no sink).

        Parameters
        ----------
        steps : int
            Samples run.
        meta : RunMeta
            The run's metadata.

        Returns
        -------
        Record
            The record.
        """
        if self.sink is not None:
            raise ValueError("a streamed record is finished with finish_stream")
        self._decode(steps)
        self.raw = None  # decoded: freed before the signals are copied (peak memory as without raw rows)
        self.packs = {}
        return Record(signals={k: v[:steps].copy() for k, v in self.buf.items()}, meta=meta)

    def finish_stream(self, steps: int) -> None:
        """Hand the sink the samples not yet written, up to ``steps`` in all, and close it.

        Parameters
        ----------
        steps : int
            Samples run.
        """
        self._flush(steps - self.base)
        self.sink.close()


# ------------------------------------------------------------------------------------------------
# Files
# ------------------------------------------------------------------------------------------------
def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``.

    Parameters
    ----------
    path : pathlib.Path
        The file to write.
    data : bytes
        Its content.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; a record is an ordinary file
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def save_record(record: Record, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``out_dir/record.npz`` (signals) and ``out_dir/meta.json`` atomically; create ``out_dir``.

    Parameters
    ----------
    record : Record
        The record.
    out_dir : str or pathlib.Path
        The folder.

    Returns
    -------
    tuple of pathlib.Path
        The two paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bio = io.BytesIO()
    np.savez_compressed(bio, **dict(record.signals))
    npz, meta = out / "record.npz", out / "meta.json"
    write_atomic(npz, bio.getvalue())
    write_atomic(meta, (json.dumps(record.meta.to_json(), indent=2, allow_nan=True) + "\n").encode())
    return npz, meta


def load_record(out_dir: str | Path) -> Record:
    """Read the record in ``out_dir`` into memory: a streamed one (``record.parquet``, see
    :mod:`aeromanip.experiment.stream`) or one written by :func:`save_record` (``record.npz``).

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The run's folder.

    Returns
    -------
    Record
        The record.
    """
    from aeromanip.experiment.stream import RecordFile, is_streamed

    out = Path(out_dir)
    if is_streamed(out):
        return RecordFile.open(out).load()
    with np.load(out / "record.npz", allow_pickle=False) as z:
        signals = {k: z[k] for k in z.files}
    meta = RunMeta.from_json(json.loads((out / "meta.json").read_text()))
    return Record(signals=signals, meta=meta)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x
