"""Videos of recorded runs: the record replayed in the MuJoCo model of its own configuration.

Nothing is simulated again: every frame sets the model's generalized positions from the record, interpolated
between its samples (position and joint angles linearly, the attitude by spherical linear interpolation of
the unit quaternion), and runs only MuJoCo's kinematics. The reference path is drawn black and the end
effector's path so far in the controller's colour (:mod:`aeromanip.reporting.colors`); the time, the
controller and the loops' statuses at that sample are written on the frame (Pillow). Frames are encoded by
imageio with the ffmpeg that imageio-ffmpeg ships (H.264 for ``.mp4``, VP9 for ``.webm``) and the file is
written atomically.

:func:`render_runs` puts several runs side by side in one video (one tile each, same time axis).

MuJoCo must have an OpenGL backend: :func:`aeromanip.gl.choose_gl_backend` picks one before ``mujoco`` is
imported (the command line calls it first).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from aeromanip.experiment.records import Record
from aeromanip.params import Config, ConfigError
from aeromanip.plant.mjcf import CAMERAS, build_mjcf
from aeromanip.plant.render import add_polyline, make_renderer, set_scene_effects
from aeromanip.reporting.colors import controller_rgba
from aeromanip.rotations import euler_to_matrix, matrix_to_quat

__all__ = [
    "VIDEO_CAMERAS",
    "VideoOptions",
    "VideoResult",
    "frame_times",
    "slerp",
    "replay_qpos",
    "render_video",
    "render_runs",
    "progress_bar",
]

#: Cameras a video can use: the model's (:data:`aeromanip.plant.mjcf.CAMERAS`) and ``scene``, a fixed
#: camera placed so that the whole reference path and the flown path are in view.
VIDEO_CAMERAS = (*CAMERAS, "scene")

Progress = Callable[[int, int], None]

_CODECS = {".mp4": ("libx264", ["-preset", "veryfast", "-crf", "23", "-movflags", "+faststart"]),
           ".webm": ("libvpx-vp9", ["-deadline", "realtime", "-cpu-used", "8", "-b:v", "1M"])}  # fmt: skip
_TRACE_POINTS = 250  # the most segments of each drawn path (the reference; the trace of the end effector)


@dataclass(frozen=True)
class VideoOptions:
    """How a video is made.

    Attributes
    ----------
    width : int
        Width of one run's tile, pixels, in [16, 1920] (multiples of 16 encode without resizing).
    height : int
        Height of one run's tile, pixels, in [16, 1920] (multiples of 16 encode without resizing).
    fps : float
        Frames per second of the video, in [1, 240].
    speed : float
        Simulated seconds per second of video, in [0.01, 100] (2.0: twice as fast as real time).
    camera : str
        One of :data:`VIDEO_CAMERAS`.
    shadows : bool
        MuJoCo's shadow pass (a second render of the scene; off by default so that a 40 s run at
        640 x 480, 30 fps renders well within a minute).
    reflections : bool
        MuJoCo's floor-reflection pass (a second render of the scene; off by default, as ``shadows``).
    trace : bool
        Draw the reference path and the end effector's path.
    antialias : bool
        4x multisampling (measured on the CPU renderer: 66 ms per 640 x 480 frame against 30 ms
        without, which is the default).

    Raises
    ------
    ConfigError
        A field out of its range, or an unknown camera; the message names the field.
    """

    width: int = 640
    height: int = 480
    fps: float = 30.0
    speed: float = 1.0
    camera: str = "chase"
    shadows: bool = False
    reflections: bool = False
    trace: bool = True
    antialias: bool = False

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 16 <= v <= 1920):
                raise ConfigError(name, "an integer number of pixels in [16, 1920]", v)
        if not (np.isfinite(self.fps) and 1.0 <= self.fps <= 240.0):
            raise ConfigError("fps", "frames per second in [1, 240]", self.fps)
        if not (np.isfinite(self.speed) and 0.01 <= self.speed <= 100.0):
            raise ConfigError("speed", "a playback speed in [0.01, 100] (1.0: real time)", self.speed)
        if self.camera not in VIDEO_CAMERAS:
            raise ConfigError("camera", f"one of {', '.join(VIDEO_CAMERAS)}", self.camera)


@dataclass(frozen=True)
class VideoResult:
    """A written video: its file, frames, duration, size and the wall time it took.

    Attributes
    ----------
    path : Path
        The video file.
    frames : int
        Frames written.
    duration_s : float
        Duration of the video, frames / fps, s.
    width : int
        Width of the video, pixels (the tiles side by side).
    height : int
        Height of the video, pixels.
    wall_s : float
        Wall time of the rendering and encoding, s.
    """

    path: Path
    frames: int
    duration_s: float
    width: int
    height: int
    wall_s: float


def frame_times(t_end: float, fps: float, speed: float) -> np.ndarray:
    """Simulated times of the frames: ``k · speed / fps`` for every frame up to ``t_end``.

    The video lasts ``F / fps`` s with ``F = floor(t_end · fps / speed) + 1`` (the first frame at t = 0).

    Parameters
    ----------
    t_end : float
        Last simulated time to show, s.
    fps : float
        Frames per second of the video.
    speed : float
        Simulated seconds per second of video.

    Returns
    -------
    np.ndarray
        Simulated times, s, shape (F,).
    """
    count = int(np.floor(t_end * fps / speed + 1e-9)) + 1
    return np.arange(count) * (speed / fps)


def slerp(q0: np.ndarray, q1: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions, row by row, along the shorter arc.

    Parameters
    ----------
    q0 : np.ndarray
        Start unit quaternions (w, x, y, z), shape (F, 4).
    q1 : np.ndarray
        End unit quaternions (w, x, y, z), shape (F, 4).
    a : np.ndarray
        Fractions in [0, 1] (0: q0, 1: q1), shape (F,).

    Returns
    -------
    np.ndarray
        Unit quaternions (w, x, y, z), shape (F, 4).
    """
    q0 = np.asarray(q0, float)
    q1 = np.asarray(q1, float).copy()
    a = np.asarray(a, float)[:, None]
    dot = np.sum(q0 * q1, axis=1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)  # q and -q are the same rotation: take the shorter way
    dot = np.abs(dot).clip(max=1.0)
    theta = np.arccos(dot)
    s = np.sin(theta)
    near = s < 1e-9  # (almost) equal: linear interpolation is exact to round-off there
    safe = np.where(near, 1.0, s)
    w0 = np.where(near, 1.0 - a, np.sin((1.0 - a) * theta) / safe)
    w1 = np.where(near, a, np.sin(a * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _valid_samples(record: Record) -> np.ndarray:
    ok = np.isfinite(record["state.pos"]).all(axis=1) & np.isfinite(record["state.euler"]).all(axis=1)
    return ok & np.isfinite(record["state.q"]).all(axis=1)


def replay_qpos(record: Record, times: np.ndarray) -> np.ndarray:
    """MuJoCo ``qpos`` (F, 7 + n) of the record at ``times`` (s), interpolated between its samples.

    Position and joint angles are interpolated linearly, the attitude by :func:`slerp` between the
    quaternions of the samples' ZYX Euler angles. Times outside the record hold its first or last sample
    with finite values.

    Parameters
    ----------
    record : Record
        The run; samples with a non-finite position, attitude or joint angle are skipped.
    times : np.ndarray
        Simulated times, s, shape (F,).

    Returns
    -------
    np.ndarray
        MuJoCo ``qpos`` (position, quaternion w, x, y, z, joint angles), shape (F, 7 + n).

    Raises
    ------
    ValueError
        The record has no sample with a finite state.
    """
    keep = _valid_samples(record)
    t = record.t[keep]
    if t.size == 0:
        raise ValueError("the record has no sample with a finite state to replay")
    pos, euler, q = record["state.pos"][keep], record["state.euler"][keep], record["state.q"][keep]
    quat = np.array([matrix_to_quat(euler_to_matrix(e)) for e in euler])
    tt = np.clip(np.asarray(times, float), t[0], t[-1])
    hi = np.clip(np.searchsorted(t, tt, side="right"), 1, max(1, t.size - 1))
    lo = hi - 1
    if t.size == 1:
        lo = hi = np.zeros_like(hi)
    span = np.where(t[hi] > t[lo], t[hi] - t[lo], 1.0)
    a = np.clip((tt - t[lo]) / span, 0.0, 1.0)
    lin = lambda x: x[lo] + a[:, None] * (x[hi] - x[lo])  # noqa: E731
    return np.hstack([lin(pos), slerp(quat[lo], quat[hi], a), lin(q)])


def progress_bar(label: str = "render") -> Progress | None:
    """A one-line progress bar on stderr (None when stderr is not a terminal).

    Parameters
    ----------
    label : str, optional
        Text shown before the bar.

    Returns
    -------
    callable or None
        Called with (frames done, frames in all); None when stderr is not a terminal.
    """
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        width = 30
        k = int(width * done / max(total, 1))
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r  {label} [{'#' * k}{'.' * (width - k)}] frame {done}/{total}{end}")
        sys.stderr.flush()

    return show


# ------------------------------------------------------------------------------------------------
# One run's tile
# ------------------------------------------------------------------------------------------------
class _Tile:
    """The model, renderer and precomputed paths of one record."""

    def __init__(self, record: Record, label: str, opts: VideoOptions):
        cfg = Config.from_dict(record.meta.config, source=f"record of {label}")
        xml = build_mjcf(cfg.uam, cfg.sim.physics_dt, "wrench", "RK4")
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, opts.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, opts.height)
        self.model.vis.quality.offsamples = 4 if opts.antialias else 0
        self.data = mujoco.MjData(self.model)
        self.record, self.label, self.opts = record, label, opts
        self.renderer = make_renderer(self.model, opts.width, opts.height)
        set_scene_effects(self.renderer.scene, shadows=opts.shadows, reflections=opts.reflections)
        self.ee = self.model.site("ee").id
        keep = _valid_samples(record)
        self.t = record.t[keep]
        qpos = replay_qpos(record, self.t)
        self.ee_path = np.empty((self.t.size, 3))
        for k, qp in enumerate(qpos):  # kinematics only, at the record's own samples
            self.data.qpos[:] = qp
            mujoco.mj_kinematics(self.model, self.data)
            self.ee_path[k] = self.data.site_xpos[self.ee]
        ref = record["ref.pos"][keep]
        self.ref_path = ref[:: max(1, ref.shape[0] // _TRACE_POINTS)]
        self.trace_step = max(1, self.t.size // _TRACE_POINTS)
        self.rgba = np.array(controller_rgba(record.meta.controller or label))
        self.camera: str | mujoco.MjvCamera = opts.camera
        if opts.camera == "scene":
            self.camera = _scene_camera(np.vstack([ref, record["state.pos"][keep], self.ee_path]))
        status = {lp: record.signals.get(f"status.{lp}") for lp in ("outer", "attitude", "arm")}
        self.status = {k: v for k, v in status.items() if v is not None}
        self.final = record.meta.status or ""

    def frame(self, qpos: np.ndarray, t: float) -> np.ndarray:
        self.data.qpos[:] = qpos
        mujoco.mj_fwdPosition(self.model, self.data)  # kinematics, CoM (trackcom cameras), cameras
        self.renderer.update_scene(self.data, camera=self.camera)
        if self.opts.trace:
            scene = self.renderer.scene
            add_polyline(scene, self.ref_path, np.array([0.05, 0.05, 0.05, 0.9]), 1.0)
            upto = int(np.searchsorted(self.t, t, side="right"))
            pts = self.ee_path[: upto : self.trace_step]
            if upto:
                pts = np.vstack([pts, self.data.site_xpos[self.ee][None, :]])
            add_polyline(scene, pts, self.rgba, 1.0)
        return self.renderer.render()

    def caption(self, t: float) -> list[str]:
        k = int(np.clip(np.searchsorted(self.record.t, t, side="right") - 1, 0, self.record.t.size - 1))
        loops = "  ".join(f"{lp} {str(v[k]) or '-'}" for lp, v in self.status.items())
        end = self.t[-1] if self.t.size else 0.0
        last = f"  [{self.final}]" if t >= end - 1e-9 and self.final else ""
        return [f"{self.label}   t = {t:6.2f} s{last}", loops]

    def close(self) -> None:
        self.renderer.close()


def _scene_camera(points: np.ndarray) -> mujoco.MjvCamera:
    """A free camera looking at the middle of ``points`` (m) from far enough to see them all."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    pts = points[np.isfinite(points).all(axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cam.lookat[:] = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1.0)
    cam.distance = 1.15 * radius / np.tan(np.radians(22.5))
    cam.azimuth, cam.elevation = -60.0, -25.0
    return cam


def _overlay(frame: np.ndarray, lines: Sequence[str], color: tuple[float, ...]) -> np.ndarray:
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    size = max(10, frame.shape[0] // 30)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the bitmap font, one size
        font = ImageFont.load_default()
    pad = size // 3
    h = (size + pad) * len(lines) + pad
    draw.rectangle([0, 0, frame.shape[1], h], fill=(255, 255, 255))
    draw.rectangle([0, 0, pad, h], fill=tuple(int(255 * c) for c in color[:3]))
    for i, text in enumerate(lines):
        draw.text((2 * pad, pad + i * (size + pad)), text, fill=(0, 0, 0), font=font)
    return np.asarray(img)


# ------------------------------------------------------------------------------------------------
# Writing
# ------------------------------------------------------------------------------------------------
def render_runs(
    records: Sequence[tuple[str, Record]],
    out: str | Path,
    opts: VideoOptions = VideoOptions(),
    progress: Progress | None = None,
) -> VideoResult:
    """One video of ``records`` side by side (label, record), replayed over the longest record.

    Parameters
    ----------
    records : sequence of (str, Record)
        (label, record) pairs, left to right; each is replayed in the model of its own config.
    out : str or Path
        The video file (``.mp4``: H.264; ``.webm``: VP9); written atomically, folders created.
    opts : VideoOptions, optional
        Size of one tile, frame rate, speed, camera and effects.
    progress : callable or None, optional
        Called with (frames done, frames in all) after each frame.

    Returns
    -------
    VideoResult
        The file, its frame count and duration, the wall time.

    Raises
    ------
    ConfigError
        An unknown file suffix, or no record.
    RenderingUnavailable
        No OpenGL backend.
    """
    import imageio.v2 as imageio

    out = Path(out)
    if out.suffix not in _CODECS:
        raise ConfigError("out", f"a video file ending in {' or '.join(_CODECS)}", str(out))
    if not records:
        raise ConfigError("records", "at least one run to render", "none")
    w0 = time.perf_counter()
    tiles = [_Tile(rec, label, opts) for label, rec in records]
    try:
        t_end = max(float(tile.t[-1]) for tile in tiles)
        times = frame_times(t_end, opts.fps, opts.speed)
        qpos = [replay_qpos(tile.record, times) for tile in tiles]
        codec, params = _CODECS[out.suffix]
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=out.parent)
        os.close(fd)
        try:
            writer = imageio.get_writer(
                tmp,
                format="FFMPEG",
                mode="I",
                fps=opts.fps,
                codec=codec,
                pixelformat="yuv420p",
                macro_block_size=16,
                ffmpeg_log_level="error",
                output_params=params,
            )
            with writer:
                for f, t in enumerate(times):
                    parts = []
                    for tile, qp in zip(tiles, qpos):
                        img = tile.frame(qp[f], float(t))
                        parts.append(_overlay(img, tile.caption(float(t)), tile.rgba))
                    writer.append_data(np.hstack(parts) if len(parts) > 1 else parts[0])
                    if progress is not None:
                        progress(f + 1, times.size)
            os.chmod(tmp, 0o644)
            os.replace(tmp, out)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    finally:
        for tile in tiles:
            tile.close()
    return VideoResult(
        out, int(times.size), times.size / opts.fps, opts.width * len(tiles), opts.height,
        time.perf_counter() - w0,
    )  # fmt: skip


def render_video(
    record: Record,
    out: str | Path,
    opts: VideoOptions = VideoOptions(),
    progress: Progress | None = None,
    label: str | None = None,
) -> VideoResult:
    """The video of one run (see :func:`render_runs`).

    Parameters
    ----------
    record : Record
        The run, replayed in the model of its own config.
    out : str or Path
        The video file (``.mp4``: H.264; ``.webm``: VP9); written atomically, folders created.
    opts : VideoOptions, optional
        Size, frame rate, speed, camera and effects.
    progress : callable or None, optional
        Called with (frames done, frames in all) after each frame.
    label : str or None, optional
        Caption of the run; None uses the record's controller (``"run"`` where it has none).

    Returns
    -------
    VideoResult
        The file, its frame count and duration, the wall time.

    Raises
    ------
    ConfigError
        An unknown file suffix.
    RenderingUnavailable
        No OpenGL backend.
    """
    return render_runs([(label or record.meta.controller or "run", record)], out, opts, progress)
