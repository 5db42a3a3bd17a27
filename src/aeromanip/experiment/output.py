"""Atomic output folders: a result appears complete under its name, or not at all.

One protocol for every command that writes a folder of results (``run``, ``reproduce``, campaigns,
streamed records)::

    with atomic_dir("results/s1-geo") as tmp:    # tmp: an empty folder beside the target
        save_record(record, tmp)
        ...                                      # write everything into tmp
    # here results/s1-geo holds exactly what was written into tmp

The body writes into a fresh folder ``.<name>.tmp-<random>`` in the target's parent (same file system, so
the final move is a rename). When the body returns, the folder replaces the target: a reader sees the old
complete result or the new complete one, never a mixture. When the body raises, the temporary folder is
removed and the target is left as it was. Two processes writing the same target at once each finish with
their own rename; the target ends as one of the two complete results.

``keep=True`` starts the temporary folder with the target's current files (hard links where the file
system allows, copies otherwise), for writers that update part of a result (``reproduce --resume``).
Files must then be replaced (written to a new name and renamed, as
:func:`aeromanip.experiment.records.write_atomic` does), never modified in place: a hard-linked file
changed in place would change the old result too.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_dir", "prepare_parent", "TEMP_MARKER"]

#: Part of the name of every temporary folder (``.<name>.tmp-<random>``), for cleaning up after a crash.
TEMP_MARKER = ".tmp-"

_MAX_SWAPS = 50


def _not_a_folder(target: Path) -> bool:
    """Whether ``target`` exists and is not a folder, from one ``stat`` (two would race with a writer that
    moves the target aside between them: it would read as existing, then as not a folder)."""
    try:
        return not stat.S_ISDIR(os.stat(target).st_mode)
    except FileNotFoundError:
        return False


def prepare_parent(target: str | Path) -> Path:
    """Create the parent folder of ``target`` and check that a folder can be made in it.

    Parameters
    ----------
    target : str or pathlib.Path
        The result folder to be written (it need not exist).

    Returns
    -------
    pathlib.Path
        ``target`` as a path.

    Raises
    ------
    OSError
        The parent cannot be created or written, or ``target`` exists and is not a folder
        (:class:`NotADirectoryError`).
    """
    target = Path(target)
    if _not_a_folder(target):
        raise NotADirectoryError(20, "exists and is not a folder", str(target))
    target.parent.mkdir(parents=True, exist_ok=True)
    probe = tempfile.mkdtemp(prefix=f".{target.name}{TEMP_MARKER}probe-", dir=target.parent)
    os.rmdir(probe)
    return target


def _seed_from(src: Path, dst: Path) -> None:
    """Populate ``dst`` with the files of ``src``: hard links, or copies where links are not allowed."""

    def link_or_copy(a: str, b: str) -> None:
        try:
            os.link(a, b)
        except OSError:
            shutil.copy2(a, b)

    shutil.copytree(src, dst, copy_function=link_or_copy, dirs_exist_ok=True, symlinks=True)


def _replace_dir(tmp: Path, target: Path) -> None:
    """Move ``tmp`` to ``target``, moving a previous ``target`` aside first (retried if others race)."""
    for _ in range(_MAX_SWAPS):
        try:
            os.rename(tmp, target)  # succeeds when the target is absent (or an empty folder)
            return
        except OSError as exc:
            # Only the errno tells a clash with an existing result from a real error: by the time the
            # target is looked at, another writer may have moved it aside.
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                if _not_a_folder(target):
                    raise NotADirectoryError(20, "exists and is not a folder", str(target)) from exc
                raise
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}{TEMP_MARKER}old-", dir=target.parent))
        try:
            os.rename(target, old / "result")
        except FileNotFoundError:  # another writer moved it first: try again
            pass
        finally:
            shutil.rmtree(old, ignore_errors=True)
    raise OSError(f"could not move {tmp} to {target}: other writers kept replacing it")


@contextlib.contextmanager
def atomic_dir(target: str | Path, *, keep: bool = False) -> Iterator[Path]:
    """Write a result folder atomically (see the module docstring).

    Parameters
    ----------
    target : str or pathlib.Path
        The folder the result should end up in; its parent is created.
    keep : bool, default False
        Start from a copy (hard links where the file system allows) of the target's current contents.

    Yields
    ------
    pathlib.Path
        The temporary folder to write into (beside ``target``).

    Raises
    ------
    OSError
        The parent is not writable or ``target`` is a file (before the body runs), or other writers kept
        replacing the target (after it).
    """
    target = prepare_parent(target)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}{TEMP_MARKER}", dir=target.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; a result folder is an ordinary folder
        if keep and target.is_dir():
            _seed_from(target, tmp)
        yield tmp
        _replace_dir(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
