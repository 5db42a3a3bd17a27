"""Campaign files: what a campaign TOML states, validated into frozen dataclasses.

A campaign file::

    name = "robustness"
    config = "paper"                       # the controllers' model and the nominal plant (name or path)
    scenarios = ["paper-s1", "paper-s2"]   # registered names or scenario TOML paths
    controllers = ["lpv-mpc", "ertf"]      # registered controller names
    seeds = 5                              # runs per grid point (only where something is random)
    duration = 20.0                        # optional, s (default: each scenario's)

    [axes]                                 # dotted paths into one of three documents:
    "plant.uam.uav.mass" = { values = [5.0, 5.5] }          # plant. : the plant's config only (mismatch)
    "config.sim.noise_pos" = { values = [0.0, 0.01] }       # config. : the plant's and controllers' config
    "scenario.disturbances.payload.mass" = { values = [0.3] }   # scenario. : the scenario document
    "plant.uam.arm.links.*.mass" = { uniform = [0.14, 0.20] }   # per seed, one draw per array element

A ``values`` axis is a grid axis (the grid is their Cartesian product); a ``uniform = [low, high]`` axis is
drawn per seed. ``.N`` indexes an array (``N`` equal to its length appends a table), ``*`` stands for every
element of an array. Relative paths (``config``, scenario files) are resolved against the campaign file's
folder. Errors raise :class:`~aeromanip.params.ConfigError` naming the key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aeromanip.config import read_toml
from aeromanip.params import ConfigError

__all__ = ["Axis", "CampaignSpec", "load_campaign", "campaign_from_dict", "TARGETS"]

#: Axis prefixes and the document each one changes.
TARGETS = ("plant", "config", "scenario")

_KEYS = {"name", "config", "scenarios", "controllers", "seeds", "duration", "axes"}


@dataclass(frozen=True)
class Axis:
    """One axis of a campaign.

    Attributes
    ----------
    key : str
        The dotted path as written (``plant.uam.uav.mass``).
    target : str
        ``"plant"``, ``"config"`` or ``"scenario"`` (the first component).
    path : tuple of str
        The remaining components (strings; ``"*"`` and decimal indices included).
    values : tuple
        The grid values (a ``values`` axis), else empty.
    uniform : (float, float) or None
        ``(low, high)`` of a per-seed uniform draw, else None.
    """

    key: str
    target: str
    path: tuple[str, ...]
    values: tuple[Any, ...] = ()
    uniform: tuple[float, float] | None = None

    @property
    def random(self) -> bool:
        """Whether the axis is drawn per seed."""
        return self.uniform is not None


@dataclass(frozen=True)
class CampaignSpec:
    """A parsed campaign file.

    Attributes
    ----------
    name : str
        Campaign name.
    config : str
        The controllers' config (name or resolved path).
    scenarios : tuple of str
        Scenario names or resolved paths.
    controllers : tuple of str
        Controller names.
    seeds : int
        Runs per grid point where something is random (≥ 1).
    duration : float or None
        Simulated duration of each run, s, or None for each scenario's own.
    axes : tuple of Axis
        Grid and random axes, in file order.
    source : str
        The file it was read from.
    """

    name: str
    config: str
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: int
    duration: float | None
    axes: tuple[Axis, ...]
    source: str = "<dict>"

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        """The ``values`` axes."""
        return tuple(a for a in self.axes if not a.random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        """The ``uniform`` axes."""
        return tuple(a for a in self.axes if a.random)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))


def _axis(key: Any, body: Any) -> Axis:
    where = f"axes.{key!r}" if not isinstance(key, str) else f'axes."{key}"'
    parts = tuple(key.split(".")) if isinstance(key, str) else ()
    if len(parts) < 2 or parts[0] not in TARGETS or any(not p for p in parts):
        raise ConfigError(where, "a dotted path starting with plant., config. or scenario.", key)
    if not isinstance(body, Mapping) or set(body) not in ({"values"}, {"uniform"}):
        raise ConfigError(where, "a table with exactly one of values = [...] or uniform = [low, high]", body)
    if "values" in body:
        values = body["values"]
        if not isinstance(values, Sequence) or isinstance(values, str) or not values:
            raise ConfigError(f"{where}.values", "a non-empty array", values)
        if len({repr(v) for v in values}) != len(values):
            raise ConfigError(f"{where}.values", "distinct values", values)
        return Axis(key=key, target=parts[0], path=parts[1:], values=tuple(values))
    u = body["uniform"]
    if not (isinstance(u, Sequence) and len(u) == 2 and all(_finite(v) for v in u) and u[0] < u[1]):
        raise ConfigError(f"{where}.uniform", "[low, high] with finite low < high", u)
    return Axis(key=key, target=parts[0], path=parts[1:], uniform=(float(u[0]), float(u[1])))


def _names(d: Mapping[str, Any], key: str) -> tuple[str, ...]:
    x = d.get(key)
    if not isinstance(x, Sequence) or isinstance(x, str) or not x or not all(isinstance(v, str) for v in x):
        raise ConfigError(key, "a non-empty array of names", x)
    if len(set(x)) != len(x):
        raise ConfigError(key, "distinct names", x)
    return tuple(x)


def _resolve(name_or_path: str, folder: Path | None) -> str:
    looks_like_path = name_or_path.endswith(".toml") or "/" in name_or_path
    if folder is None or not looks_like_path or Path(name_or_path).is_absolute():
        return name_or_path
    return str((folder / name_or_path).resolve())


def campaign_from_dict(
    d: Mapping[str, Any], source: str = "<dict>", folder: Path | None = None
) -> CampaignSpec:
    """Validate a parsed campaign file (names are checked here; documents in :mod:`.grid`).

    Parameters
    ----------
    d : Mapping of str to object
        The parsed campaign file.
    source : str, optional
        Where it came from, kept in :attr:`CampaignSpec.source`.
    folder : Path or None, optional
        Folder that relative config and scenario paths resolve against; None resolves them against the
        working directory.

    Returns
    -------
    CampaignSpec
        The validated campaign.

    Raises
    ------
    ConfigError : a key is missing or wrong; the message names it.
    """
    if not isinstance(d, Mapping):
        raise ConfigError("campaign", "a table", d)
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise ConfigError(unknown[0], f"one of the known keys {sorted(_KEYS)}", unknown[0])
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError("name", "a non-empty string", name)
    config = d.get("config", "paper")
    if not isinstance(config, str) or not config:
        raise ConfigError("config", "a config name or TOML path", config)
    seeds = d.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError("seeds", "an integer >= 1", seeds)
    duration = d.get("duration")
    if duration is not None and not (_finite(duration) and duration > 0):
        raise ConfigError("duration", "a positive number of seconds", duration)
    axes_raw = d.get("axes", {})
    if not isinstance(axes_raw, Mapping):
        raise ConfigError("axes", "a table of dotted paths", axes_raw)
    from aeromanip.controllers.registry import controller_names

    controllers = _names(d, "controllers")
    for c in controllers:
        if c not in controller_names():
            raise ConfigError("controllers", f"registered controller names {controller_names()}", c)
    return CampaignSpec(
        name=name,
        config=_resolve(config, folder),
        scenarios=tuple(_resolve(s, folder) for s in _names(d, "scenarios")),
        controllers=controllers,
        seeds=seeds,
        duration=None if duration is None else float(duration),
        axes=tuple(_axis(k, v) for k, v in axes_raw.items()),
        source=source,
    )


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign file.

    Parameters
    ----------
    path : str or Path
        The campaign TOML; relative paths inside it resolve against its folder.

    Returns
    -------
    CampaignSpec
        The validated campaign.

    Raises
    ------
    ConfigError
        The file is unreadable or a key is missing or wrong; the message names it.
    """
    p = Path(path)
    return campaign_from_dict(read_toml(p, what="campaign"), source=str(p), folder=p.parent)
