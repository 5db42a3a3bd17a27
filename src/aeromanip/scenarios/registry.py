"""The versioned scenario registry: ``configs/scenarios/*.toml`` (installed as package data).

Each registered scenario is one TOML file whose ``name`` is its key and whose ``version`` is bumped when a
number changes; records store ``name@version`` and a digest of the parameters. A path to any other TOML
file in the same format (see :mod:`aeromanip.scenarios.spec`) is accepted wherever a name is; records
store its ``name``, its absolute path (``scenario_source``) and its digest. A file whose ``name`` is a
registered one is accepted with a :class:`ShadowedScenarioWarning`: its record is not the registered
scenario's, whatever its name says.
"""

from __future__ import annotations

import warnings
from functools import lru_cache
from pathlib import Path

from aeromanip.config import config_dir, read_toml
from aeromanip.params import ConfigError
from aeromanip.scenarios.spec import ScenarioSpec, scenario_from_dict

__all__ = [
    "UnknownScenario",
    "ShadowedScenarioWarning",
    "scenario_dir",
    "scenario_names",
    "get_scenario",
    "load_scenario_file",
]


class UnknownScenario(KeyError):
    """No scenario of that name is registered (and it is not a path to a scenario file)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ShadowedScenarioWarning(UserWarning):
    """A scenario file uses the name of a registered scenario (its numbers may differ)."""


def scenario_dir() -> Path:
    """Folder of the registered scenario files.

    Returns
    -------
    pathlib.Path
        The ``scenarios`` folder of the registered configurations.
    """
    return config_dir() / "scenarios"


def load_scenario_file(path: str | Path) -> ScenarioSpec:
    """Read and validate one scenario file.

    Parameters
    ----------
    path : str or pathlib.Path
        The scenario TOML file.

    Returns
    -------
    ScenarioSpec
        The scenario, its ``source`` the file's absolute path.

    Raises
    ------
    ConfigError
        The file is missing or malformed; the message names the wrong field.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError("scenario", "an existing scenario TOML file", str(p))
    return scenario_from_dict(read_toml(p, what="scenario"), source=str(p.resolve()))


@lru_cache(maxsize=1)
def _registered() -> dict[str, ScenarioSpec]:
    out: dict[str, ScenarioSpec] = {}
    for p in sorted(scenario_dir().glob("*.toml")):
        spec = load_scenario_file(p)
        spec = ScenarioSpec(**{**spec.__dict__, "source": f"registry:{spec.name}"})
        if spec.name in out:
            raise ConfigError(f"{p.name}: scenario.name", "a name no other registered file uses", spec.name)
        out[spec.name] = spec
    return out


def scenario_names() -> list[str]:
    """Names of the registered scenarios.

    Returns
    -------
    list of str
        The names, sorted.
    """
    return sorted(_registered())


def get_scenario(name_or_path: str | Path) -> ScenarioSpec:
    """A registered scenario by name, or a scenario file by path (``*.toml`` or an existing file).

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A registered name (see :func:`scenario_names`) or a path to a scenario file.

    Returns
    -------
    ScenarioSpec
        The scenario; a registered one's ``source`` is ``registry:NAME``.

    Raises
    ------
    UnknownScenario
        Not a registered name nor a file.
    ConfigError
        The file is malformed (the message names the field).

    Warns
    -----
    ShadowedScenarioWarning
        The file uses the name of a registered scenario.
    """
    s = str(name_or_path)
    if s in _registered():
        return _registered()[s]
    if s.endswith(".toml") or Path(s).is_file():
        spec = load_scenario_file(s)
        registered = _registered().get(spec.name)
        if registered is not None:
            same = (
                "the same numbers as" if registered.digest() == spec.digest() else "numbers that differ from"
            )
            warnings.warn(
                f"scenario file {spec.source} uses the registered name {spec.name!r} with {same} the "
                f"registered one; it is recorded with its path and digest {spec.digest()}",
                ShadowedScenarioWarning,
                stacklevel=2,
            )
        return spec
    raise UnknownScenario(
        f"unknown scenario {s!r}; registered: {', '.join(scenario_names())} (or a .toml path)"
    )
