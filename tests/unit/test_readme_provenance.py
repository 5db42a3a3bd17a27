"""The README's generated results say which source they came from, and it is the committed source.

The block records the git tree hashes of ``src/`` and ``configs/`` it was generated from; they must equal
HEAD's, so a change to the code or the configuration that is committed without regenerating the README
(``make run``) fails here.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from aeromanip.reporting.readme import block_trees

ROOT = Path(__file__).resolve().parents[2]


def _head_tree(folder: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", f"HEAD:{folder}"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip()


def test_readme_results_come_from_the_committed_source():
    if _head_tree("src") is None:
        pytest.skip("not a git checkout")
    trees = block_trees((ROOT / "README.md").read_text())
    assert set(trees) == {"src", "configs"}, f"the README block names no source trees: {trees}"
    for folder, tree in trees.items():
        head = _head_tree(folder)
        assert tree == head, (
            f"README results were generated from {folder}/ tree {tree}, HEAD's is {head}: run `make run` "
            "and commit the regenerated README"
        )


def test_block_trees_reads_what_results_block_writes():
    from aeromanip.reporting.readme import BEGIN, END, results_block

    summary = {
        "scenarios": [],
        "controllers": [],
        "source_trees": {"src": "a" * 40, "configs": "b" * 40},
        "durations_s": {},
    }
    text = f"x\n{BEGIN}\n{results_block(summary, {}, [], 'r.md')}\n{END}\n"
    assert block_trees(text) == {"src": "a" * 40, "configs": "b" * 40}
