"""Atomic result folders (aeromanip.experiment.output.atomic_dir): complete or absent, never mixed."""

from __future__ import annotations

import errno
import multiprocessing as mp
import os
import shutil
from pathlib import Path

import pytest

from aeromanip.experiment.output import TEMP_MARKER, atomic_dir


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if TEMP_MARKER in p.name)


def test_the_result_appears_only_when_complete(tmp_path):
    target = tmp_path / "a" / "run"
    with atomic_dir(target) as tmp:
        assert tmp.parent == target.parent and tmp.is_dir() and not target.exists()
        (tmp / "record.npz").write_bytes(b"1")
        assert not target.exists()
    assert sorted(p.name for p in target.iterdir()) == ["record.npz"]
    assert _leftovers(target.parent) == []


def test_a_failing_body_leaves_the_previous_result(tmp_path):
    target = tmp_path / "run"
    with atomic_dir(target) as tmp:
        (tmp / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_dir(target) as tmp:
        (tmp / "new.txt").write_text("new")
        raise RuntimeError("simulated crash")
    assert sorted(p.name for p in target.iterdir()) == ["old.txt"]
    assert _leftovers(tmp_path) == []


def test_a_new_result_replaces_the_old_one_whole(tmp_path):
    target = tmp_path / "run"
    with atomic_dir(target) as tmp:
        (tmp / "a").write_text("1")
        (tmp / "b").write_text("1")
    with atomic_dir(target) as tmp:
        (tmp / "a").write_text("2")
    assert {p.name: p.read_text() for p in target.iterdir()} == {"a": "2"}
    assert _leftovers(tmp_path) == []


def test_keep_starts_from_the_old_files_without_changing_them(tmp_path):
    target = tmp_path / "run"
    with atomic_dir(target) as tmp:
        (tmp / "sub").mkdir()
        (tmp / "sub" / "a").write_text("1")
    before = (target / "sub" / "a").stat().st_ino
    with atomic_dir(target, keep=True) as tmp:
        assert (tmp / "sub" / "a").read_text() == "1"
        new = tmp / "sub" / "b"
        new.write_text("2")
        assert not (target / "sub" / "b").exists()
    assert (target / "sub" / "a").read_text() == "1" and (target / "sub" / "b").read_text() == "2"
    assert (target / "sub" / "a").stat().st_ino == before  # a hard link, not a copy


def test_a_file_in_the_way_is_an_error_before_the_body(tmp_path):
    target = tmp_path / "run"
    target.write_text("")
    with pytest.raises(NotADirectoryError), atomic_dir(target):
        raise AssertionError("the body must not run")


def _writer(target: str, tag: str, n: int) -> None:
    with atomic_dir(target) as tmp:
        for i in range(n):
            (tmp / f"f{i:03d}").write_text(tag)


def test_concurrent_writers_leave_one_complete_result(tmp_path):
    """Four processes write 200 files each into the same target, ten times; every final folder holds the
    200 files of a single writer."""
    target = tmp_path / "run"
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    for round_ in range(10):
        procs = [ctx.Process(target=_writer, args=(str(target), f"{round_}-{w}", 200)) for w in range(4)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
            assert p.exitcode == 0
        tags = {p.read_text() for p in target.iterdir()}
        assert len(tags) == 1 and len(os.listdir(target)) == 200
    assert _leftovers(tmp_path) == []


def test_a_target_moved_aside_while_clashing_is_retried(tmp_path, monkeypatch):
    """Our rename onto an existing result fails; before we look, another writer moves that result aside.
    The clash is told by its errno, so the write is retried and lands (it used to be reported as an error)."""
    target = tmp_path / "run"
    target.mkdir()
    (target / "old.txt").write_text("old")
    real_rename = os.rename
    raced = []

    def racing(src, dst):
        if not raced and Path(dst) == target:
            raced.append(True)
            shutil.rmtree(target)  # the other writer's move, between our failed rename and our check
            raise OSError(errno.ENOTEMPTY, "Directory not empty", str(src))
        return real_rename(src, dst)

    monkeypatch.setattr(os, "rename", racing)
    with atomic_dir(target) as tmp:
        (tmp / "new.txt").write_text("new")
    assert raced and sorted(p.name for p in target.iterdir()) == ["new.txt"]
    assert _leftovers(tmp_path) == []
