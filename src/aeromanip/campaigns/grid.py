"""Grid expansion: one :class:`RunSpec` per (scenario, grid point, controller, seed), with common random
numbers and content-hashed run ids.

Seed ``i`` draws every ``uniform`` axis from a stream seeded by ``(i, axis key)`` alone, and seeds the
plant's noise and gusts with ``i``: the same draws at every grid point and for every controller. A grid
point where nothing is random (no ``uniform`` axis, no gusts, no sensor noise in the plant's config) runs
with seed 0 only. Every generated config and scenario goes through :meth:`Config.from_dict` and
:func:`scenario_from_dict`; a document they reject is a :class:`ConfigError` naming the axes.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import json
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aeromanip.campaigns.spec import Axis, CampaignSpec
from aeromanip.config import load_raw
from aeromanip.params import Config, ConfigError
from aeromanip.scenarios import ScenarioSpec, get_scenario, scenario_from_dict

__all__ = ["RunSpec", "expand", "set_path", "code_version", "run_id", "NOISE_FIELDS"]

#: Sensor-noise fields of ``sim``: a plant with any of them positive has random measurements.
NOISE_FIELDS = ("noise_pos", "noise_vel", "noise_euler", "noise_omega", "noise_q", "noise_dq")


@dataclass(frozen=True)
class RunSpec:
    """Everything that determines one run of a campaign.

    Attributes
    ----------
    run_id : str
        16 hex digits, a hash of every other field but ``point`` and of the code version.
    controller : str
        Registered controller name.
    scenario : str
        The scenario's name as the campaign file gives it.
    point : int
        Index of the grid point (within the campaign).
    seed : int
        The seed index (plant seed and draws).
    axis_values : Mapping of str to object
        Axis key -> value (a ``uniform`` axis over ``*``: one value per element, a list).
    controller_config : Mapping of str to object
        The generated controller configuration document (plain tables).
    plant_config : Mapping of str to object
        The generated plant configuration document (plain tables).
    scenario_doc : Mapping of str to object
        The generated scenario document (plain tables).
    duration : float
        Simulated duration, s.
    random : bool
        Whether anything in the run depends on the seed.
    random_axes : tuple of str
        Keys of the ``uniform`` axes (their values are draws).
    """

    run_id: str
    controller: str
    scenario: str
    point: int
    seed: int
    axis_values: Mapping[str, Any]
    controller_config: Mapping[str, Any]
    plant_config: Mapping[str, Any]
    scenario_doc: Mapping[str, Any]
    duration: float
    random: bool
    random_axes: tuple[str, ...] = ()

    @property
    def mismatch(self) -> bool:
        """Whether the plant's configuration differs from the controllers'."""
        return dict(self.plant_config) != dict(self.controller_config)


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """Package version and a hash of the package's Python source: part of every run id, so changed code
    reruns, while a change elsewhere (docs, tests, a commit of the same source) does not."""
    from importlib import metadata

    try:
        version = metadata.version("aeromanip")
    except metadata.PackageNotFoundError:
        version = "unknown"
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return f"{version}+src.{h.hexdigest()[:16]}"


def _canon(x: Any) -> str:
    return json.dumps(x, sort_keys=True, separators=(",", ":"), default=repr)


def run_id(fields: Mapping[str, Any]) -> str:
    """16 hex digits of SHA-256 over the canonical JSON of ``fields``.

    Parameters
    ----------
    fields : Mapping of str to object
        The fields that determine a run; keys are sorted, values without a JSON form hash by ``repr``.

    Returns
    -------
    str
        16 lower-case hex digits.
    """
    return hashlib.sha256(_canon(dict(fields)).encode()).hexdigest()[:16]


def _concrete(doc: Any, path: Sequence[str], where: str) -> list[tuple[str, ...]]:
    """Expand ``*`` in ``path`` over the arrays of ``doc`` (missing tables are fine: set_path makes them)."""
    if not path:
        return [()]
    head, rest = path[0], path[1:]
    if head == "*":
        if not isinstance(doc, list) or not doc:
            raise ConfigError(where, "'*' to stand for the elements of an existing non-empty array", doc)
        return [(str(i), *tail) for i, el in enumerate(doc) for tail in _concrete(el, rest, where)]
    if isinstance(doc, list):
        if not head.isdigit():
            raise ConfigError(where, f"an array index (0..{len(doc)}) or '*' at {head!r}", head)
        nxt = doc[int(head)] if int(head) < len(doc) else {}
    elif isinstance(doc, Mapping):
        nxt = doc.get(head, {})
    else:
        raise ConfigError(where, f"a table or array before {head!r}", doc)
    return [(head, *tail) for tail in _concrete(nxt, rest, where)]


def set_path(doc: Any, path: Sequence[str], value: Any, where: str) -> None:
    """Set ``doc[path] = value`` in place; creates missing tables, ``N == len(array)`` appends one.

    Parameters
    ----------
    doc : dict or list
        The document (nested tables and arrays), modified in place.
    path : sequence of str
        Keys of tables and decimal indices of arrays, outermost first.
    value : object
        The value to set.
    where : str
        Field name an error reports (e.g. the axis).

    Raises
    ------
    ConfigError : an index past the end of an array, or a path through a value that is not a table.
    """
    for i, head in enumerate(path):
        last = i == len(path) - 1
        if isinstance(doc, list):
            if not head.isdigit() or int(head) > len(doc):
                raise ConfigError(where, f"an array index 0..{len(doc)} at {head!r}", head)
            if int(head) == len(doc):
                doc.append({})
            if last:
                doc[int(head)] = value
            else:
                doc = doc[int(head)]
        elif isinstance(doc, dict):
            if last:
                doc[head] = value
            else:
                if head not in doc:
                    doc[head] = [] if path[i + 1].isdigit() else {}
                doc = doc[head]
        else:
            raise ConfigError(where, f"a table or array before {head!r}", doc)


def _draws(axis: Axis, seed: int, n: int) -> list[float]:
    """``n`` uniform draws of ``axis`` for seed ``seed``: a function of (seed, key) only."""
    assert axis.uniform is not None
    rng = np.random.default_rng([seed, zlib.crc32(axis.key.encode())])
    return [float(v) for v in rng.uniform(axis.uniform[0], axis.uniform[1], size=n)]


def _random_plant(plant: Config, scenario: ScenarioSpec) -> bool:
    wind = scenario.disturbances.wind
    gusts = wind is not None and any(s > 0.0 for s in wind.gust_std)
    return gusts or any(getattr(plant.sim, f) > 0.0 for f in NOISE_FIELDS)


def _blame(axes: Sequence[Axis], target: set[str], exc: ConfigError, what: str) -> ConfigError:
    field = exc.field.replace("[", ".").replace("]", "")
    field = field.removeprefix("scenario.") if "scenario" in target else field
    keys = [a.key for a in axes if a.target in target]
    close = [
        a.key
        for a in axes
        if a.target in target
        and all(p == "*" or p == f for p, f in zip(a.path, field.split(".")))
        and field.split(".")[0] == a.path[0]
    ]
    named = close[0] if close else (", ".join(keys) if keys else what)
    return ConfigError(
        f'axes."{named}"' if (close or keys) else what, f"a valid {what} ({exc})", show_got=False
    )


@dataclass(frozen=True)
class _Point:
    index: int
    values: Mapping[str, Any]


def expand(spec: CampaignSpec) -> list[RunSpec]:
    """Every run of ``spec``, in a fixed order (scenario, grid point, seed, controller).

    Parameters
    ----------
    spec : CampaignSpec
        The campaign: configuration, scenarios, axes, controllers, seeds and duration.

    Returns
    -------
    list of RunSpec
        The runs; a grid point where nothing is random runs with seed 0 only.

    Raises
    ------
    ConfigError : an axis path or value gives a document the validation rejects (the message names the
        axis), or an unknown scenario / config.
    """
    base_cfg = load_raw(spec.config)
    Config.from_dict(base_cfg, source=spec.config)  # the nominal config itself must be valid
    grid = spec.grid_axes
    points = [
        _Point(i, {a.key: v for a, v in zip(grid, combo)})
        for i, combo in enumerate(itertools.product(*(a.values for a in grid)))
    ]
    version = code_version()
    runs: list[RunSpec] = []
    for scenario_name in spec.scenarios:
        try:
            base_scn = dict(get_scenario(scenario_name).raw)
        except KeyError as exc:  # UnknownScenario
            raise ConfigError(
                "scenarios", "registered scenario names or scenario TOML paths", str(exc)
            ) from None
        for point in points:
            for seed in range(spec.seeds):
                docs = {"config": copy.deepcopy(base_cfg), "scenario": copy.deepcopy(base_scn)}
                values: dict[str, Any] = {}
                # config. first (both configs), then the plant copy, then plant. axes on the copy alone.
                for stage in ("config", "plant", "scenario"):
                    if stage == "plant":
                        docs["plant"] = copy.deepcopy(docs["config"])
                    for axis in spec.axes:
                        if axis.target != stage:
                            continue
                        where = f'axes."{axis.key}"'
                        paths = _concrete(docs[stage], axis.path, where)
                        if axis.random:
                            drawn = _draws(axis, seed, len(paths))
                            for p, v in zip(paths, drawn):
                                set_path(docs[stage], p, v, where)
                            values[axis.key] = drawn if "*" in axis.path else drawn[0]
                        else:
                            for p in paths:
                                set_path(docs[stage], p, copy.deepcopy(point.values[axis.key]), where)
                            values[axis.key] = point.values[axis.key]
                try:
                    ctrl_cfg = Config.from_dict(docs["config"])
                except ConfigError as exc:
                    raise _blame(spec.axes, {"config"}, exc, "config") from None
                try:
                    plant_cfg = Config.from_dict(docs["plant"])
                except ConfigError as exc:
                    raise _blame(spec.axes, {"config", "plant"}, exc, "plant config") from None
                try:
                    scn = scenario_from_dict(docs["scenario"], source=scenario_name)
                    scn.check_arm(ctrl_cfg.uam.n_joints)
                except ConfigError as exc:
                    raise _blame(spec.axes, {"scenario"}, exc, "scenario") from None
                random = bool(spec.random_axes) or _random_plant(plant_cfg, scn)
                if seed > 0 and not random:
                    continue
                duration = float(spec.duration if spec.duration is not None else scn.duration)
                for controller in spec.controllers:
                    fields = {
                        "controller": controller,
                        "controller_config": docs["config"],
                        "plant_config": docs["plant"],
                        "scenario": docs["scenario"],
                        "seed": seed,
                        "axis_values": values,
                        "duration": duration,
                        "code": version,
                    }
                    runs.append(
                        RunSpec(
                            run_id=run_id(fields),
                            controller=controller,
                            scenario=scn.name,
                            point=point.index,
                            seed=seed,
                            axis_values=values,
                            controller_config=docs["config"],
                            plant_config=docs["plant"],
                            scenario_doc=docs["scenario"],
                            duration=duration,
                            random=random,
                            random_axes=tuple(a.key for a in spec.random_axes),
                        )
                    )
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        raise ConfigError(
            "axes", "axes that give distinct runs (two grid points generate the same run)", show_got=False
        )
    return runs
