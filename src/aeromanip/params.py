"""Validated parameter models of the UAM, its plant, its controllers and the simulation.

Every section of a configuration is a frozen dataclass whose fields are declared with :func:`setting`: its
default (stated there and nowhere else), how the TOML value is read and checked, its unit and one line of
documentation. :func:`parse` reads any section the same way, and each class's docstring lists its
settings, generated from those declarations. Vectors are read-only ``numpy`` arrays. A wrong field
raises :class:`ConfigError`, whose message names the field and what is expected, e.g.::

    uam.arm.links[1].mass: expected a positive number (kg), got -1.0

Units are SI throughout (kg, m, s, N, N·m, rad). ``docs/configuration.md`` shows every setting.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import re
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, TypeVar

import numpy as np

__all__ = [
    "ConfigError",
    "Context",
    "setting",
    "parse",
    "section",
    "number",
    "integer",
    "flag",
    "choice",
    "vector",
    "unit_vector",
    "diagonal",
    "LinkParams",
    "ArmParams",
    "RotorParams",
    "UAVParams",
    "UAMParams",
    "TranslationMPCParams",
    "AttitudeMPCParams",
    "ArmMPCParams",
    "ControllerParams",
    "TubeDesignParams",
    "GeometricParams",
    "ERTFParams",
    "SimParams",
    "Config",
]


class ConfigError(ValueError):
    """A configuration field is wrong; the message names the field and what is expected.

    Parameters
    ----------
    field_path : str
        Dotted path of the field, e.g. ``uam.arm.links[1].mass``.
    expected : str
        What the field must be (and, where it helps, how to fix it).
    got : object, optional
        The value found.
    show_got : bool, default True
        Append ``got`` to the message.

    Attributes
    ----------
    field : str
        The field's dotted path (``field_path``).
    expected : str
        What the field must be.
    """

    def __init__(self, field_path: str, expected: str, got: Any = None, *, show_got: bool = True):
        self.field = field_path
        self.expected = expected
        msg = f"{field_path}: expected {expected}"
        if show_got:
            msg += f", got {got!r}"
        super().__init__(msg)


# ----------------------------------------------------------------------------------------------
# Readers: ``read(value, path, ctx) -> parsed``; ``ctx`` carries what a section's sizes depend on.
# ----------------------------------------------------------------------------------------------
Reader = Callable[[Any, str, "Context"], Any]
T = TypeVar("T")


@dataclass(frozen=True)
class Context:
    """What the size of a section's vectors depends on.

    Parameters
    ----------
    n_joints : int, default 0
        Number of arm joints (0 where no arm is known yet).
    """

    n_joints: int = 0


def _number_of(x: Any, path: str, *, positive: bool = False, nonneg: bool = False, unit: str = "") -> float:
    what = "a positive number" if positive else "a non-negative number" if nonneg else "a finite number"
    what += f" ({unit})" if unit else ""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ConfigError(path, what, x)
    v = float(x)
    if not math.isfinite(v) or (positive and v <= 0.0) or (nonneg and v < 0.0):
        raise ConfigError(path, what, x)
    return v


def _vector_of(
    x: Any, path: str, n: int, *, positive: bool = False, nonneg: bool = False, unit: str = ""
) -> np.ndarray:
    what = f"a list of {n} {'positive ' if positive else 'non-negative ' if nonneg else ''}numbers"
    what += f" ({unit})" if unit else ""
    if not isinstance(x, Sequence) or isinstance(x, str) or len(x) != n:
        raise ConfigError(path, what, x)
    out = np.array([_number_of(v, f"{path}[{i}]", positive=positive, nonneg=nonneg) for i, v in enumerate(x)])
    out.setflags(write=False)
    return out


def _checked(ok: Callable[[Any], bool], expected: str, convert: Callable[[Any], T]) -> Reader:
    """A reader returning ``convert(x)`` where ``ok(x)``, else raising ``ConfigError(path, expected, x)``."""

    def read(x: Any, path: str, ctx: Context) -> T:
        """Check the TOML value ``x`` and convert it.

        Parameters
        ----------
        x : object
            The TOML value.
        path : str
            Its dotted path, for error messages.
        ctx : Context
            Unused (the reader signature).

        Returns
        -------
        object
            The converted value.

        Raises
        ------
        ConfigError
            ``x`` fails the check; the message names ``path`` and what was expected.
        """
        if not ok(x):
            raise ConfigError(path, expected, x)
        return convert(x)

    return read


def _size_in(size: int | Callable[[Context], int], ctx: Context) -> int:
    """A vector reader's length: ``size``, or ``size(ctx)`` where it depends on the context."""
    return size(ctx) if callable(size) else size


def number(
    *, positive: bool = False, nonneg: bool = False, unit: str = "", maximum: float | None = None
) -> Reader:
    """A reader of a finite number (positive or non-negative where asked, at most ``maximum``).

    Parameters
    ----------
    positive : bool, default False
        Require a number > 0.
    nonneg : bool, default False
        Require a number >= 0.
    unit : str, default ""
        The unit the error message names; empty: none.
    maximum : float or None, optional
        The largest value allowed; None: no upper bound.

    Returns
    -------
    callable
        ``read(value, path, ctx) -> float``; a boolean, a non-number, a non-finite number or one out of
        bounds raises :class:`ConfigError`.
    """

    def read(x: Any, path: str, ctx: Context) -> float:
        v = _number_of(x, path, positive=positive, nonneg=nonneg, unit=unit)
        if maximum is not None and v > maximum:
            raise ConfigError(path, f"a number <= {maximum}" + (f" ({unit})" if unit else ""), x)
        return v

    return read


