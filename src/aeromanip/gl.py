"""Choice of MuJoCo's headless OpenGL backend, made before ``mujoco`` is imported.

MuJoCo reads ``MUJOCO_GL`` once, when the ``mujoco`` package is first imported, so the choice has to come
first: :func:`choose_gl_backend` keeps a backend the user set and otherwise tries EGL (GPU drivers or Mesa's
software EGL), then OSMesa (CPU; Debian package ``libosmesa6``), each in a short child process so that a
failing driver cannot take this process down. This module imports nothing of MuJoCo.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["BACKENDS", "NO_BACKEND_HINT", "GLBackendUnavailable", "choose_gl_backend", "gl_works"]

#: The headless backends tried, in order.
BACKENDS = ("egl", "osmesa")

#: What to install where neither backend works.
NO_BACKEND_HINT = (
    "no headless OpenGL for MuJoCo: install the Debian package libegl1 (EGL) or libosmesa6 (OSMesa), "
    "or set MUJOCO_GL to a backend that works here"
)

_PROBE = "import mujoco; c = mujoco.GLContext(16, 16); c.make_current(); c.free()"


class GLBackendUnavailable(RuntimeError):
    """Neither EGL nor OSMesa can make an OpenGL context; the message names the package to install."""


def gl_works(backend: str, timeout_s: float = 60.0) -> bool:
    """True when a child Python with ``MUJOCO_GL=backend`` can create a MuJoCo OpenGL context.

    Parameters
    ----------
    backend : str
        Value of ``MUJOCO_GL`` to try (``"egl"``, ``"osmesa"``; ``"osmesa"`` also sets
        ``PYOPENGL_PLATFORM`` unless it is set).
    timeout_s : float, optional
        Wall time the child may take, s; a child that takes longer counts as failed.

    Returns
    -------
    bool
        Whether the child created, made current and freed a 16 x 16 context.
    """
    env = dict(os.environ, MUJOCO_GL=backend)
    if backend == "osmesa":
        env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=timeout_s, check=False
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def choose_gl_backend() -> str:
    """Set ``MUJOCO_GL`` for headless rendering unless it is set, and return the backend in use.

    Returns
    -------
    str
        The value of ``MUJOCO_GL`` (the user's, or the first of :data:`BACKENDS` that works).

    Raises
    ------
    GLBackendUnavailable
        Nothing was set and neither backend works (one line naming the package).
    """
    current = os.environ.get("MUJOCO_GL", "").strip()
    if current or "mujoco" in sys.modules:
        return current  # the user's choice, or too late to choose: mujoco has read it already
    for backend in BACKENDS:
        if gl_works(backend):
            os.environ["MUJOCO_GL"] = backend
            if backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return backend
    raise GLBackendUnavailable(NO_BACKEND_HINT)
