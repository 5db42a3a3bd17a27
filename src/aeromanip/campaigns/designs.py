"""Design shipping: tube designs and generated model code, computed once per controller configuration on
the client and carried to every worker as bytes.

:func:`prepare_designs` builds each distinct (controller, controller config) of a campaign once, in a child
process, and records every file under the design cache (``$AEROMANIP_CACHE``: pickled tube designs,
generated model functions, compiled kernels) that the builds opened, loaded or renamed into place. Those
files form a :class:`DesignBundle`. On a worker, :func:`install_bundle` writes the bundle into a folder of
its own and points ``AEROMANIP_CACHE`` at it, so the worker's builds load what the client computed,
whatever cache the host keeps (or lacks). :func:`code_path` says which implementation a process would run
(compiled kernels or the NumPy / plain-Python fallback); a worker whose path differs is refused.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "CodePath",
    "DesignBundle",
    "WorkerRefused",
    "code_path",
    "prepare_designs",
    "install_bundle",
    "built_locally",
]


class WorkerRefused(RuntimeError):
    """A worker would run a different code path or code version than the client."""


@dataclass(frozen=True)
class CodePath:
    """Which implementation a process runs.

    Attributes
    ----------
    native : bool
        The compiled C kernels (tube MPC step, LPV kernel) are used.
    codegen : str
        The model's generated functions' backend (``"c"`` or ``"python"``).
    code : str
        Package version and source hash.
    """

    native: bool
    codegen: str
    code: str


def code_path() -> CodePath:
    """The code path of this process (a compiler probe on first call)."""
    import warnings

    from aeromanip.campaigns.grid import code_version
    from aeromanip.modelling.codegen import default_backend
    from aeromanip.native import native_enabled

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the fallback is reported by the comparison
        backend = default_backend()
    return CodePath(native=native_enabled(), codegen=backend, code=code_version())


@dataclass(frozen=True)
class DesignBundle:
    """The cache files the campaign's controllers need.

    Attributes
    ----------
    files : Mapping of str to bytes
        Path relative to the cache folder -> contents.
    digest : str
        Hash of the files (16 hex digits).
    path : CodePath
        The code path the client built with.
    build_s : float
        Wall time of the builds on the client, s.
    """

    files: Mapping[str, bytes]
    digest: str
    path: CodePath
    build_s: float

    @property
    def size(self) -> int:
        """Bytes in the bundle."""
        return sum(len(v) for v in self.files.values())


_CHILD = r"""
import json, os, sys, time
from aeromanip.native import cache_dir
root = os.path.abspath(cache_dir()) + os.sep
seen = set()
def hook(event, args):
    if event not in ("open", "ctypes.dlopen", "os.rename") or not args:
        return
    name = args[1] if event == "os.rename" else args[0]  # a rename's target is the file kept
    if isinstance(name, (str, bytes, os.PathLike)):
        p = os.path.abspath(os.fsdecode(name))
        if p.startswith(root):
            seen.add(p[len(root):])
sys.addaudithook(hook)
from aeromanip.campaigns.designs import code_path
from aeromanip.controllers.registry import make_controller
from aeromanip.params import Config
jobs = json.loads(sys.stdin.read())
t0 = time.perf_counter()
for job in jobs:
    make_controller(job["controller"], Config.from_dict(job["config"]))
from aeromanip.plant.kernel import kernel_available
kernel_available()  # the plant's compiled period, which every run loads
build = time.perf_counter() - t0
path = code_path()
files = sorted(p for p in seen if os.path.isfile(root + p) and not p.endswith(".tmp"))
print(json.dumps({"root": root, "files": files, "build_s": build,
                  "path": {"native": path.native, "codegen": path.codegen, "code": path.code}}))
"""


def prepare_designs(
    jobs: Sequence[tuple[str, Mapping[str, Any]]], env: Mapping[str, str] | None = None
) -> DesignBundle:
    """Build every ``(controller name, controller config table)`` once and bundle the cache files used.

    The builds run in a child process (so nothing this process memoised hides a file from the record);
    its design cache is this host's (``AEROMANIP_CACHE`` or the default), which only saves the client
    time: the workers get the bundle, not the host's cache.

    Parameters
    ----------
    jobs : sequence of (str, Mapping)
        ``(controller name, controller config table)`` pairs; repeated pairs are built once.
    env : Mapping of str to str, optional
        Environment of the child process; None uses this process's environment. The package's source
        folder is prepended to its ``PYTHONPATH`` either way.

    Returns
    -------
    DesignBundle
        The cache files the builds used, their digest, the client's code path and the build wall time.

    Raises
    ------
    RuntimeError : a build failed (the message carries the child's last lines of output).
    """
    unique = {json.dumps([c, dict(d)], sort_keys=True): (c, dict(d)) for c, d in jobs}
    payload = json.dumps([{"controller": c, "config": d} for c, d in unique.values()])
    src = str(Path(__file__).resolve().parents[2])
    child_env = dict(os.environ if env is None else env)
    child_env["PYTHONPATH"] = os.pathsep.join(p for p in (src, child_env.get("PYTHONPATH", "")) if p)
    res = subprocess.run(
        [sys.executable, "-c", _CHILD], input=payload, capture_output=True, text=True, env=child_env
    )
    if res.returncode != 0:
        tail = " | ".join(res.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f"building the campaign's controllers failed: {tail}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    root = Path(out["root"])
    files = {rel: (root / rel).read_bytes() for rel in out["files"]}
    h = hashlib.sha256()
    for rel in sorted(files):
        h.update(rel.encode() + b"\0" + hashlib.sha256(files[rel]).digest())
    return DesignBundle(
        files=files, digest=h.hexdigest()[:16], path=CodePath(**out["path"]), build_s=float(out["build_s"])
    )


_INSTALLED: dict[str, Path] = {}


def install_bundle(bundle: DesignBundle) -> Path:
    """Write ``bundle`` into a fresh folder of this process (once per bundle) and point
    ``AEROMANIP_CACHE`` at it.

    Parameters
    ----------
    bundle : DesignBundle
        Cache files built by the client.

    Returns
    -------
    Path
        The folder holding the bundle's files (the same folder on each call with the same bundle).

    Raises
    ------
    WorkerRefused : this process would run another code path or code version than the bundle's builder.
    """
    here = code_path()
    if here != bundle.path:
        raise WorkerRefused(
            f"worker code path {here} differs from the client's {bundle.path} "
            "(install a C compiler or the same aeromanip source on the worker)"
        )
    folder = _INSTALLED.get(bundle.digest)
    if folder is None:
        folder = Path(tempfile.mkdtemp(prefix=f"aeromanip-campaign-{bundle.digest}-"))
        for rel, data in bundle.files.items():
            target = folder / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        _INSTALLED[bundle.digest] = folder
    os.environ["AEROMANIP_CACHE"] = str(folder)
    return folder


def built_locally(bundle: DesignBundle, folder: Path) -> list[str]:
    """Cache files in ``folder`` that the bundle did not bring (designs or code the worker computed).

    Parameters
    ----------
    bundle : DesignBundle
        The bundle installed into ``folder``.
    folder : Path
        The cache folder :func:`install_bundle` returned.

    Returns
    -------
    list of str
        Paths relative to ``folder``, sorted.
    """
    have = {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}
    return sorted(have - set(bundle.files))