def integer(minimum: int = 1) -> Reader:
    """A reader of an integer >= ``minimum``.

    Parameters
    ----------
    minimum : int, default 1
        The smallest value allowed.

    Returns
    -------
    callable
        ``read(value, path, ctx) -> int``; a boolean, a non-integer or a smaller one raises
        :class:`ConfigError`.
    """

    def ok(x: Any) -> bool:
        return not isinstance(x, bool) and isinstance(x, int) and x >= minimum

    return _checked(ok, f"an integer >= {minimum}", int)


#: The reader of true or false (``read(value, path, ctx) -> bool``; any other value raises
#: :class:`ConfigError`).
flag: Reader = _checked(lambda x: isinstance(x, bool), "true or false", bool)


def choice(*options: str) -> Reader:
    """A reader of one of ``options``.

    Parameters
    ----------
    *options : str
        The allowed values.

    Returns
    -------
    callable
        ``read(value, path, ctx) -> str``; any other value raises :class:`ConfigError`.
    """
    return _checked(lambda x: x in options, " or ".join(repr(o) for o in options), str)


def vector(size: int | Callable[[Context], int], *, positive: bool = False, unit: str = "") -> Reader:
    """A reader of a list of ``size`` finite numbers, returned as a read-only array.

    Parameters
    ----------
    size : int or callable
        Number of entries, or ``size(ctx) -> int`` where it depends on the context.
    positive : bool, default False
        Require every entry > 0.
    unit : str, default ""
        The unit the error message names; empty: none.

    Returns
    -------
    callable
        ``read(value, path, ctx) -> numpy.ndarray`` of shape (size,); a wrong length or entry raises
        :class:`ConfigError`.
    """

    def read(x: Any, path: str, ctx: Context) -> np.ndarray:
        return _vector_of(x, path, _size_in(size, ctx), positive=positive, unit=unit)

    return read


def unit_vector(x: Any, path: str, ctx: Context) -> np.ndarray:
    """Read a unit vector of 3 numbers (norm 1 within 1e-9).

    Parameters
    ----------
    x : object
        The TOML value.
    path : str
        Its dotted path, for error messages.
    ctx : Context
        Unused (the reader signature).

    Returns
    -------
    numpy.ndarray
        (3,) the vector, read-only.

    Raises
    ------
    ConfigError
        ``x`` is not a list of 3 finite numbers of norm 1.
    """
    v = _vector_of(x, path, 3)
    if abs(float(np.linalg.norm(v)) - 1.0) > 1e-9:
        raise ConfigError(path, "a unit vector of 3 numbers (norm 1)", list(x))
    return v


def diagonal(size: int | Callable[[Context], int], *, positive: bool = True, unit: str = "") -> Reader:
    """A reader of a diagonal weight or box: a scalar (the same on every entry) or a list of ``size`` entries.

    Parameters
    ----------
    size : int or callable
        Number of entries, or ``size(ctx) -> int`` where it depends on the context.
    positive : bool, default True
        Require entries > 0; False: entries >= 0.
    unit : str, default ""
        The unit the error message names; empty: none.

    Returns
    -------
    callable
        ``read(value, path, ctx) -> numpy.ndarray`` of shape (size,), read-only; a wrong length or entry
        raises :class:`ConfigError`.
    """

    def read(x: Any, path: str, ctx: Context) -> np.ndarray:
        n = _size_in(size, ctx)
        if isinstance(x, (int, float)) and not isinstance(x, bool):
            v = np.full(n, _number_of(x, path, positive=positive, nonneg=not positive, unit=unit))
            v.setflags(write=False)
            return v
        return _vector_of(x, path, n, positive=positive, nonneg=not positive, unit=unit)

    return read


def _joints(ctx: Context) -> int:
    return ctx.n_joints


def _arm_states(ctx: Context) -> int:
    return 2 * ctx.n_joints


# ----------------------------------------------------------------------------------------------
# Declaring and parsing sections
# ----------------------------------------------------------------------------------------------
#: Marks a setting without a default (the file must state it).
REQUIRED: Any = object()


def setting(default: Any, read: Reader, doc: str, *, unit: str = "") -> Any:
    """Declare one setting of a section (a dataclass field).

    Parameters
    ----------
    default : object
        The value when the file leaves it out, as it would be written in the file (parsed by ``read`` like a
        stated value); :data:`REQUIRED` for none; None for an optional setting.
    read : callable
        The reader ``read(value, path, ctx)`` that checks and converts the value.
    doc : str
        One line saying what it is.
    unit : str, default ""
        Its unit (for the documentation).

    Returns
    -------
    dataclasses.Field
        The field (its dataclass default is ``default`` as written).
    """
    meta = {"read": read, "doc": doc, "unit": unit, "default": default}
    if default is REQUIRED:
        return field(metadata=meta)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


def _table(x: Any, path: str) -> Mapping[str, Any]:
    if not isinstance(x, Mapping):
        raise ConfigError(path, "a table", x)
    return x


