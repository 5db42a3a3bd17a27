"""Property tests over user input: configuration and scenario TOML documents and the CLI's arguments.

The property: any input is either accepted or rejected with the project's ``ConfigError`` (the CLI: exit
code 2 and one line on stderr); no other exception escapes. Documents are the registered ones with random
parts replaced (wrong types, NaN and infinities, negative and huge numbers, unknown keys, random tables)
plus raw random text; CLI arguments go through ``--check``, so valid ones launch no simulation.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aeromanip import load_config
from aeromanip.config import config_dir, read_toml
from aeromanip.params import ConfigError
from aeromanip.scenarios import get_scenario
from aeromanip.validation import check_file, validate_run

pytestmark = pytest.mark.filterwarnings("ignore::aeromanip.scenarios.registry.ShadowedScenarioWarning")

SETTINGS = settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


# ------------------------------------------------------------------------------------------------
# A TOML writer (inline tables: every document is expressible, and the output is easy to check)
# ------------------------------------------------------------------------------------------------
def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string of printable characters is a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dumps(doc: dict[str, Any]) -> str:
    return "".join(f"{json.dumps(k)} = {_value(v)}\n" for k, v in doc.items())


def test_the_writer_round_trips(tmp_path):
    """Reference: the registered documents, written and read back (tomllib), are equal."""
    for path in [config_dir() / "paper.toml", *sorted((config_dir() / "scenarios").glob("*.toml"))]:
        raw = read_toml(path)
        p = tmp_path / "rt.toml"
        p.write_text(dumps(raw))
        assert read_toml(p) == raw


# ------------------------------------------------------------------------------------------------
# Strategies
# ------------------------------------------------------------------------------------------------
_text = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FFF, exclude_categories=("Cs",)), max_size=8)
_scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.0, -0.0, 1e-300, 1e300, 6, 99, 0.025, 0.0333]),
    _text,
)
_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(_text | st.sampled_from(["mass", "links"]), inner, max_size=3),
    ),
    max_leaves=8,
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a value in a nested document (dict keys and list indices)."""
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


def _replace(doc: Any, path: tuple, value: Any, delete: bool) -> Any:
    """A copy of ``doc`` with the value at ``path`` replaced by ``value`` (or deleted)."""
    head, rest = path[0], path[1:]
    out = dict(doc) if isinstance(doc, dict) else list(doc)
    if rest:
        out[head] = _replace(doc[head], rest, value, delete)
    elif delete:
        del out[head]
    else:
        out[head] = value
    return out


@st.composite
def mutated(draw, base: dict[str, Any], extra_keys: list[str]) -> dict[str, Any]:
    """``base`` with 1-3 values replaced or deleted, and possibly an extra key somewhere."""
    doc = base
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        doc = _replace(doc, path, draw(_values), delete=draw(st.booleans()) and draw(st.booleans()))
    if draw(st.booleans()):
        tables = [p for p in _paths(doc) if isinstance(_get(doc, p), dict)]
        where = draw(st.sampled_from([(), *tables]))
        key = draw(st.sampled_from(extra_keys) | _text)
        doc = _replace(doc, (*where, key), draw(_values), False)
    if not isinstance(doc, dict):
        doc = {"x": doc}
    return doc


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


PAPER = read_toml(config_dir() / "paper.toml")
SCENARIOS = [read_toml(p) for p in sorted((config_dir() / "scenarios").glob("*.toml"))]
SCENARIO_EXTRA = {
    "disturbances": {
        "payload": {"mass": 0.3, "time": 0.5},
        "rotor_failures": [{"rotor": 2, "fraction": 0.3, "time": 0.5}],
        "wind": {"mean": [1.0, 0.0, 0.0], "gust_std": [0.5, 0.5, 0.0]},
    },
    "initial": {"pos": [0.0, 0.0, 1.0], "euler": [0.1, 0.0, 0.0], "q": [0.1, 0.0, 0.0]},
}


def _write(tmp_path: Path, doc: dict[str, Any]) -> Path:
    p = tmp_path / "doc.toml"
    p.write_text(dumps(doc))
    return p


# ------------------------------------------------------------------------------------------------
# Properties
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_cfg():
    return load_config("paper")


