"""Design bundles: installed into a fresh folder, and refused where the code path differs."""

from __future__ import annotations

import dataclasses
import os

import pytest

from aeromanip.campaigns.designs import DesignBundle, WorkerRefused, built_locally, code_path, install_bundle


def _bundle(**path_changes) -> DesignBundle:
    path = dataclasses.replace(code_path(), **path_changes)
    return DesignBundle(
        files={"designs/a.pkl": b"abc", "k.so": b"\x7fELF"}, digest="d" * 16, path=path, build_s=0.0
    )


def test_install_writes_the_files_and_points_the_cache_at_them(monkeypatch):
    monkeypatch.setenv("AEROMANIP_CACHE", "/nonexistent-host-cache")
    b = _bundle()
    folder = install_bundle(b)
    assert os.environ["AEROMANIP_CACHE"] == str(folder)
    assert (folder / "designs" / "a.pkl").read_bytes() == b"abc" and (
        folder / "k.so"
    ).read_bytes() == b"\x7fELF"
    assert built_locally(b, folder) == []
    (folder / "designs" / "new.pkl").write_bytes(b"x")
    assert built_locally(b, folder) == ["designs/new.pkl"]
    assert install_bundle(b) == folder  # once per bundle and process


def test_a_worker_on_another_code_path_is_refused(monkeypatch):
    here = code_path()
    with pytest.raises(WorkerRefused, match="code path"):
        install_bundle(_bundle(native=not here.native))
    with pytest.raises(WorkerRefused):
        install_bundle(_bundle(code="0.0.0+another-commit"))
    # AEROMANIP_NATIVE=0 forces the NumPy fallback: a bundle built with compiled kernels refuses it.
    monkeypatch.setenv("AEROMANIP_NATIVE", "0")
    assert code_path().native is False
    with pytest.raises(WorkerRefused):
        install_bundle(dataclasses.replace(_bundle(), path=here))