def _reject_unknown(d: Mapping[str, Any], allowed: set[str], path: str) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise ConfigError(where, f"one of the known keys {sorted(allowed)}", unknown[0])


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def parse(cls: type[T], d: Any, path: str, ctx: Context | None = None) -> T:
    """Read the section ``cls``, the section's dataclass, from the table ``d``.

    Every field declared with :func:`setting` is read from ``d`` or, when absent, from its default;
    unknown keys are rejected; then the class's ``_check(values, path, ctx)`` (if any) checks relations
    between fields and fills derived ones.

    Parameters
    ----------
    d : mapping of str to object
        The parsed TOML table.
    path : str
        Its dotted path, for error messages.
    ctx : Context or None, optional
        What vector sizes depend on; None: ``Context()`` (no arm).

    Returns
    -------
    object
        The section, an instance of ``cls``.

    Raises
    ------
    ConfigError
        ``d`` is not a table, or a field is missing, unknown or wrong; the message names it.
    """
    ctx = Context() if ctx is None else ctx
    d = _table(d, path)
    declared = [f for f in fields(cls) if "read" in f.metadata]
    _reject_unknown(d, {f.name for f in declared}, path)
    values: dict[str, Any] = {}
    for f in declared:
        raw = d[f.name] if f.name in d else f.metadata["default"]
        if raw is REQUIRED:
            raise ConfigError(_join(path, f.name), "this field (it is required)", show_got=False)
        values[f.name] = None if raw is None else f.metadata["read"](raw, _join(path, f.name), ctx)
    check = getattr(cls, "_check", None)
    if check is not None:
        values = check(values, path, ctx)
    return cls(**values)


def _type_name(annotation: Any) -> str:
    """A field's annotation in numpydoc's words: ``np.ndarray | None`` reads ``numpy.ndarray or None``.

    Parameters
    ----------
    annotation : str or type
        The dataclass field's type (a string under postponed evaluation of annotations).

    Returns
    -------
    str
        The type as a numpydoc entry states it.
    """
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", repr(annotation))
    return " or ".join(part.strip().replace("np.ndarray", "numpy.ndarray") for part in text.split("|"))


def _sentence(text: str) -> str:
    """``text`` with its first letter capitalised where it starts with a plain lower-case word.

    A first word that is a symbol or a name (``k_m``, ``K_η``, ``|p|``) is left as written.

    Parameters
    ----------
    text : str
        One line of a setting's documentation.

    Returns
    -------
    str
        The line as the start of a sentence.
    """
    if re.match(r"[a-z]+(?:-[a-z]+)*(?=[ ,:;(]|$)", text):
        return text[0].upper() + text[1:]
    return text


def settings_doc(cls: type) -> str:
    """The "Parameters" section of a section's docstring, from its :func:`setting` declarations.

    Parameters
    ----------
    cls : type
        The section's dataclass.

    Returns
    -------
    str
        A numpydoc ``Parameters`` section: one entry per declared setting, its type from the field's
        annotation, its description the setting's documentation line with the unit and the default.
    """
    lines = ["Parameters", "----------"]
    for f in fields(cls):
        if "doc" not in f.metadata:
            continue
        meta = f.metadata
        unit = f" ({meta['unit']})" if meta["unit"] else ""
        default = meta["default"]
        if default is REQUIRED:
            dflt = " Required."
        elif isinstance(default, dict):
            dflt = " Default: its section's defaults."
        else:
            dflt = f" Default: {default!r}."
        text = f"{_sentence(meta['doc'])}{unit}.{dflt}".replace("..", ".")
        lines.append(f"{f.name} : {_type_name(f.type)}")
        lines.append(
            textwrap.fill(
                text,
                width=110,
                initial_indent="    ",
                subsequent_indent="    ",
                break_long_words=False,
                break_on_hyphens=False,
            )
        )
    return "\n".join(lines)


#: The sections of a configuration file, in the order ``docs/configuration.md`` lists them.
def _sections() -> list[tuple[str, type]]:
    return [
        ("[[uam.arm.links]]", LinkParams),
        ("[uam.uav.rotors]", RotorParams),
        ("[controller]", ControllerParams),
        ("[controller.translation]", TranslationMPCParams),
        ("[controller.attitude]", AttitudeMPCParams),
        ("[controller.arm]", ArmMPCParams),
        ("[controller.tube]", TubeDesignParams),
        ("[controller.geometric]", GeometricParams),
        ("[controller.ertf]", ERTFParams),
        ("[sim]", SimParams),
    ]


def settings_markdown() -> str:
    """Every setting of every section as markdown tables (the text of ``docs/configuration.md``).

    Returns
    -------
    str
        Markdown: an introduction, then per section its title, the first line of its docstring and a table
        of its settings (default, unit, meaning).
    """
    lines = [
        "# Configuration settings",
        "",
        "Generated from the declarations in `src/aeromanip/params.py` "
        "(`python -m aeromanip.params > docs/configuration.md`); a test keeps the two equal. "
        "`[uam]` takes `gravity` (m/s², default 9.81) and the tables `[uam.uav]` (`mass`, kg; `inertia`, "
        "the three principal moments, kg m²; both required) and `[uam.arm]` (`links`, required).",
        "",
    ]
    for title, cls in _sections():
        doc = (cls.__doc__ or "").split("\n\nParameters\n")[0].strip().splitlines()[0]
        lines += [
            f"## `{title}`",
            "",
            doc,
            "",
            "| setting | default | unit | meaning |",
            "| --- | --- | --- | --- |",
        ]
        for f in fields(cls):
            meta = f.metadata
            if "doc" not in meta:
                continue
            d = meta["default"]
            shown = "required" if d is REQUIRED else "its section" if isinstance(d, dict) else f"`{d!r}`"
            lines.append(f"| `{f.name}` | {shown} | {meta['unit'] or ''} | {meta['doc']} |")
        lines.append("")
    return "\n".join(lines)


