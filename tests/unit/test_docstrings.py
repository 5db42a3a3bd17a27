"""Every public name documents each parameter of its signature in numpydoc form.

A public name is a name in a module's ``__all__`` that the module itself defines: a function, a class, or
a public method of such a class (``__call__`` included; static and class methods too). Each parameter of
its signature, apart from ``self``, ``cls``, ``*args`` and ``**kwargs``, has its own entry in the
docstring, read by numpydoc's parser (``numpydoc.docscrape``), which must read the docstring without a
warning. A function or method documents its parameters under ``Parameters`` (or ``Other Parameters``);
a class documents its constructor's parameters under ``Parameters``, and a dataclass may document its
fields under ``Attributes`` instead. Each entry names one parameter: numpydoc reads ``x1, x2 : float``,
but one description for two parameters is where their units and shapes get lost. A ``Parameters`` entry
that names no parameter of the signature, or a parameter documented twice, is reported as well: it
documents a signature that does not exist.

Enumerations are checked through their methods only: the constructor of an ``enum.Enum`` subclass is the
enumeration's functional API, whose signature belongs to the standard library.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import inspect
import pkgutil
import types
import warnings
from collections.abc import Callable, Iterator

import pytest
from numpydoc.docscrape import NumpyDocString

import aeromanip

# Modules whose docstrings are still being rewritten; each is skipped with the reason "docstrings
# pending" and leaves this set once it passes.
PENDING: set[str] = set()

EXEMPT = {"self", "cls"}


def module_names() -> list[str]:
    """Names of every module of the package, ``__main__`` excepted (importing it runs the CLI).

    Returns
    -------
    list of str
        Dotted module names, sorted.
    """
    found = [m.name for m in pkgutil.walk_packages(aeromanip.__path__, "aeromanip.")]
    return sorted(name for name in found if not name.endswith("__main__"))


def signature_parameters(obj: Callable) -> list[str]:
    """Names of the parameters of ``obj``'s signature that need an entry.

    Parameters
    ----------
    obj : callable
        Function, method or class (a class's signature is its constructor's).

    Returns
    -------
    list of str
        Parameter names in signature order, without ``self``, ``cls``, ``*args`` and ``**kwargs``; empty
        where Python gives no signature.
    """
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    skip = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    return [p.name for p in sig.parameters.values() if p.name not in EXEMPT and p.kind not in skip]


def variadic_parameters(obj: Callable) -> list[str]:
    """Names of ``obj``'s ``*args`` and ``**kwargs`` parameters, which may be documented but need not be.

    Parameters
    ----------
    obj : callable
        Function, method or class.

    Returns
    -------
    list of str
        Their names without the stars; empty where Python gives no signature.
    """
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    keep = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    return [p.name for p in sig.parameters.values() if p.kind in keep]


def public_targets(module: types.ModuleType) -> Iterator[tuple[str, object]]:
    """The public names of ``module`` that carry a signature to document.

    Parameters
    ----------
    module : module
        Imported module; its ``__all__`` lists the public names.

    Yields
    ------
    qualname : str
        ``name`` or ``Class.method``.
    obj : object
        The function, class or method.
    """
    for name in getattr(module, "__all__", []):
        obj = getattr(module, name, None)
        if obj is None or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isclass(obj):
            if not issubclass(obj, enum.Enum):
                yield name, obj
            for attr, member in vars(obj).items():
                if attr.startswith("_") and attr != "__call__":
                    continue
                if isinstance(member, (staticmethod, classmethod)):
                    member = member.__func__
                if inspect.isfunction(member):
                    yield f"{name}.{attr}", member
        elif inspect.isfunction(obj):
            yield name, obj


def parse(obj: object) -> tuple[NumpyDocString | None, list[str]]:
    """Parse ``obj``'s docstring with numpydoc.

    Parameters
    ----------
    obj : object
        Anything with a docstring.

    Returns
    -------
    doc : NumpyDocString or None
        The parsed docstring; None where numpydoc raises.
    problems : list of str
        The parser's error or warnings, one line each.
    """
    text = inspect.getdoc(obj) or ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            doc = NumpyDocString(text)
        except Exception as exc:  # numpydoc raises ValueError and subclasses of it
            return None, [f"numpydoc cannot parse it: {str(exc).splitlines()[0]}"]
    return doc, [f"numpydoc warns: {str(w.message).splitlines()[0]}" for w in caught]


def entry_names(doc: NumpyDocString, sections: tuple[str, ...]) -> list[str]:
    """Names the entries of ``sections`` document, an entry naming several split at commas (see
    :func:`combined_entries`).

    Parameters
    ----------
    doc : NumpyDocString
        Parsed docstring.
    sections : tuple of str
        Section titles, e.g. ``("Parameters", "Other Parameters")``.

    Returns
    -------
    list of str
        Documented names in order, with repetitions.
    """
    names: list[str] = []
    for section in sections:
        for entry in doc[section]:
            names += [n.strip().lstrip("*") for n in entry.name.split(",") if n.strip()]
    return names


def combined_entries(doc: NumpyDocString, sections: tuple[str, ...]) -> list[str]:
    """The entries of ``sections`` that name several parameters at once (``"x1, x2"``).

    Parameters
    ----------
    doc : NumpyDocString
        Parsed docstring.
    sections : tuple of str
        Section titles.

    Returns
    -------
    list of str
        The entries' names as written.
    """
    return [entry.name for section in sections for entry in doc[section] if "," in entry.name]


def problems_of(qualname: str, obj: object) -> list[str]:
    """What ``obj``'s docstring lacks or states about a signature that does not exist.

    Parameters
    ----------
    qualname : str
        Name to report, ``name`` or ``Class.method``.
    obj : object
        The function, class or method.

    Returns
    -------
    list of str
        One line per problem; empty when the docstring documents the signature.
    """
    want = signature_parameters(obj)
    if not want:
        return []
    doc, problems = parse(obj)
    if doc is None:
        return [f"{qualname}: {p}" for p in problems]
    sections = ("Parameters", "Other Parameters")
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        sections += ("Attributes",)
    params = entry_names(doc, ("Parameters", "Other Parameters"))
    have = entry_names(doc, sections)
    missing = [p for p in want if p not in have]
    if missing:
        problems.append(f"undocumented parameters {missing}")
    combined = combined_entries(doc, sections)
    if combined:
        problems.append(f"documents several parameters in one entry {combined}")
    allowed = set(want) | set(variadic_parameters(obj))
    unknown = [p for p in params if p not in allowed]
    if unknown:
        problems.append(f"documents parameters the signature lacks {unknown}")
    twice = sorted({p for p in params if params.count(p) > 1})
    if twice:
        problems.append(f"documents parameters twice {twice}")
    return [f"{qualname}: {p}" for p in problems]


@pytest.mark.parametrize("module_name", module_names())
def test_public_names_document_every_parameter(module_name: str) -> None:
    """Each public name of the module documents each parameter of its signature, once, readably.

    A module in PENDING is skipped while it fails; once it passes, the test fails until it leaves PENDING.
    """
    module = importlib.import_module(module_name)
    problems = [line for qualname, obj in public_targets(module) for line in problems_of(qualname, obj)]
    if module_name in PENDING:
        if problems:
            pytest.skip("docstrings pending")
        pytest.fail(f"{module_name} documents every parameter now: remove it from PENDING")
    assert not problems, f"{module_name}:\n  " + "\n  ".join(problems)


def test_pending_lists_only_modules_of_the_package() -> None:
    """A name in PENDING that is not a module would skip nothing and hide a typo."""
    assert sorted(PENDING - set(module_names())) == []


def _documented(a: int, b: float, *args: int, **kwargs: float) -> None:
    """Probe with every parameter documented.

    Parameters
    ----------
    a : int
        First.
    b : float
        Second.
    *args : int
        Rest.
    **kwargs : float
        Options.
    """


def _undocumented(a: int, b: float) -> None:
    """Probe with ``b`` in prose only and a stale entry.

    Parameters
    ----------
    a, c : int
        First, and one that is gone.
    """


def _compact(x: int, y: int) -> None:
    """Probe in the compact style the parser reads as one entry.

    Parameters
    ----------
    x : int  y : int
    """


def test_the_check_catches_what_it_is_for() -> None:
    """The check passes a documented probe and names each problem of the faulty ones (exact lines)."""
    assert problems_of("ok", _documented) == []
    assert problems_of("bad", _undocumented) == [
        "bad: undocumented parameters ['b']",
        "bad: documents several parameters in one entry ['a, c']",
        "bad: documents parameters the signature lacks ['c']",
    ]
    assert problems_of("compact", _compact) == ["compact: undocumented parameters ['y']"]
