"""The plant's period in compiled calls (``aeromanip/kernels/plant.c``): the command, then MuJoCo's steps
to each event, each call reading the state out.

Through the Python bindings a period is a dozen small calls around ``mujoco.mj_step``: the allocation's
matrix product, the torque clip, the step, the quaternion's Euler angles, the state's buffer, the raw
sample row. :class:`PlantKernel` does them in C on the bindings' own ``mjModel`` and ``mjData``, calling
MuJoCo's ``mj_step`` and ``mj_getState`` at their addresses in the library the bindings loaded.
:class:`~aeromanip.plant.Plant`'s Python path is the reference, and what runs without a compiler
(``AEROMANIP_NATIVE=0``), where MuJoCo's library cannot be found, and for every stretch the kernel
leaves to it: a rotor command, an event inside the stretch, an allocation near a thrust limit.
"""

from __future__ import annotations

import ctypes
import functools
import os
import warnings
from pathlib import Path

import mujoco
import numpy as np

from aeromanip import native
from aeromanip.plant.allocation import Allocator
from aeromanip.plant.samples import SAMPLE_STATE, SampleLayout

__all__ = ["PLANT_DEFERRED", "PLANT_FINITE", "PlantKernel", "kernel_available", "mujoco_functions"]

#: ``plant_sample``: positions and velocities are finite; ``plant_command``: the allocation is the caller's.
PLANT_FINITE, PLANT_DEFERRED = 1, 2

_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double


class _Workspace(ctypes.Structure):
    """``plant_ws`` of ``plant.c`` (the field order is the C struct's)."""

    _fields_ = (
        [(k, _I) for k in ("nq", "nv", "n_joints", "n_rotors", "wrench", "sig", "width")]
        + [("thrust_start", _I), ("thrust_count", _I), ("t_min", _D), ("t_max", _D)]
        + [(k, _P) for k in ("model", "data", "step", "get_state", "qpos", "qvel", "ctrl", "P", "tau_lim")]
        + [(k, _P) for k in ("scale", "command", "state", "sample")]
    )


@functools.cache
def mujoco_functions() -> tuple[int, int] | None:
    """The addresses of ``mj_step`` and ``mj_getState`` in the MuJoCo library the bindings loaded.

    Returns
    -------
    tuple of int or None
        (mj_step, mj_getState); None where the library is not found already loaded beside the bindings
        (a platform or packaging without ``libmujoco`` in the ``mujoco`` package's folder).
    """
    folder = Path(mujoco.__file__).parent
    noload = getattr(os, "RTLD_NOLOAD", None)
    if noload is None:
        return None
    for path in sorted(folder.glob("libmujoco*")):
        try:  # RTLD_NOLOAD: only the copy already in the process, never a second one
            lib = ctypes.CDLL(str(path), mode=noload)
        except OSError:
            continue
        return (
            ctypes.cast(lib.mj_step, ctypes.c_void_p).value,
            ctypes.cast(lib.mj_getState, ctypes.c_void_p).value,
        )
    return None


@functools.cache
def _library() -> ctypes.CDLL | None:
    return native.load_or_warn(_load, "the plant's compiled period", fallback="Python")


@functools.cache
def kernel_available() -> bool:
    """Whether :class:`PlantKernel` can be built: the library compiles (else a RuntimeWarning from
    :func:`aeromanip.native.load_or_warn`) and MuJoCo's functions are found (else a RuntimeWarning here).
    Once per process."""
    if _library() is None:
        return False
    if mujoco_functions() is None:
        warnings.warn(
            f"MuJoCo's library was not found loaded beside its bindings in {Path(mujoco.__file__).parent}: "
            "the plant's period runs in Python (the same results to round-off, slower)",
            RuntimeWarning,
            stacklevel=3,
        )
        return False
    return True


def _load() -> ctypes.CDLL:
    lib = native.library_for(native.kernel_source("plant.c"), "plant_kernel")
    lib.plant_command.argtypes, lib.plant_command.restype = (_P,), _I
    lib.plant_advance.argtypes, lib.plant_advance.restype = (_P, _I), None
    lib.plant_sample.argtypes, lib.plant_sample.restype = (_P,), _I
    return lib