def section(cls: type[T]) -> type[T]:
    """Class decorator: append the generated settings documentation to the class docstring.

    Parameters
    ----------
    cls : type
        A frozen dataclass whose fields are declared with :func:`setting`.

    Returns
    -------
    type
        ``cls`` itself, its docstring dedented and followed by :func:`settings_doc`'s ``Parameters``
        section.
    """
    cls.__doc__ = inspect.cleandoc(cls.__doc__ or "") + "\n\n" + settings_doc(cls) + "\n"
    return cls


def _ro(a: Any) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


# ----------------------------------------------------------------------------------------------
# UAM
# ----------------------------------------------------------------------------------------------
@section
@dataclass(frozen=True)
class LinkParams:
    """One arm link and the joint that moves it.

    The link frame is the parent frame (link 1's parent: the UAV body) translated to ``joint_pos`` and
    rotated by q about ``joint_axis``.
    """

    joint_axis: np.ndarray = setting(REQUIRED, unit_vector, "unit vector of the revolute joint, parent frame")
    joint_pos: np.ndarray = setting(
        REQUIRED, vector(3, unit="m"), "joint origin in the parent frame (link 1: the mount point)", unit="m"
    )
    mass: float = setting(REQUIRED, number(positive=True, unit="kg"), "link mass", unit="kg")
    com: np.ndarray = setting(REQUIRED, vector(3, unit="m"), "link CoM in the link frame", unit="m")
    inertia: np.ndarray = setting(
        REQUIRED,
        vector(3, positive=True, unit="kg m^2"),
        "principal moments about the CoM along the link-frame axes",
        unit="kg m^2",
    )
    tip: np.ndarray | None = setting(
        None,
        vector(3, unit="m"),
        "far end of the link in the link frame (next joint, end effector); None: twice the CoM",
        unit="m",
    )
    torque_limit: float = setting(5.0, number(positive=True, unit="N m"), "joint motor limit", unit="N m")
    q_min: float = setting(-2.0, number(unit="rad"), "lower joint angle bound", unit="rad")
    q_max: float = setting(2.0, number(unit="rad"), "upper joint angle bound", unit="rad")
    dq_max: float = setting(6.0, number(positive=True, unit="rad/s"), "joint rate bound", unit="rad/s")

    @staticmethod
    def _check(v: dict[str, Any], path: str, ctx: Context) -> dict[str, Any]:
        if v["q_max"] <= v["q_min"]:
            raise ConfigError(
                f"{path}.q_max", f"a number greater than q_min = {v['q_min']} (rad)", v["q_max"]
            )
        if v["tip"] is None:
            v["tip"] = _ro(2.0 * v["com"])
        return v

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> LinkParams:
        """Read a link table (see :func:`parse`); a missing ``tip`` becomes twice the CoM.

        Parameters
        ----------
        d : mapping of str to object
            The ``[[uam.arm.links]]`` table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        LinkParams
            The link; ``q_max`` must exceed ``q_min``.

        Raises
        ------
        ConfigError
            A field is missing, unknown or wrong; the message names it.
        """
        return parse(cls, d, path)


@dataclass(frozen=True)
class ArmParams:
    """The serial arm, links ordered from base to tip.

    Parameters
    ----------
    links : tuple of LinkParams
        The links (``[[uam.arm.links]]``), at least one.
    """

    links: tuple[LinkParams, ...]

    @property
    def n(self) -> int:
        """Number of joints n_l."""
        return len(self.links)

    @property
    def mass(self) -> float:
        """Total arm mass, kg."""
        return float(sum(link.mass for link in self.links))

    @property
    def torque_limits(self) -> np.ndarray:
        """(n,) joint torque limits, N·m."""
        return np.array([link.torque_limit for link in self.links])

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> ArmParams:
        """Read the ``[uam.arm]`` table.

        Parameters
        ----------
        d : mapping of str to object
            The ``[uam.arm]`` table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        ArmParams
            The arm; ``links`` is required and non-empty.

        Raises
        ------
        ConfigError
            A field is missing, unknown or wrong; the message names it.
        """
        d = _table(d, path)
        _reject_unknown(d, {"links"}, path)
        links = d.get("links")
        if links is None:
            raise ConfigError(f"{path}.links", "this field (it is required)", show_got=False)
        if not isinstance(links, Sequence) or isinstance(links, str) or len(links) == 0:
            raise ConfigError(f"{path}.links", "a non-empty array of link tables ([[uam.arm.links]])", links)
        return cls(tuple(LinkParams.from_dict(lk, f"{path}.links[{i}]") for i, lk in enumerate(links)))


