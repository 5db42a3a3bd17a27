"""Compiled C for the hot paths: finding a working compiler, compiling into the cache, loading.

Two users: the model's generated functions (:mod:`aeromanip.modelling.codegen`) and the tube MPC's
per-step kernel (:mod:`aeromanip.controllers.tube.kernel`). Both keep a NumPy/Python implementation that
runs without a compiler; ``AEROMANIP_NATIVE=0`` forces it (``AEROMANIP_CODEGEN`` chooses the model's
backend on its own).

The C sources are package data, one file per kernel under ``aeromanip/kernels/`` (read with
:func:`kernel_source`), each commented with the equations it computes.

Libraries are written to ``$AEROMANIP_CACHE`` (default ``~/.cache/aeromanip``) under a temporary name and
renamed, so concurrent processes never load half a file. Flags: ``-O3 -ffp-contract=off`` (IEEE
arithmetic as written: no fast-math, no fused multiply-add whatever the CPU offers), ``$CC`` (default
``cc``) as the compiler.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

__all__ = [
    "CFLAGS",
    "cache_dir",
    "check_buffer",
    "compile_c",
    "compiler_works",
    "kernel_source",
    "library_for",
    "load_or_warn",
    "native_enabled",
    "wanted",
    "write_atomic",
]

CFLAGS = ("-O3", "-ffp-contract=off", "-fPIC", "-shared")

_compiler_ok: dict[str, bool] = {}


_usable_cache: dict[str, Path] = {}


def _writable_dir(path: Path) -> str | None:
    """None when ``path`` can be created and written, else why not."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def cache_dir() -> Path:
    """Where generated and compiled files live; ``AEROMANIP_CACHE`` overrides the default
    (``~/.cache/aeromanip``).

    The folder is created on first use. When it cannot be written (a read-only file system, no home
    folder) a temporary cache under the system's temporary folder is used instead, with one
    RuntimeWarning per process; everything cached is then rebuilt on the next first use.
    """
    root = os.environ.get("AEROMANIP_CACHE")
    wanted_dir = Path(root) if root else Path.home() / ".cache" / "aeromanip"
    key = str(wanted_dir)
    found = _usable_cache.get(key)
    if found is not None:
        return found
    why = _writable_dir(wanted_dir)
    found = wanted_dir
    if why is not None:
        found = Path(tempfile.gettempdir()) / f"aeromanip-cache-{os.getuid() if hasattr(os, 'getuid') else 0}"
        why_tmp = _writable_dir(found)
        if why_tmp is not None:  # a shared temporary folder taken by someone else: a private one
            found = Path(tempfile.mkdtemp(prefix="aeromanip-cache-"))
        source = "AEROMANIP_CACHE" if root else "the default cache"
        warnings.warn(
            f"{source} {wanted_dir} is not writable ({why}); using the temporary cache {found} "
            "(set AEROMANIP_CACHE to a writable folder to keep generated code and designs)",
            RuntimeWarning,
            stacklevel=2,
        )
    _usable_cache[key] = found
    return found


def _compiler() -> list[str]:
    return shlex.split(os.environ.get("CC", "cc"))


def compiler_works() -> bool:
    """Whether ``$CC`` compiles and loads a trivial shared library (checked once per process and CC)."""
    cc = " ".join(_compiler())
    if cc not in _compiler_ok:
        ok = shutil.which(_compiler()[0]) is not None
        if ok:
            with tempfile.TemporaryDirectory() as tmp:
                src, lib = Path(tmp) / "probe.c", Path(tmp) / "probe.so"
                src.write_text("double aeromanip_probe(double x) { return 2.0 * x; }\n")
                try:
                    subprocess.run(
                        [*_compiler(), *CFLAGS, "-o", str(lib), str(src)],
                        check=True,
                        capture_output=True,
                        timeout=60,
                    )
                    ok = ctypes.CDLL(str(lib)) is not None
                except (OSError, subprocess.SubprocessError):
                    ok = False
        _compiler_ok[cc] = ok
    return _compiler_ok[cc]


def native_enabled() -> bool:
    """Compiled kernels are used: ``AEROMANIP_NATIVE`` is not ``0`` and a compiler works."""
    return os.environ.get("AEROMANIP_NATIVE", "1").strip() != "0" and compiler_works()


def wanted(compiled: bool | None) -> bool:
    """Whether a kernel should try its compiled path.

    Parameters
    ----------
    compiled : bool or None
        The caller's choice; None defers to :func:`native_enabled`.

    Returns
    -------
    bool
        ``compiled``, or :func:`native_enabled` for None; then, where no compiler works (and
        ``AEROMANIP_NATIVE`` is not ``0``), a RuntimeWarning says so once per process and ``$CC``.
    """
    if compiled is not None:
        return bool(compiled)
    if native_enabled():
        return True
    if os.environ.get("AEROMANIP_NATIVE", "1").strip() != "0":
        _warn_no_compiler()
    return False


