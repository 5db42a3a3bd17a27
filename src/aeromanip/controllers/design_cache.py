"""On-disk cache of offline tube designs, keyed by exactly what a design depends on.

A design is pickled to ``$AEROMANIP_CACHE/designs/<hash>.pkl`` (default ``~/.cache/aeromanip``), written
atomically. Its key holds:

* what the design is (attitude or arm, rigid, fixed base, rotor lag) and the parameter fields it reads
  (the callers name them: an attitude design never reads the attitude-error gain K_η, so changing K_η
  keeps every cached design);
* the UAM's structure, the coupling mode and the model's derivation and code-generation backend;
* the source of the modules that compute designs (:data:`DESIGN_MODULES`): the generic tube design, the
  attitude and arm designs, the envelope sampler, the actuator boxes, the set computations and the LPV
  modelling. The online loops, the monitors and the MPC step are not among them, so editing those leaves
  every cached design valid.

An entry that cannot be read back (truncated, written by an incompatible version) is recomputed.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import os
import pickle
import tempfile
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from aeromanip import progress
from aeromanip.modelling.codegen import cache_dir
from aeromanip.sets import cache_key

__all__ = ["DESIGN_MODULES", "cached_design", "design_key"]

T = TypeVar("T")

#: The modules whose source a cached design depends on.
DESIGN_MODULES = (
    "aeromanip.controllers.tube.design",
    "aeromanip.controllers.attitude.design",
    "aeromanip.controllers.arm.design",
    "aeromanip.controllers.envelope",
    "aeromanip.controllers.actuators",
    "aeromanip.sets.invariant",
    "aeromanip.sets.polytope",
    "aeromanip.sets.disturbance",
    "aeromanip.sets.zonotope",
    "aeromanip.sets.tightening",
    "aeromanip.modelling.lpv",
    "aeromanip.modelling.lpv_kernel",
)


@functools.lru_cache(maxsize=1)
def design_fingerprint() -> str:
    """Hash of the source of :data:`DESIGN_MODULES` (read once per process)."""
    return cache_key({"src": "".join(inspect.getsource(importlib.import_module(m)) for m in DESIGN_MODULES)})


def _plain(value: Any) -> Any:
    """Dataclasses as dictionaries (recursively), so the key's canonical JSON can hold them."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def design_key(kind: str, model: Any, *, settings: Mapping[str, Any], **flags: Any) -> dict[str, Any]:
    """The cache key of one tube design.

    Parameters
    ----------
    kind : "attitude" or "arm".
    model : the :class:`~aeromanip.modelling.UAMModel` the design is computed on.
    settings : every parameter the design reads, by name (values, arrays or parameter dataclasses).
    **flags : the design's variant (rigid, fixed base, rotor lag, ...).

    Returns
    -------
    dict : the key (canonical JSON of it is hashed by :func:`cached_design`).
    """
    return {
        "kind": kind,
        **flags,
        "settings": _plain(settings),
        "uam": model.uam.structure_hash(),
        "coupling": model.coupling,
        "model": getattr(model, "cache_key", None),
    }


def cached_design(key: Mapping[str, Any], compute: Callable[[], T]) -> T:
    """Load the design stored under ``key``, or compute, store and return it.

    Parameters
    ----------
    key : from :func:`design_key`.
    compute : computes the design on a miss.

    Returns
    -------
    The design (whatever ``compute`` returns; it must pickle).
    """
    directory = cache_dir() / "designs"
    path = directory / f"{cache_key(dict(key) | {'code': design_fingerprint()})}.pkl"
    if path.is_file():
        try:
            with path.open("rb") as fh:
                return pickle.load(fh)
        except Exception:  # unreadable, truncated, or naming code that no longer exists: recompute
            pass
    with progress.step(f"designing the {key.get('kind', '')} tube (first use, cached)"):
        value = compute()
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        pickle.dump(value, fh)
    os.replace(tmp, path)
    return value
