"""The controllers' compiled kernels, one library: ``tube.c`` (the tube MPC's stages), ``tube_step.c``
(its step around the solve), ``lpv.c`` (the LPV evaluations), ``daqp.c`` (DAQP's C API), ``loops.c``
(the attitude and arm loops' step), ``lmpc.c`` (the translational LMPC's numbers) and ``outer.c`` (the
outer loop's period around the LMPC's step), compiled in this order on first use (each file calls the
functions of the earlier ones; see :mod:`aeromanip.native`).

Every kernel has a NumPy/Python reference in the module that uses it, which is also what runs without a
compiler.
"""

from __future__ import annotations

import ctypes
import functools

from aeromanip import native

__all__ = ["FILES", "bind", "library", "loop_step_supported"]

#: The sources, in the order they are compiled into one library.
FILES = ("tube.c", "tube_step.c", "lpv.c", "daqp.c", "tube_cut.c", "loops.c", "lmpc.c", "outer.c")

_P, _I = ctypes.c_void_p, ctypes.c_int

#: (argument types, result type) of the functions the Python side calls.
_SIGNATURES = {
    "tube_predict": ((_I, _I, _I) + (_P,) * 10, None),
    "tube_qp": ((_I, _I, _I) + (_P,) * 12, None),
    "tube_disturbance": ((_I, _I, _I, _I) + (_P,) * 11, None),
    "tube_bounds": ((_I, _I, _I, _I) + (_P,) * 11, _I),
    "tube_nominal": ((_I, _I, _I, _I) + (_P,) * 8, _I),
    "tube_finish": ((_P, _P, _I, _I, _I, _P), _I),
    "tube_step": ((_P, _P), _I),
    "tube_cut": ((_P, _P, _P, _I), _I),
    "attitude_step": ((_P, _P, _P), _I),
    "arm_step": ((_P, _P, _P), _I),
    "attitude_settle": ((_P, _P, ctypes.c_double, _P), None),
    "qp_open": ((_P,), _I),
    "qp_close": ((_P,), None),
    "qp_reset": ((_P,), _I),
    "qp_solve": ((_P, _I, _I), _I),
    "lmpc_prepare": ((_P, _I, _I), None),
    "lmpc_finish": ((_P, _P), None),
    "lmpc_step": ((_P, _P, _I, _I, _P), _I),
    "outer_step": ((_P, _P, _P), _I),
    "outer_finish": ((_P,), None),
}


@functools.cache
def library() -> ctypes.CDLL | None:
    """The compiled library, once per process; None (and a RuntimeWarning) when it does not compile.

    Returns
    -------
    ctypes.CDLL or None
        The library, its functions' argument and result types set.
    """
    return native.load_or_warn(_load, "each of the controllers' compiled kernels")


def _load() -> ctypes.CDLL:
    lib = native.library_for("".join(native.kernel_source(f) for f in FILES), "controller_kernels")
    for name, (args, result) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, result
    return lib


def bind(workspace: ctypes.Structure, arrays: dict) -> None:
    """Point each field of ``workspace`` at the data of the array of the same name.

    Parameters
    ----------
    workspace : ctypes.Structure
        A kernel's workspace, with a pointer field per name of ``arrays``.
    arrays : dict of str to numpy.ndarray
        The buffers; the caller keeps them alive as long as the workspace is used.
    """
    for name, a in arrays.items():
        setattr(workspace, name, a.ctypes.data)


def loop_step_supported(model: object, function: str, mpc: object) -> bool:
    """Whether a tube loop's period can be one compiled call: the model's generated ``function`` is
    compiled C, this library compiles and ``mpc`` has its fused step.

    Parameters
    ----------
    model : UAMModel
        The UAM model.
    function : str
        The generated function the loop's step calls (e.g. ``"arm_terms"``).
    mpc : TubeLPVMPC
        The loop's MPC.

    Returns
    -------
    bool
        True where the loop's compiled step can be built.
    """
    from aeromanip.modelling.codegen import CompiledFunction

    return isinstance(model.generated(function), CompiledFunction) and mpc.fused and library() is not None
