"""The cache of generated code: an unwritable folder falls back to a temporary one; corrupt entries are
rebuilt, never trusted."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings

import pytest

from aeromanip import native


@pytest.fixture
def fresh_cache_state(monkeypatch, tmp_path):
    monkeypatch.setattr(native, "_usable_cache", {})
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # re-read TMPDIR
    return tmp_path


def test_an_unwritable_cache_falls_back_with_one_warning(fresh_cache_state, monkeypatch):
    blocker = fresh_cache_state / "file"
    blocker.write_text("")  # a file where a folder should be: nothing can be created under it
    monkeypatch.setenv("AEROMANIP_CACHE", str(blocker / "cache"))
    with pytest.warns(RuntimeWarning, match="AEROMANIP_CACHE .* is not writable") as w:
        first = native.cache_dir()
    assert len(w) == 1 and "\n" not in str(w[0].message)
    assert first.is_dir() and first.parent == fresh_cache_state / "tmp"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second call neither warns nor moves
        assert native.cache_dir() == first


def test_a_writable_cache_is_used_as_given(fresh_cache_state, monkeypatch):
    monkeypatch.setenv("AEROMANIP_CACHE", str(fresh_cache_state / "c" / "d"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert native.cache_dir() == fresh_cache_state / "c" / "d"
    assert (fresh_cache_state / "c" / "d").is_dir()


_LOAD = """
import sys
import sympy as sp
from aeromanip.modelling.codegen import FunctionSpec, GeneratedFunctions
x, y = sp.symbols("x y")
spec = FunctionSpec(args=[[x], [y]], outputs=[sp.sin(x) * y, x + 2 * y], doc="(x), (y) -> sin(x) y, x + 2y")
fn = GeneratedFunctions("test_corrupt", ["f"], lambda name: spec, backend=sys.argv[1])
print(repr([float(v) for v in fn["f"]([0.5], [2.0])]))
"""


def _load_in_a_process(backend: str, env: dict) -> list[float]:
    # A fresh process each time: a library already loaded in this one would be reused by dlopen.
    r = subprocess.run(
        [sys.executable, "-c", _LOAD, backend], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert "falls back" not in r.stderr  # rebuilt, not abandoned for the Python path
    return [float(v) for v in r.stdout.strip().strip("[]").split(",")]


@pytest.mark.parametrize("backend", ["python", "c"])
def test_corrupt_entries_are_rebuilt(tmp_path, backend):
    """Expected values from the closed form: f(0.5, 2) = (2 sin 0.5, 4.5)."""
    if backend == "c" and not native.compiler_works():
        pytest.skip("no working C compiler")
    cache = tmp_path / "cache"
    env = dict(os.environ, AEROMANIP_CACHE=str(cache))
    expected = [2.0 * math.sin(0.5), 4.5]
    assert _load_in_a_process(backend, env) == pytest.approx(expected, rel=1e-15)
    entries = sorted(p for p in cache.iterdir() if p.suffix in (".py", ".so", ".json"))
    assert entries
    for p in entries:  # truncate or garble every entry
        p.write_bytes(b"\x7fELF garbage(" if p.suffix != ".json" else b"{")
    assert _load_in_a_process(backend, env) == pytest.approx(expected, rel=1e-15)
    assert all(p.stat().st_size > 20 for p in entries)  # rebuilt in place
