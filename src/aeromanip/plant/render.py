"""Offscreen rendering of the plant.

MuJoCo picks its OpenGL backend from the ``MUJOCO_GL`` environment variable when ``mujoco`` is first
imported: headless machines need ``MUJOCO_GL=egl`` (GPU or Mesa EGL) or ``MUJOCO_GL=osmesa`` (CPU,
Debian package ``libosmesa6``); :func:`aeromanip.gl.choose_gl_backend` picks one before that import (the
command line does). Images are files through a library (``imageio.v3.imwrite(path, image)``).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

__all__ = ["RenderingUnavailable", "OffscreenRenderer", "make_renderer", "set_scene_effects", "add_polyline"]


class RenderingUnavailable(RuntimeError):
    """No usable OpenGL backend for offscreen rendering; the message names the fix."""


def _fix_hint(exc: BaseException) -> str:
    current = os.environ.get("MUJOCO_GL")
    return (
        f"offscreen rendering needs an OpenGL backend (MUJOCO_GL={current!r} failed: {exc}). "
        "Set MUJOCO_GL=egl (Debian package libegl1) or MUJOCO_GL=osmesa (Debian package libosmesa6) "
        "in the environment before Python imports mujoco."
    )


class OffscreenRenderer:
    """Lazily created ``mujoco.Renderer``s, one per image size, for one model.

    Parameters
    ----------
    model : mujoco.MjModel
        The MuJoCo model.
    """

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def render(self, data: mujoco.MjData, camera: str | int | None, width: int, height: int) -> np.ndarray:
        """RGB image of ``data`` from ``camera``.

        Parameters
        ----------
        data : mujoco.MjData
            The state to draw.
        camera : str or int or None
            Camera name or id; None: the free camera.
        width : int
            Image width, pixels.
        height : int
            Image height, pixels.

        Returns
        -------
        np.ndarray
            RGB image, uint8, shape (height, width, 3).

        Raises
        ------
        RenderingUnavailable
            No OpenGL backend.
        ValueError
            The size exceeds the model's offscreen buffer.
        """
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
        """Free every renderer made so far."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


_ZERO3 = np.zeros(3)
_EYE9 = np.eye(3).ravel()


def make_renderer(model: mujoco.MjModel, width: int, height: int, max_geom: int = 10000) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` of ``width`` x ``height`` pixels with room for ``max_geom`` scene geoms.

    Parameters
    ----------
    model : mujoco.MjModel
        The MuJoCo model.
    width : int
        Image width, pixels.
    height : int
        Image height, pixels.
    max_geom : int, optional
        Geoms the scene can hold (the model's and any added, such as lines).

    Returns
    -------
    mujoco.Renderer
        The renderer.

    Raises
    ------
    RenderingUnavailable
        No OpenGL backend (the message names the Debian package).
    ValueError
        The size exceeds the model's offscreen buffer (``<global offwidth offheight>``).
    """
    try:
        return mujoco.Renderer(model, height=int(height), width=int(width), max_geom=int(max_geom))
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - any GL failure means: no backend
        raise RenderingUnavailable(_fix_hint(exc)) from exc


def set_scene_effects(scene: mujoco.MjvScene, *, shadows: bool, reflections: bool) -> None:
    """Switch MuJoCo's shadow and reflection passes (each costs a render of the scene per frame).

    Parameters
    ----------
    scene : mujoco.MjvScene
        The scene whose render flags are set.
    shadows : bool
        Draw shadows.
    reflections : bool
        Draw floor reflections.
    """
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = bool(reflections)


def add_polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray, width: float) -> int:
    """Append the segments between consecutive ``points`` to ``scene`` as lines (visual only).

    Lines are drawn as OpenGL lines ``width`` pixels wide: a capsule per segment would cost hundreds of
    triangles each (measured: 520 thin capsules added 320 ms to a 640 x 480 frame rendered on the CPU,
    lines about 10 ms).

    Parameters
    ----------
    scene : mujoco.MjvScene
        The scene after ``update_scene`` (the geoms are added for this frame only).
    points : np.ndarray
        World positions, m, shape (M, 3); rows with NaN end the line there.
    rgba : np.ndarray
        Colour in [0, 1], shape (4,).
    width : float
        Line width, pixels.

    Returns
    -------
    int
        The segments added (fewer than M - 1 where the scene is full or a point is NaN).
    """
    pts = np.asarray(points, dtype=float)
    colour = np.asarray(rgba, dtype=np.float32)
    added = 0
    for a, b in zip(pts[:-1], pts[1:]):
        if scene.ngeom >= scene.maxgeom:
            break
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, _ZERO3, _ZERO3, _EYE9, colour)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1
        added += 1
    return added
