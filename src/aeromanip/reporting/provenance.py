"""Which source a study's numbers came from: git tree hashes of ``src/`` and ``configs/``.

A tree hash names the content of a folder exactly (it is what ``git rev-parse HEAD:src`` prints once that
content is committed). It is computed from the working tree, uncommitted changes included, with a
temporary index, so a study run before a commit records the hash that commit will have.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

__all__ = ["TRACKED", "repository_root", "tree_hashes"]

#: The folders whose content determines a study's numbers.
TRACKED = ("src", "configs")


def repository_root(start: Path | None = None) -> Path | None:
    """The root of the git checkout holding ``start`` (default: this package), None outside git.

    Parameters
    ----------
    start : a path inside the checkout.

    Returns
    -------
    pathlib.Path or None : the root.
    """
    here = Path(__file__).resolve().parent if start is None else Path(start)
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--show-toplevel"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return Path(out.stdout.strip())


def tree_hashes(root: Path | None = None, folders: tuple[str, ...] = TRACKED) -> dict[str, str] | None:
    """Git tree hash of each of ``folders`` as they are in the working tree of ``root``.

    Parameters
    ----------
    root : the checkout (default: :func:`repository_root`).
    folders : folders relative to the root.

    Returns
    -------
    dict or None : folder -> 40-hex tree hash; None outside a git checkout.
    """
    root = repository_root() if root is None else root
    if root is None:
        return None
    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, GIT_INDEX_FILE=str(Path(tmp) / "index"))
        try:
            for folder in folders:
                git = ["git", "-C", str(root)]
                subprocess.run([*git, "read-tree", "--empty"], env=env, check=True, capture_output=True)
                subprocess.run([*git, "add", "-A", "--", folder], env=env, check=True, capture_output=True)
                res = subprocess.run(
                    [*git, "write-tree", f"--prefix={folder}/"],
                    env=env,
                    check=True,
                    capture_output=True,
                    text=True,
                )
                out[folder] = res.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None
    return out