@SETTINGS
@given(doc=mutated(PAPER, ["base", "gravity", "count", "q_max", "physics_dt", "horizon", "dt"]))
def test_config_documents_load_or_raise_config_error(tmp_path, doc):
    path = _write(tmp_path, doc)
    try:
        cfg = load_config(path)
    except ConfigError as exc:
        assert "\n" not in str(exc)
        return
    try:
        validate_run(cfg, get_scenario("hover"), duration=0.05)
    except ConfigError as exc:
        assert "\n" not in str(exc)


@SETTINGS
@given(
    doc=st.sampled_from(SCENARIOS).flatmap(
        lambda s: mutated({**s, **SCENARIO_EXTRA}, ["rotor", "fraction", "amplitude", "period", "signs"])
    )
)
def test_scenario_documents_load_or_raise_config_error(tmp_path, paper_cfg, doc):
    path = _write(tmp_path, doc)
    try:
        spec = get_scenario(str(path))
        validate_run(paper_cfg, spec, duration=0.05)
    except ConfigError as exc:
        assert "\n" not in str(exc)


@SETTINGS
@given(text=st.text(max_size=200) | st.binary(max_size=200).map(lambda b: b.decode("latin-1")))
def test_raw_text_loads_or_raises_config_error(tmp_path, text):
    p = tmp_path / "raw.toml"
    p.write_bytes(text.encode("utf-8", "surrogatepass"))
    for what in ("config", "scenario"):
        try:
            (load_config(p) if what == "config" else get_scenario(str(p)))
        except ConfigError:
            pass
    r = check_file(p)
    assert r.ok or (r.error and "\n" not in r.error)


# ------------------------------------------------------------------------------------------------
# CLI arguments through --check: exit 0 (nothing written) or 2 (one line), never a traceback
# ------------------------------------------------------------------------------------------------
_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "-1", "0.001", "0.0333", "0.05", "1e6", "1e8", "abc", "", "nan", "40"]),
)
_ints = st.one_of(st.integers(-(2**64), 2**64).map(str), st.sampled_from(["-3", "0", "1.5", "x"]))


@st.composite
def run_args(draw) -> list[str]:
    args = ["run", draw(st.sampled_from(["hover", "paper-s1", "paper-s2", "paper-s9", "SCN"]))]
    if draw(st.integers(0, 9)):
        args += ["--controller", draw(st.sampled_from(["geometric", "lpv-mpc", "ertf", "foo", ""]) | _text)]
    if draw(st.booleans()):
        args += ["--duration", draw(_numbers)]
    if draw(st.booleans()):
        args += ["--seed", draw(_ints)]
    if draw(st.booleans()):
        args += ["--config", draw(st.sampled_from(["paper", "papr", "CFG", "missing.toml", ""]))]
    return args


@st.composite
def reproduce_args(draw) -> list[str]:
    args = ["reproduce"]
    if draw(st.booleans()):
        names = draw(
            st.lists(st.sampled_from(["lpv-mpc", "ertf", "geometric", "foo", "lpv-mpc-notube"]), max_size=3)
        )
        args += ["--controllers", ",".join(names)]
    if draw(st.booleans()):
        args.append("--quick")
    if draw(st.booleans()):
        args += ["--duration", draw(_numbers)]
    if draw(st.booleans()):
        args += ["--seed", draw(_ints)]
    if draw(st.booleans()):
        args.append("--resume")
    return args


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(args=run_args() | reproduce_args())
def test_cli_arguments_validate_without_running(tmp_path, capsys, monkeypatch, args):
    from aeromanip import cli

    monkeypatch.chdir(tmp_path)
    (tmp_path / "scn.toml").write_text('name = "s"\nduration = 1.0\n[initial]\npos = [0.0, 0.0, 1.0]\n')
    (tmp_path / "cfg.toml").write_text('base = "paper"\n[uam.uav.rotors]\nthrust_max = 20.0\n')
    argv = [{"SCN": "scn.toml", "CFG": "cfg.toml"}.get(a, a) for a in args]
    out_dir = tmp_path / "out"
    built = []
    monkeypatch.setattr(
        "aeromanip.controllers.registry.make_controller", lambda *a, **k: built.append(a) or 1 / 0
    )
    code = cli.main([*argv, "--check", "--out", str(out_dir)])
    out, err = capsys.readouterr()
    assert code in (0, 2), (argv, out, err)
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("aeromanip: error:"), (argv, err)
    else:
        assert out.startswith("ok:"), (argv, out)
    assert not built and not out_dir.exists()