@section
@dataclass(frozen=True)
class RotorParams:
    """Rotor layout and actuator model of the multirotor (assumed values: the paper gives none).

    Rotors are evenly spaced on a circle in the body x-y plane; spins alternate, rotor 0 counter-clockwise
    seen from above. Rotor i adds s_i·k_m·T_i of yaw torque about body z.
    """

    count: int = setting(6, integer(minimum=4), "number of rotors (even)")
    arm_length: float = setting(
        0.4, number(positive=True, unit="m"), "distance of each rotor from the body z axis", unit="m"
    )
    first_angle: float = setting(0.0, number(unit="rad"), "azimuth of rotor 0 from body x", unit="rad")
    height: float = setting(0.05, number(unit="m"), "rotor plane height above the body origin", unit="m")
    yaw_coefficient: float = setting(
        0.016, number(positive=True, unit="N m per N"), "k_m, yaw drag torque per unit thrust", unit="N m/N"
    )
    thrust_min: float = setting(0.0, number(nonneg=True, unit="N"), "per-rotor minimum thrust", unit="N")
    thrust_max: float = setting(25.0, number(positive=True, unit="N"), "per-rotor maximum thrust", unit="N")
    time_constant: float = setting(
        0.02, number(nonneg=True, unit="s"), "first-order motor lag from commanded to actual thrust", unit="s"
    )

    @staticmethod
    def _check(v: dict[str, Any], path: str, ctx: Context) -> dict[str, Any]:
        if v["count"] % 2:
            raise ConfigError(f"{path}.count", "an even number of rotors (spins alternate)", v["count"])
        if v["thrust_max"] <= v["thrust_min"]:
            raise ConfigError(
                f"{path}.thrust_max",
                f"a number greater than thrust_min = {v['thrust_min']} (N)",
                v["thrust_max"],
            )
        return v

    @property
    def spins(self) -> np.ndarray:
        """(count,) spin direction s_i = +1 (counter-clockwise seen from above) or -1, alternating."""
        return np.array([1.0 if i % 2 == 0 else -1.0 for i in range(self.count)])

    @property
    def positions(self) -> np.ndarray:
        """(count, 3) rotor hub positions in the body frame, m."""
        ang = self.first_angle + 2.0 * np.pi * np.arange(self.count) / self.count
        return np.column_stack(
            [self.arm_length * np.cos(ang), self.arm_length * np.sin(ang), np.full(self.count, self.height)]
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> RotorParams:
        """Read the ``[uam.uav.rotors]`` table.

        Parameters
        ----------
        d : mapping of str to object
            The ``[uam.uav.rotors]`` table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        RotorParams
            The rotors; ``count`` must be even and ``thrust_max`` exceed ``thrust_min``.

        Raises
        ------
        ConfigError
            A field is missing, unknown or wrong; the message names it.
        """
        return parse(cls, d, path)


@dataclass(frozen=True)
class UAVParams:
    """The multirotor body.

    Parameters
    ----------
    mass : float
        Body mass, kg.
    inertia : numpy.ndarray
        (3,) principal inertia about its CoM (the body origin), kg·m².
    rotors : RotorParams
        The rotors (``[uam.uav.rotors]``).
    """

    mass: float
    inertia: np.ndarray
    rotors: RotorParams

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str) -> UAVParams:
        """Read the ``[uam.uav]`` table; ``mass`` and ``inertia`` are required, ``rotors`` defaults.

        Parameters
        ----------
        d : mapping of str to object
            The ``[uam.uav]`` table.
        path : str
            Its dotted path, for error messages.

        Returns
        -------
        UAVParams
            The multirotor body.

        Raises
        ------
        ConfigError
            A field is missing, unknown or wrong; the message names it.
        """
        d = _table(d, path)
        _reject_unknown(d, {"mass", "inertia", "rotors"}, path)
        for key in ("mass", "inertia"):
            if key not in d:
                raise ConfigError(f"{path}.{key}", "this field (it is required)", show_got=False)
        return cls(
            mass=_number_of(d["mass"], f"{path}.mass", positive=True, unit="kg"),
            inertia=_vector_of(d["inertia"], f"{path}.inertia", 3, positive=True, unit="kg m^2"),
            rotors=RotorParams.from_dict(d.get("rotors", {}), f"{path}.rotors"),
        )


@dataclass(frozen=True)
class UAMParams:
    """The whole aerial manipulator.

    Parameters
    ----------
    gravity : float
        Gravitational acceleration, m/s², acting along −z of the inertial frame (``[uam]`` default 9.81).
    uav : UAVParams
        The multirotor body.
    arm : ArmParams
        The arm.
    """

    gravity: float
    uav: UAVParams
    arm: ArmParams

    @property
    def m_uav(self) -> float:
        """UAV body mass, kg (the m of eqs. 3a, 5a, 12a and of the LMPC model)."""
        return self.uav.mass

    @property
    def m_total(self) -> float:
        """Total UAM mass, kg (the m of the paper's base acceleration f_z/m)."""
        return self.uav.mass + self.arm.mass

    @property
    def n_joints(self) -> int:
        """Number of arm joints."""
        return self.arm.n

    def structure_hash(self) -> str:
        """Hash of every number the symbolic model bakes in (cache key of generated code)."""
        payload = json.dumps(_jsonable(asdict(self.arm)) | {"m_uav": self.m_uav, "I": list(self.uav.inertia)})
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str = "uam") -> UAMParams:
        """Read the ``[uam]`` table; ``uav`` and ``arm`` are required, ``gravity`` defaults to 9.81 m/s².

        Parameters
        ----------
        d : mapping of str to object
            The ``[uam]`` table.
        path : str, default "uam"
            Its dotted path, for error messages.

        Returns
        -------
        UAMParams
            The aerial manipulator.

        Raises
        ------
        ConfigError
            A field is missing, unknown or wrong; the message names it.
        """
        d = _table(d, path)
        _reject_unknown(d, {"gravity", "uav", "arm"}, path)
        for key in ("uav", "arm"):
            if key not in d:
                raise ConfigError(f"{path}.{key}", "this field (it is required)", show_got=False)
        return cls(
            gravity=_number_of(d.get("gravity", 9.81), f"{path}.gravity", positive=True, unit="m/s^2"),
            uav=UAVParams.from_dict(d["uav"], f"{path}.uav"),
            arm=ArmParams.from_dict(d["arm"], f"{path}.arm"),
        )