class PlantKernel:
    """One plant's command and steps in C over its MuJoCo model and data.

    Parameters
    ----------
    model : mujoco.MjModel
        The simulation model.
    data : mujoco.MjData
        Its data (the kernel writes the controls and steps it).
    layout : SampleLayout
        The plant's sample row.
    allocator : Allocator
        The rotor allocation (its pseudo-inverse and thrust limits).
    torque_limits : numpy.ndarray
        (n_l,) joint torque limits, N·m (copied).
    thrust_scale : numpy.ndarray
        (N_rotors,) share of its thrust each rotor still gives: the caller's own array, which the kernel
        reads as the caller updates it in place.

    Attributes
    ----------
    state : numpy.ndarray
        (nq + nv + 3,) ``[qpos, qvel, euler]`` after the last :meth:`command` or :meth:`advance`.
    sample : numpy.ndarray
        (layout.width,) the row of the last :meth:`write_sample`.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        layout: SampleLayout,
        allocator: Allocator,
        torque_limits: np.ndarray,
        thrust_scale: np.ndarray,
    ):
        if not kernel_available():
            raise RuntimeError("the plant's compiled period needs a C compiler and MuJoCo's library")
        lib, functions = _library(), mujoco_functions()
        n = layout.n_joints
        self._cmd = np.zeros(4 + n)  # [f_z, tau, tau_arm], N and N·m: what command() writes
        self.state = np.zeros(model.nq + model.nv + 3)
        self.sample = np.zeros(layout.width)
        thrusts = layout.thrust_slice
        native.check_buffer("thrust_scale", thrust_scale, (layout.n_rotors,))
        self._keep = (np.array(allocator.P, dtype=float), np.array(torque_limits, dtype=float), thrust_scale)
        ws = _Workspace(
            nq=model.nq,
            nv=model.nv,
            n_joints=n,
            n_rotors=layout.n_rotors,
            wrench=int(layout.wrench_mode),
            sig=int(SAMPLE_STATE),
            width=layout.width,
            thrust_start=thrusts.start,
            thrust_count=thrusts.stop - thrusts.start,
            t_min=allocator.t_min,
            t_max=allocator.t_max,
            model=model._address,
            data=data._address,
            step=functions[0],
            get_state=functions[1],
            qpos=data.qpos.ctypes.data,
            qvel=data.qvel.ctypes.data,
            ctrl=data.ctrl.ctypes.data,
            P=self._keep[0].ctypes.data,
            tau_lim=self._keep[1].ctypes.data,
            scale=thrust_scale.ctypes.data,
            command=self._cmd.ctypes.data,
            state=self.state.ctypes.data,
            sample=self.sample.ctypes.data,
        )
        self._ws, self._ref = ws, ctypes.addressof(ws)
        # The model and data own the memory the workspace points into.
        self._owners = (model, data)
        self._command, self._advance, self._sample = lib.plant_command, lib.plant_advance, lib.plant_sample

    def command(self, f_z: float, tau: np.ndarray, tau_arm: np.ndarray) -> bool:
        """Write the command into the controls and read the state out into :attr:`state`.

        Parameters
        ----------
        f_z : float
            Collective thrust, N.
        tau : numpy.ndarray
            (3,) body torque, N·m.
        tau_arm : numpy.ndarray
            (n_l,) joint torques, N·m (clipped to the limits).

        Returns
        -------
        bool
            True where it wrote the controls; False where the pseudo-inverse thrusts come within 1e-9 N of
            a thrust limit (or beyond, or are NaN): then nothing was written and the caller allocates.
        """
        c = self._cmd
        c[0] = f_z
        c[1:4] = tau
        c[4:] = tau_arm
        return self._command(self._ref) != PLANT_DEFERRED

    def advance(self, nstep: int) -> None:
        """Step MuJoCo ``nstep`` times with the controls as they are and read the state out.

        Parameters
        ----------
        nstep : int
            Physics steps.
        """
        self._advance(self._ref, nstep)

    def write_sample(self, row: np.ndarray) -> bool:
        """Copy the raw sample row of now into ``row`` (as :meth:`Plant.write_sample`).

        Parameters
        ----------
        row : numpy.ndarray
            (layout.width,) row, overwritten.

        Returns
        -------
        bool
            Whether positions and velocities are finite.
        """
        finite = self._sample(self._ref)
        row[:] = self.sample
        return finite == PLANT_FINITE
