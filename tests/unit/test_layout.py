"""The package's dependencies run one way: each module imports only from layers below its own.

The layers, bottom to top: parameters and types; modelling, sets and the plant; scenarios; controllers;
the experiment (runner, records) and input validation; metrics; reporting; campaigns; the command line.
Inside the controllers, offline design code never imports the online loops, and the baselines import
nothing private of the paper's cascade. Imports are read from the source (``ast``), not executed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import aeromanip

PACKAGE = Path(aeromanip.__file__).parent

#: Top-level modules and packages of ``aeromanip`` by layer (a module may import its own and lower layers).
LAYERS = (
    {"params", "types", "rotations", "native", "config", "progress", "gl"},
    {"modelling", "sets", "plant"},
    {"scenarios"},
    {"controllers"},
    {"experiment", "validation"},
    {"metrics"},
    {"reporting", "tuning"},
    {"campaigns"},
    {"cli", "__main__", "__init__"},
)
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}

#: Online modules that no design module may import.
ONLINE = ("loop", "mpc", "kernel", "kernels", "monitors", "cascade", "outer")


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        out.append((".".join(parts), path))
    return out


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module, imported names) of every ``aeromanip`` import in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "aeromanip":
            out.append((node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.split(".")[0] == "aeromanip"]
    return out


def test_every_top_level_module_has_a_layer():
    tops = {name.split(".")[0] for name, _ in _modules()}
    assert tops <= set(LAYER), f"modules without a layer: {sorted(tops - set(LAYER))}"


def test_dependencies_run_one_way():
    bad = []
    for name, path in _modules():
        mine = LAYER[name.split(".")[0]]
        for module, _ in _imports(path):
            parts = module.split(".")
            if len(parts) < 2:
                continue
            theirs = LAYER.get(parts[1])
            if theirs is not None and theirs > mine:
                bad.append(f"{name} imports {module}")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_design_code_imports_no_online_code():
    bad = []
    for name, path in _modules():
        if not (name.endswith(".design") or name.endswith("envelope") or name.endswith("design_cache")):
            continue
        for module, _ in _imports(path):
            leaf = module.split(".")[-1]
            if module.startswith("aeromanip.controllers") and leaf in ONLINE:
                bad.append(f"{name} imports {module}")
    assert not bad, "\n".join(bad)


def test_baselines_import_nothing_private_of_the_paper_cascade():
    bad = []
    for name, path in _modules():
        if not name.startswith("controllers.baselines"):
            continue
        for module, names in _imports(path):
            if module.startswith("aeromanip.controllers") and "baselines" not in module:
                bad += [f"{name}: {module}.{n}" for n in names if n.startswith("_")]
            if module == "aeromanip.controllers.lpv_mpc":
                bad.append(f"{name} imports the paper's cascade assembly {module}")
    assert not bad, "\n".join(bad)