# ----------------------------------------------------------------------------------------------
# Controllers
# ----------------------------------------------------------------------------------------------
@section
@dataclass(frozen=True)
class TranslationMPCParams:
    """Translational LMPC, eqs. (13)-(18) and Table II (``[controller.translation]``)."""

    horizon: int = setting(8, integer(), "prediction horizon N (paper: 8)")
    dt: float = setting(0.05, number(positive=True, unit="s"), "period (paper: 0.05)", unit="s")
    Q: np.ndarray = setting(
        10.0, diagonal(12, positive=False), "diagonal weight of the Δ-augmented state (paper: 10 I_12)"
    )
    R: np.ndarray = setting(0.1, diagonal(3), "diagonal weight of Δu (paper: 0.1 I_3)")
    vel_max: float = setting(4.0, number(positive=True, unit="m/s"), "bound on |ẋ|, |ẏ|, |ż|", unit="m/s")
    tilt_max: float = setting(
        0.6, number(positive=True, unit="rad"), "bound on the tilt of the commanded force", unit="rad"
    )


@section
@dataclass(frozen=True)
class AttitudeMPCParams:
    """The attitude tube LPV-MPC, eqs. (22)-(38) and Table II (``[controller.attitude]``)."""

    horizon: int = setting(4, integer(), "prediction horizon N (paper: 4)")
    dt: float = setting(0.025, number(positive=True, unit="s"), "period (paper: 0.025)", unit="s")
    Q: np.ndarray = setting(15.0, diagonal(3, positive=False), "diagonal weight of ω (paper: 15 I_3)")
    R: np.ndarray = setting(0.01, diagonal(3), "diagonal weight of the input (paper: 0.01 I_3)")
    P: np.ndarray = setting(
        15.0,
        diagonal(3),
        "terminal weight (paper: 15 I_3; replaced by a weight satisfying (49) where it fails)",
    )
    state_max: np.ndarray = setting(3.0, diagonal(3, unit="rad/s"), "box |ω_i| <= state_max_i", unit="rad/s")
    ancillary_R_scale: float = setting(
        1.0, number(positive=True), "the tube's gain K is the LQR gain of (Q, ancillary_R_scale R)"
    )
    design_seed: int = setting(
        20240531, integer(minimum=0), "seed of the design's envelope samples (check samples: seed + 1)"
    )


@section
@dataclass(frozen=True)
class ArmMPCParams:
    """The arm tube LPV-MPC, eqs. (39)-(48) and Table II (``[controller.arm]``)."""

    horizon: int = setting(5, integer(), "prediction horizon N (paper: 5)")
    dt: float = setting(0.025, number(positive=True, unit="s"), "period (paper: 0.025)", unit="s")
    Q: np.ndarray = setting(
        100.0, diagonal(_arm_states, positive=False), "diagonal weight of (q, q̇) (paper: 100 I_6)"
    )
    R: np.ndarray = setting(0.01, diagonal(_joints), "diagonal weight of the input (paper: 0.01 I_3)")
    P: np.ndarray = setting(
        100.0, diagonal(_arm_states), "terminal weight, 2n x 2n (the paper prints 100 I_3)"
    )
    state_max: np.ndarray | None = setting(
        None,
        diagonal(_arm_states),
        "box on (q, q̇) (rad, rad/s); None: the joint limits, with dq_max less controller.arm_rate_margin",
    )
    ancillary_R_scale: float = setting(
        1.0, number(positive=True), "the tube's gain K is the LQR gain of (Q, ancillary_R_scale R)"
    )
    terminal_rate_weight: float | None = setting(
        None,
        number(positive=True),
        "None: the terminal set's law is K; a number: the computed-torque law K_f(θ) with A(θ) + B(θ) K_f(θ) "
        "= A_cl, A_cl the double integrator under the LQR of (diag(Q_q, this weight), R)",
    )
    design_seed: int = setting(
        20240601, integer(minimum=0), "seed of the design's envelope samples (check samples: seed + 1)"
    )


@section
@dataclass(frozen=True)
class GeometricParams:
    """Gains of the ``geometric`` baseline (``[controller.geometric]``).

    Gains are normalised by the inertia they act on, so they read as closed-loop poles: attitude
    ``τ = J(−k_R e_R − k_ω e_ω) + ...`` and arm ``τ_arm = M(q̈_r + K_d ė + K_p e) + C q̇ + G``.
    """

    k_R: np.ndarray = setting(
        20.0, diagonal(3), "attitude stiffness per unit inertia (roll, pitch, yaw)", unit="1/s^2"
    )
    k_omega: np.ndarray = setting(12.0, diagonal(3), "body-rate damping per unit inertia", unit="1/s")
    arm_kp: np.ndarray = setting(64.0, diagonal(_joints), "joint stiffness", unit="1/s^2")
    arm_kd: np.ndarray = setting(16.0, diagonal(_joints), "joint damping", unit="1/s")
    attitude_gain: float = setting(
        6.0, number(positive=True, unit="1/s"), "K_η of this cascade's attitude reference", unit="1/s"
    )
    accelerations: str = setting(
        "measured",
        choice("measured", "quasi-static"),
        "ω̇, q̈ of the RNE reaction feedforward: backward differences of the measurement, or zero",
    )

    @classmethod
    def default(cls, n_joints: int) -> GeometricParams:
        """The default gains for an arm of ``n_joints`` joints.

        Parameters
        ----------
        n_joints : int
            Number of arm joints (the size of ``arm_kp`` and ``arm_kd``).

        Returns
        -------
        GeometricParams
            The section with every setting at its default.
        """
        return parse(cls, {}, "controller.geometric", Context(n_joints))