_warned_no_compiler: set[str] = set()


def _warn_no_compiler() -> None:
    """Say once per process and ``$CC`` that the kernels run in NumPy because no compiler works."""
    cc = " ".join(_compiler())
    if cc in _warned_no_compiler:
        return
    _warned_no_compiler.add(cc)
    warnings.warn(
        f"no working C compiler (CC={cc!r}): the compiled kernels fall back to NumPy (same results to "
        "round-off, slower); install one (e.g. gcc) or point CC at it, or set AEROMANIP_NATIVE=0 to choose "
        "NumPy without this warning",
        RuntimeWarning,
        stacklevel=3,
    )


def check_buffer(name: str, a: np.ndarray, shape: tuple[int, ...]) -> None:
    """Check that ``a`` is what a compiled kernel may write into through its raw pointer.

    Parameters
    ----------
    name : str
        The buffer's name, for the error message.
    a : numpy.ndarray
        The buffer.
    shape : tuple of int
        The shape the kernel expects.

    Raises
    ------
    ValueError
        Unless ``a`` is a writable C-contiguous float64 array of ``shape``.
    """
    if a.shape != shape or a.dtype != np.float64 or not a.flags.c_contiguous or not a.flags.writeable:
        raise ValueError(f"{name}: expected a writable C-contiguous float64 array of shape {shape}")


def write_atomic(path: Path, data: str) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory and a rename.

    Parameters
    ----------
    path : pathlib.Path
        Destination; its directory is created if missing.
    data : str
        Text to write.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(data)
    os.replace(tmp, path)


def compile_c(c_path: Path, lib_path: Path) -> None:
    """Compile ``c_path`` into the shared library ``lib_path`` (atomically: complete or absent).

    Parameters
    ----------
    c_path : pathlib.Path
        C source file.
    lib_path : pathlib.Path
        Shared library to write; its directory must exist.

    Raises
    ------
    RuntimeError
        The compiler failed; the message carries its diagnostics.
    """
    fd, tmp = tempfile.mkstemp(dir=lib_path.parent, suffix=".so.tmp")
    os.close(fd)
    try:
        res = subprocess.run(
            [*_compiler(), *CFLAGS, "-o", tmp, str(c_path), "-lm"], capture_output=True, text=True
        )
        if res.returncode != 0:
            raise RuntimeError(f"compiling {c_path} failed: {res.stderr.strip()[:2000]}")
        os.replace(tmp, lib_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def kernel_source(name: str) -> str:
    """The C source of one kernel, shipped as package data in ``aeromanip/kernels/``.

    Parameters
    ----------
    name : str
        File name, e.g. ``"tube.c"``.

    Returns
    -------
    str
        The source text.

    Raises
    ------
    FileNotFoundError
        No such kernel in the installed package (an incomplete installation).
    """
    from importlib import resources

    return resources.files("aeromanip").joinpath("kernels", name).read_text(encoding="utf-8")


def library_for(source: str, stem: str) -> ctypes.CDLL:
    """Load the library compiled from C ``source``, compiling it into the cache on first use.

    The file name carries a hash of the source and the flags, so an edited kernel gets a new library; a
    cached library that does not load is compiled again.

    Parameters
    ----------
    source : str
        C source text.
    stem : str
        Prefix of the cached file names.

    Returns
    -------
    ctypes.CDLL
        The loaded library.

    Raises
    ------
    RuntimeError
        The compiler failed (see :func:`compile_c`).
    """
    digest = hashlib.sha256((source + " ".join(CFLAGS)).encode()).hexdigest()[:16]
    lib = cache_dir() / f"{stem}_{digest}_{platform.machine()}.so"
    if lib.is_file():
        try:
            return ctypes.CDLL(str(lib))
        except OSError:  # a corrupt cache entry (truncated, another platform's): rebuilt below
            lib.unlink(missing_ok=True)
    c_path = lib.with_suffix(".c")
    write_atomic(c_path, source)
    compile_c(c_path, lib)
    return ctypes.CDLL(str(lib))


_T = TypeVar("_T")


def load_or_warn(load: Callable[[], _T], what: str, fallback: str = "NumPy") -> _T | None:
    """``load()``, or None with a RuntimeWarning when compiling or loading the library fails.

    A compiler that passes :func:`compiler_works`' probe can still fail on a kernel's source (an old or
    exotic ``$CC``); the caller then takes its NumPy (or plain Python) path.

    Parameters
    ----------
    load : callable
        Compiles and loads the library; may raise RuntimeError or OSError.
    what : str
        What falls back, for the warning ``"...; {what} falls back to {fallback}"``.
    fallback : str, default "NumPy"
        The implementation taken instead, for the warning.

    Returns
    -------
    object or None
        What ``load()`` returns, or None where it raised.
    """
    try:
        return load()
    except (RuntimeError, OSError) as exc:
        warnings.warn(f"{exc}; {what} falls back to {fallback}", RuntimeWarning, stacklevel=3)
        return None
