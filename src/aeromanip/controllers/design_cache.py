"""On-disk cache of offline tube designs (K, P, rate bounds, terminal set), keyed by everything they use.

A design is pickled to ``$AEROMANIP_CACHE/designs/<hash>.pkl`` (default ``~/.cache/aeromanip``), written
atomically; the key holds the controller configuration, the UAM structure, the coupling mode and the
source of the design code, so a change to any of them recomputes.
"""

from __future__ import annotations

import dataclasses
import inspect
import os
import pickle
import sys
import tempfile
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from aeromanip.modelling.codegen import cache_dir
from aeromanip.sets import cache_key

__all__ = ["cached_design", "design_key"]

T = TypeVar("T")

_SOURCES = (
    "aeromanip.controllers.tube",
    "aeromanip.controllers.attitude",
    "aeromanip.controllers.arm",
    "aeromanip.sets.invariant",
    "aeromanip.sets.polytope",
    "aeromanip.sets.disturbance",
    "aeromanip.sets.zonotope",
    "aeromanip.modelling.lpv",
)


def _fingerprint() -> str:
    parts = []
    for name in _SOURCES:
        module = sys.modules.get(name)
        if module is None:
            __import__(name)
            module = sys.modules[name]
        parts.append(inspect.getsource(module))
    return cache_key({"src": "".join(parts)})


def design_key(kind: str, cfg: Any, model: Any, **flags: Any) -> dict[str, Any]:
    """The cache key of a tube design: what it is, its flags, the controller configuration, the UAM
    structure, the coupling mode and the derivation and code-generation backend of the model it was
    designed on.

    The controller configuration is the parsed one (``cfg.controller``), not the TOML text: a
    configuration changed in code (``dataclasses.replace``) gets its own entry, and a value written out
    equal to its default shares the entry of the file that leaves it out."""
    return {
        "kind": kind,
        **flags,
        "cfg": dataclasses.asdict(cfg.controller),
        "uam": model.uam.structure_hash(),
        "coupling": model.coupling,
        "model": getattr(model, "cache_key", None),
    }


def cached_design(key: Mapping[str, Any], compute: Callable[[], T]) -> T:
    """Load the design of ``key`` or compute and store it."""
    directory = cache_dir() / "designs"
    path = directory / f"{cache_key(dict(key) | {'code': _fingerprint()})}.pkl"
    if path.is_file():
        try:
            with path.open("rb") as fh:
                return pickle.load(fh)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError):
            pass  # a stale or corrupt entry: recompute
    value = compute()
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
    with os.fdopen(fd, "wb") as fh:
        pickle.dump(value, fh)
    os.replace(tmp, path)
    return value