@section
@dataclass(frozen=True)
class ERTFParams:
    """The ERTF baseline's free choices (``[controller.ertf]``); its MPCs share the lpv-mpc settings.

    The paper does not say where the reaction estimate's accelerations come from nor whether the nominal
    MPCs keep a terminal constraint; both are chosen by the tuning rule (``aeromanip tune ertf``).
    """

    attitude_gain: float = setting(
        10.0, number(positive=True, unit="1/s"), "K_η of this cascade's attitude reference", unit="1/s"
    )
    accelerations: str = setting(
        "measured",
        choice("measured", "quasi-static"),
        "ω̇, q̈ of the RNE reaction estimate: backward differences of the measurement, or zero",
    )
    terminal: bool = setting(True, flag, "the nominal MPCs keep the terminal constraint x̃(N) ∈ X_f")


@section
@dataclass(frozen=True)
class TubeDesignParams:
    """The operating envelope and rate bounds of the tube designs (``[controller.tube]``).

    The envelope is the box of scheduling signals the designs sample (parameter box, Schur check, terminal
    weight, rate bounds) and over which the disturbance sets W(i|k) bound the states and inputs. The rates
    bound how fast each scheduling signal may change; through sampled Jacobians they give the
    parameter-rate bounds Δθ̄ (times ``margin``).
    """

    omega: float = setting(1.5, number(positive=True), "|p|, |q|, |r| envelope", unit="rad/s")
    q: float = setting(0.6, number(positive=True), "|q_i| envelope", unit="rad")
    dq: float = setting(3.0, number(positive=True), "|q̇_i| envelope", unit="rad/s")
    domega: float = setting(20.0, number(positive=True), "|ω̇| envelope", unit="rad/s^2")
    f_z: tuple[float, float] = setting(
        [0.6, 1.6],
        lambda x, p, c: _thrust_envelope(x, p),
        "(min, max) thrust envelope, multiples of m_total g",
    )
    rate_omega: float = setting(20.0, number(positive=True), "bound on |ω̇| for Δω", unit="rad/s^2")
    rate_q: float = setting(2.0, number(positive=True), "bound on |q̇| for Δq", unit="rad/s")
    rate_dq: float = setting(25.0, number(positive=True), "bound on |q̈| for Δq̇", unit="rad/s^2")
    rate_domega: float = setting(600.0, number(positive=True), "bound on |ω̈| for Δω̇", unit="rad/s^3")
    rate_f_z: float = setting(20.0, number(positive=True), "bound on |ḟ_z|", unit="N/s")
    ddq_error: float = setting(
        10.0, number(positive=True), "assumed error of the q̈ the attitude's τ̄ is evaluated at", unit="rad/s^2"
    )
    domega_error: float = setting(
        10.0, number(positive=True), "assumed error of the ω̇ the arm's T is evaluated at", unit="rad/s^2"
    )
    margin: float = setting(1.2, number(positive=True), "factor on the sampled rate bounds (>= 1)")
    samples: int = setting(400, integer(minimum=10), "parameter samples of each design")
    input_fraction: float = setting(
        0.5, number(positive=True, maximum=1.0), "share of the actuator box the terminal law may use, (0, 1]"
    )
    check_samples: int = setting(
        4000,
        integer(minimum=0),
        "further samples (half at envelope corners) at which K must be Schur, (49) hold and X_f be invariant",
    )

    @staticmethod
    def _check(v: dict[str, Any], path: str, ctx: Context) -> dict[str, Any]:
        if v["margin"] < 1.0:
            raise ConfigError(f"{path}.margin", "a number >= 1", v["margin"])
        return v


def _thrust_envelope(x: Any, path: str) -> tuple[float, float]:
    fz = _vector_of(x, path, 2, positive=True)
    if fz[1] <= fz[0]:
        raise ConfigError(path, "[min, max] with max > min (multiples of m_total g)", list(fz))
    return (float(fz[0]), float(fz[1]))


def _compute_delay(x: Any, path: str) -> str | float:
    if x in ("none", "measured"):
        return str(x)
    return _number_of(x, path, nonneg=True, unit="s; or 'none' or 'measured'")


def _subsection(cls: type) -> Reader:
    def read(x: Any, path: str, ctx: Context) -> Any:
        return parse(cls, x, path, ctx)

    return read


