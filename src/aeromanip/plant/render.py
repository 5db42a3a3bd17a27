"""Offscreen rendering of the plant and a dependency-free PNG writer.

MuJoCo picks its OpenGL backend from the ``MUJOCO_GL`` environment variable when ``mujoco`` is first
imported: headless machines need ``MUJOCO_GL=egl`` (GPU or Mesa EGL) or ``MUJOCO_GL=osmesa`` (CPU,
Debian package ``libosmesa6``).
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["RenderingUnavailable", "OffscreenRenderer", "save_png"]


class RenderingUnavailable(RuntimeError):
    """No usable OpenGL backend for offscreen rendering; the message names the fix."""


def _fix_hint(exc: BaseException) -> str:
    current = os.environ.get("MUJOCO_GL")
    return (
        f"offscreen rendering needs an OpenGL backend (MUJOCO_GL={current!r} failed: {exc}). "
        "Set MUJOCO_GL=egl (GPU or Mesa EGL drivers) or MUJOCO_GL=osmesa (apt install libosmesa6) "
        "in the environment before Python imports mujoco."
    )


class OffscreenRenderer:
    """Lazily created ``mujoco.Renderer``s, one per image size, for one model.

    Parameters
    ----------
    model : the MuJoCo model.
    """

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def render(self, data: mujoco.MjData, camera: str | int | None, width: int, height: int) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of ``data`` from ``camera`` (name, id, or None: free camera)."""
        key = (int(width), int(height))
        r = self._renderers.get(key)
        if r is None:
            try:
                r = mujoco.Renderer(self.model, height=key[1], width=key[0])
            except ValueError:
                raise  # size larger than the offscreen buffer: a usage error, not a missing backend
            except Exception as exc:  # noqa: BLE001 - any GL failure means: no backend
                raise RenderingUnavailable(_fix_hint(exc)) from exc
            self._renderers[key] = r
        r.update_scene(data, camera=-1 if camera is None else camera)
        return r.render().copy()

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an RGB (h, w, 3) or grey (h, w) uint8 image as PNG (zlib only, no imaging library).

    Returns
    -------
    Path : the written file.
    """
    img = np.ascontiguousarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise ValueError(
            f"save_png: expected uint8 (h, w), (h, w, 3) or (h, w, 4), got {img.dtype} {img.shape}"
        )
    h, w = img.shape[:2]
    colour = {2: 0, 3: 2, 4: 6}[img.ndim if img.ndim == 2 else img.shape[2]]
    raw = b"".join(b"\x00" + img[row].tobytes() for row in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
        )

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    return out
