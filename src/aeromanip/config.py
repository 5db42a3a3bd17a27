"""Loading configurations from TOML: registered names (``configs/*.toml``) or paths.

A file may start with ``base = "NAME_OR_PATH"``: every table it does not state is inherited from the
base (tables merge key by key; arrays such as ``[[uam.arm.links]]`` replace the base's array whole).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from aeromanip.params import Config, ConfigError

__all__ = ["load_config", "registered_configs", "read_toml", "config_dir"]


def config_dir() -> Path:
    """Folder of the registered configuration files.

    Returns
    -------
    pathlib.Path
        The package's ``data`` folder, which holds ``NAME.toml`` per registered name.
    """
    return Path(str(resources.files("aeromanip") / "data"))


def registered_configs() -> list[str]:
    """Names accepted by :func:`load_config` besides paths.

    Returns
    -------
    list of str
        The stems of the registered configuration files, sorted.
    """
    return sorted(p.stem for p in config_dir().glob("*.toml"))


def read_toml(path: Path, what: str = "config") -> dict[str, Any]:
    """Parse one TOML file.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    what : str, default "config"
        The field the error message names; for ``"config"`` it also lists the registered names.

    Returns
    -------
    dict of str to object
        The parsed document.

    Raises
    ------
    ConfigError
        The file is missing, not valid TOML, not UTF-8 text, or not readable.
    """
    if not path.is_file():
        names = f" or one of {', '.join(registered_configs())}" if what == "config" else ""
        raise ConfigError(what, f"an existing TOML file{names}", str(path))
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(what, f"valid TOML in {path} ({exc})", show_got=False) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(what, f"a UTF-8 text file, {path} is not ({exc.reason})", show_got=False) from None
    except OSError as exc:
        raise ConfigError(
            what, f"a readable file, {path} is not ({exc.strerror or exc})", show_got=False
        ) from None


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        return p
    if str(name_or_path) not in registered_configs():
        raise ConfigError(
            "config", f"a registered config name ({', '.join(registered_configs())}) or a TOML path", str(p)
        )
    return config_dir() / f"{name_or_path}.toml"


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def load_raw(name_or_path: str | Path, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The merged dictionary of a config and its chain of bases (no validation).

    A ``base`` is a registered name, or a path relative to the folder of the file that names it.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A registered name (see :func:`registered_configs`) or a path to a TOML file.
    _seen : tuple of pathlib.Path, default ()
        The resolved files of the chain so far (a cycle check); callers leave it out.

    Returns
    -------
    dict of str to object
        The document, every table it does not state inherited from its bases; without the ``base`` key.

    Raises
    ------
    ConfigError
        A file is missing or unreadable, a name is not registered, or the bases form a cycle.
    """
    path = _resolve(name_or_path)
    if path.resolve() in _seen:
        raise ConfigError("base", "a chain of bases without cycles", str(path))
    raw = read_toml(path)
    base = raw.pop("base", None)
    if base is None:
        return raw
    expected = f"a config name {registered_configs()} or a TOML path (relative to {path.parent})"
    if not isinstance(base, str):
        raise ConfigError("base", expected, base)
    # A registered name, or a path relative to the folder of the file that names it (not the CWD).
    named = "/" not in base and Path(base).suffix != ".toml"
    if named and base not in registered_configs():
        raise ConfigError("base", expected, base)
    base_path = _resolve(base) if named else Path(base) if Path(base).is_absolute() else path.parent / base
    if not base_path.is_file():
        raise ConfigError("base", expected, base)
    return _merge(load_raw(base_path, (*_seen, path.resolve())), raw)


def load_config(name_or_path: str | Path = "paper", overrides: Mapping[str, Any] | None = None) -> Config:
    """Load and validate a configuration.

    Physical plausibility (rigid-body inertias, thrust margin) is checked where a configuration is used
    for a run: :func:`aeromanip.validation.check_config` and :func:`aeromanip.validation.validate_run`.

    Parameters
    ----------
    name_or_path : str or pathlib.Path, default "paper"
        A registered name (see :func:`registered_configs`) or a path to a TOML file.
    overrides : mapping of str to object or None, optional
        Nested mapping merged on top (same schema as the file); None: none.

    Returns
    -------
    Config
        The validated configuration, its ``source`` the name or path given.

    Raises
    ------
    ConfigError
        A field is wrong or missing; the message names the field and what is expected.
    """
    raw = load_raw(name_or_path)
    if overrides:
        raw = _merge(raw, overrides)
    return Config.from_dict(raw, source=str(name_or_path))