@section
@dataclass(frozen=True)
class ControllerParams:
    """All controllers (``[controller]``): the cascade of Algorithm 1, its options, the baselines' gains."""

    translation: TranslationMPCParams = setting(
        {}, _subsection(TranslationMPCParams), "the translational LMPC"
    )
    attitude: AttitudeMPCParams = setting({}, _subsection(AttitudeMPCParams), "the attitude tube LPV-MPC")
    arm: ArmMPCParams = setting({}, _subsection(ArmMPCParams), "the arm tube LPV-MPC")
    attitude_gain: float = setting(
        10.0,
        number(positive=True, unit="1/s"),
        "K_η of the MPC cascades' attitude-error feedback ω_r = T(η)(η̇_r + K_η (η_r − η))",
        unit="1/s",
    )
    geometric: GeometricParams = setting({}, _subsection(GeometricParams), "gains of the geometric baseline")
    ertf: ERTFParams = setting({}, _subsection(ERTFParams), "choices of the ERTF baseline")
    tube: TubeDesignParams = setting({}, _subsection(TubeDesignParams), "the envelope of the tube designs")
    rate_feedforward: bool = setting(
        False, flag, "include η̇_r (backward difference of successive attitude references) in ω_r"
    )
    actuator_lag: bool = setting(
        False,
        flag,
        "model the rotors' first-order lag: a state of the attitude MPCs, the period means of nmpc's thrusts",
    )
    exact_allocation: bool = setting(
        False, flag, "the attitude MPCs constrain their first torque to what the allocation gives exactly"
    )
    arm_rate_margin: float = setting(
        0.0,
        number(nonneg=True, unit="rad/s"),
        "the arm MPCs' default joint-rate box is dq_max less this",
        unit="rad/s",
    )
    nmpc: Mapping[str, Any] = setting(
        {}, lambda x, p, c: dict(_table(x, p)), "the [controller.nmpc] table, read by the NMPC's NMPCParams"
    )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str, arm: ArmParams) -> ControllerParams:
        """Read the ``[controller]`` table for an arm ``arm`` (vector sizes and the arm's state box).

        An absent ``controller.arm.state_max`` becomes the joint limits of the UAM: max(−q_min, q_max) on
        q (rad), dq_max less ``arm_rate_margin`` on q̇ (rad/s).

        Parameters
        ----------
        d : mapping of str to object
            The ``[controller]`` table.
        path : str
            Its dotted path, for error messages.
        arm : ArmParams
            The arm the controllers drive.

        Returns
        -------
        ControllerParams
            The controllers' settings.

        Raises
        ------
        ConfigError
            A field is missing, unknown or wrong (``attitude.terminal_rate_weight`` is the arm's alone, and
            ``arm_rate_margin`` must be less than every link's ``dq_max``); the message names it.
        """
        d = _table(d, path)
        if "terminal_rate_weight" in _table(d.get("attitude", {}), f"{path}.attitude"):
            raise ConfigError(
                f"{path}.attitude.terminal_rate_weight",
                "no such key for the attitude (the computed-torque terminal law is the arm's); remove it",
                d["attitude"]["terminal_rate_weight"],
            )
        out = parse(cls, d, path, Context(arm.n))
        margin = out.arm_rate_margin
        if any(margin >= lk.dq_max for lk in arm.links):
            raise ConfigError(f"{path}.arm_rate_margin", "less than every link's dq_max", margin)
        if out.arm.state_max is None:  # the joint limits of the UAM: one source of truth
            box = _ro(
                [max(-lk.q_min, lk.q_max) for lk in arm.links] + [lk.dq_max - margin for lk in arm.links]
            )
            out = replace(out, arm=replace(out.arm, state_max=box))
        return out


# ----------------------------------------------------------------------------------------------
# Simulation
# ----------------------------------------------------------------------------------------------
@section
@dataclass(frozen=True)
class SimParams:
    """Simulation settings (``[sim]``).

    ``integrator``: "implicitfast" (semi-implicit Euler, the faster) or "RK4" (4th order, the plant's
    accuracy reference); docs/plant.md says what the choice changes in closed loop.
    """

    physics_dt: float = setting(0.001, number(positive=True, unit="s"), "physics step", unit="s")
    mode: str = setting(
        "rotors",
        choice("rotors", "wrench"),
        "plant input: rotor thrusts (allocation, lag, limits) or the exact wrench",
    )
    noise_pos: float = setting(0.0, number(nonneg=True), "position noise std dev", unit="m")
    noise_vel: float = setting(0.0, number(nonneg=True), "velocity noise std dev", unit="m/s")
    noise_euler: float = setting(0.0, number(nonneg=True), "Euler angle noise std dev", unit="rad")
    noise_omega: float = setting(0.0, number(nonneg=True), "body rate noise std dev", unit="rad/s")
    noise_q: float = setting(0.0, number(nonneg=True), "joint angle noise std dev", unit="rad")
    noise_dq: float = setting(0.0, number(nonneg=True), "joint rate noise std dev", unit="rad/s")
    integrator: str = setting("implicitfast", choice("RK4", "implicitfast"), "the plant's MuJoCo integrator")
    compute_delay: str | float = setting(
        "none",
        lambda x, p, c: _compute_delay(x, p),
        "each command takes effect this long after its measurement, for every controller: 'none', "
        "'measured' (the controller call's wall time) or seconds; rounded up to physics steps, at most "
        "one control period",
    )


@dataclass(frozen=True)
class Config:
    """A complete configuration: the UAM, its controllers and the simulation.

    Parameters
    ----------
    uam : UAMParams
        The aerial manipulator.
    controller : ControllerParams
        The controllers.
    sim : SimParams
        The simulation.
    source : str, default "<dict>"
        Where it came from (a registered name or a path).
    raw : mapping of str to object
        The parsed TOML it was read from (not compared between configurations).
    """

    uam: UAMParams
    controller: ControllerParams
    sim: SimParams
    source: str = "<dict>"
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> Config:
        """Read and validate a whole configuration document.

        Parameters
        ----------
        d : mapping of str to object
            The parsed TOML document: ``[uam]`` (required), ``[controller]`` and ``[sim]``.
        source : str, default "<dict>"
            Where it came from (a registered name or a path).

        Returns
        -------
        Config
            The configuration, ``raw`` set to ``d``.

        Raises
        ------
        ConfigError
            A field is missing, unknown or wrong; the message names it.
        """
        _reject_unknown(d, {"uam", "controller", "sim"}, "")
        if "uam" not in d:
            raise ConfigError("uam", "this field (it is required)", show_got=False)
        uam = UAMParams.from_dict(d["uam"], "uam")
        return cls(
            uam=uam,
            controller=ControllerParams.from_dict(d.get("controller", {}), "controller", uam.arm),
            sim=parse(SimParams, d.get("sim", {}), "sim"),
            source=source,
            raw=d,
        )


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [float(v) for v in x.ravel()]
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


if __name__ == "__main__":
    print(settings_markdown(), end="")
