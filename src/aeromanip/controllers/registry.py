"""Registered controllers: a name maps to a factory ``factory(cfg) -> Cascade``.

Factories import their modules lazily, so listing names costs nothing and a controller's heavy set-up
(models, invariant sets) happens only when it is built.

A controller may need optional packages (``requires``): where one is not installed it stays registered but
*unavailable*, with the reason and a one-line install hint (:func:`unavailable_reason`); building it raises
:class:`ControllerUnavailable`, and the study skips it with a note.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING

from aeromanip.params import Config

if TYPE_CHECKING:
    from aeromanip.controllers.cascade import Cascade

__all__ = [
    "ControllerEntry",
    "UnknownController",
    "ControllerUnavailable",
    "register",
    "unavailable_reason",
    "make_controller",
    "controller_names",
    "entries",
]

ControllerFactory = Callable[[Config], "Cascade"]


class UnknownController(KeyError):
    """No controller of that name is registered."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ControllerUnavailable(UnknownController):
    """The controller is registered but an optional package it needs is not installed."""


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller: its name, factory and a one-line description.

    Attributes
    ----------
    name : str
        The name the controller is built by (``aeromanip run --controller NAME``).
    factory : callable
        ``factory(cfg) -> Cascade``: builds the controller for a :class:`~aeromanip.params.Config`.
    description : str
        One line saying what the controller is.
    requires : tuple of str
        Importable module names it needs beyond the core dependencies; empty: none.
    install : str
        The one-line command that installs them; empty: no hint.
    pins : tuple of (str, str)
        (distribution, version) pairs that must be installed at exactly that version (a known-bad
        combination otherwise computes wrong numbers silently); empty: none.
    """

    name: str
    factory: ControllerFactory
    description: str
    requires: tuple[str, ...] = ()
    install: str = ""
    pins: tuple[tuple[str, str], ...] = ()

    def unavailable(self) -> str | None:
        """Why the controller cannot be built here, or None when it can.

        Returns
        -------
        str or None
            The missing modules, else the pinned versions that are not installed, with the install hint;
            None when every required module is importable and every pin matches.
        """
        hint = f"; install with: {self.install}" if self.install else ""
        missing = [m for m in self.requires if importlib.util.find_spec(m) is None]
        if missing:
            return f"needs {', '.join(missing)} (not installed){hint}"
        wrong = []
        for dist, version in self.pins:
            try:
                have = metadata.version(dist)
            except metadata.PackageNotFoundError:
                have = "none"
            if have != version:
                wrong.append(f"{dist} {version} (installed: {have})")
        if wrong:
            return f"needs {', '.join(wrong)}{hint}"
        return None


_REGISTRY: dict[str, ControllerEntry] = {}


def register(
    name: str,
    factory: ControllerFactory,
    description: str,
    *,
    replace: bool = False,
    requires: tuple[str, ...] = (),
    install: str = "",
    pins: tuple[tuple[str, str], ...] = (),
) -> None:
    """Register ``factory`` under ``name``.

    Parameters
    ----------
    name : str
        The controller's name.
    factory : callable
        ``factory(cfg) -> Cascade``, called by :func:`make_controller`.
    description : str
        One line saying what the controller is.
    replace : bool, default False
        Overwrite an existing entry of that name.
    requires : tuple of str, default ()
        Optional modules it needs beyond the core dependencies.
    install : str, default ""
        The command that installs them.
    pins : tuple of (str, str), default ()
        (distribution, version) pairs that must be installed at exactly that version.

    Raises
    ------
    ValueError
        ``name`` is already registered and ``replace`` is False.
    """
    if name in _REGISTRY and not replace:
        raise ValueError(f"controller {name!r} is already registered")
    _REGISTRY[name] = ControllerEntry(
        name=name,
        factory=factory,
        description=description,
        requires=tuple(requires),
        install=install,
        pins=tuple(pins),
    )


def unavailable_reason(name: str) -> str | None:
    """Why the registered controller ``name`` cannot be built here, or None when it can.

    Parameters
    ----------
    name : str
        A registered controller's name.

    Returns
    -------
    str or None
        The reason with its install hint (:meth:`ControllerEntry.unavailable`); None when it can be built.

    Raises
    ------
    UnknownController
        ``name`` is not registered (the message lists the registered names).
    """
    if name not in _REGISTRY:
        raise UnknownController(f"unknown controller {name!r}; registered: {', '.join(controller_names())}")
    return _REGISTRY[name].unavailable()


def controller_names() -> list[str]:
    """Registered names.

    Returns
    -------
    list of str
        The names, sorted.
    """
    return sorted(_REGISTRY)


def entries() -> list[ControllerEntry]:
    """Registered controllers.

    Returns
    -------
    list of ControllerEntry
        The entries, sorted by name.
    """
    return [_REGISTRY[k] for k in controller_names()]


def make_controller(name: str, cfg: Config) -> Cascade:
    """Build the controller ``name`` for ``cfg``.

    Parameters
    ----------
    name : str
        A registered controller's name.
    cfg : Config
        The configuration the controller is built for.

    Returns
    -------
    Cascade
        The controller, ready to run.

    Raises
    ------
    UnknownController
        ``name`` is not registered (the message lists the registered names).
    ControllerUnavailable
        An optional package it needs is missing or a pinned version is not installed (the message says
        how to install it).
    ConfigError
        The configuration does not suit the controller.
    """
    reason = unavailable_reason(name)
    if reason is not None:
        raise ControllerUnavailable(f"controller {name!r} is unavailable: {reason}")
    return _REGISTRY[name].factory(cfg)


# ------------------------------------------------------------------------------------------------
# Baselines
# ------------------------------------------------------------------------------------------------
def _geometric(cfg: Config) -> Cascade:
    from aeromanip.controllers.baselines.geometric import make_geometric

    return make_geometric(cfg)


register(
    "geometric",
    _geometric,
    "LMPC + attitude reference, Lee SO(3) attitude with RNE reaction feedforward, computed-torque PD arm",
)


# ------------------------------------------------------------------------------------------------
# The paper's controller, its ablations and the ERTF baseline
# ------------------------------------------------------------------------------------------------
def _lpv_mpc(cfg: Config) -> Cascade:
    from aeromanip.controllers.lpv_mpc import make_lpv_mpc

    return make_lpv_mpc(cfg, name="lpv-mpc")


def _lpv_mpc_notube(cfg: Config) -> Cascade:
    from aeromanip.controllers.lpv_mpc import make_lpv_mpc

    return make_lpv_mpc(cfg, tube=False, name="lpv-mpc-notube")


def _lpv_mpc_exact(cfg: Config) -> Cascade:
    from aeromanip.controllers.lpv_mpc import make_lpv_mpc

    return make_lpv_mpc(cfg, coupling="exact", name="lpv-mpc-exact")


def _lpv_mpc_nolag(cfg: Config) -> Cascade:
    from aeromanip.controllers.lpv_mpc import make_lpv_mpc

    return make_lpv_mpc(cfg, actuator_lag=False, name="lpv-mpc-nolag")


def _lpv_mpc_noterminal(cfg: Config) -> Cascade:
    from aeromanip.controllers.lpv_mpc import make_lpv_mpc

    return make_lpv_mpc(cfg, terminal=False, name="lpv-mpc-noterminal")


def _ertf_variant(name: str, **choices: object) -> ControllerFactory:
    def factory(cfg: Config) -> Cascade:
        from aeromanip.controllers.baselines.ertf import make_ertf

        return make_ertf(cfg, name=name, **choices)

    return factory


register(
    "lpv-mpc",
    _lpv_mpc,
    "Algorithm 1: LMPC + tube LPV-MPC attitude (with the rotor lag) and arm, paper coupling (the paper)",
)
register(
    "lpv-mpc-notube", _lpv_mpc_notube, "ablation: lpv-mpc without tightening by the tubes (terminal set kept)"
)
register("lpv-mpc-noterminal", _lpv_mpc_noterminal, "ablation: lpv-mpc without the terminal constraint")
register("lpv-mpc-exact", _lpv_mpc_exact, "ablation: lpv-mpc on the exact floating-base coupling")
register("lpv-mpc-nolag", _lpv_mpc_nolag, "ablation: lpv-mpc whose attitude model has no rotor lag")
register(
    "ertf",
    _ertf_variant("ertf"),
    "baseline: the RNE reaction estimate held as a disturbance, rigid-UAV and fixed-base MPCs",
)
register(
    "ertf-fd", _ertf_variant("ertf-fd", accelerations="measured"), "ablation: ertf, backward-difference ω̇, q̈"
)
register("ertf-qs", _ertf_variant("ertf-qs", accelerations="quasi-static"), "ablation: ertf, ω̇ = q̈ = 0")
register(
    "ertf-terminal",
    _ertf_variant("ertf-terminal", terminal=True),
    "ablation: ertf with the terminal constraint",
)
register(
    "ertf-noterminal",
    _ertf_variant("ertf-noterminal", terminal=False),
    "ablation: ertf without the terminal constraint",
)


# ------------------------------------------------------------------------------------------------
# The whole-body NMPC peer (optional: the nmpc extra)
# ------------------------------------------------------------------------------------------------
_NMPC_REQUIRES = ("crocoddyl", "pinocchio")
_NMPC_INSTALL = "pip install -e '.[nmpc]'"
# crocoddyl 3.2.1 with pin / libpinocchio 4.1.0 returns uninitialised memory from its dynamics.
_NMPC_PINS = (("crocoddyl", "3.2.1"), ("pin", "4.0.0"), ("libpinocchio", "4.0.0"))


def _nmpc(cfg: Config) -> Cascade:
    from aeromanip.controllers.nmpc import make_nmpc

    return make_nmpc(cfg, name="nmpc")


def _nmpc_converged(cfg: Config) -> Cascade:
    from aeromanip.controllers.nmpc import make_nmpc

    return make_nmpc(cfg, converged=True, name="nmpc-converged")


register(
    "nmpc",
    _nmpc,
    "peer: whole-body NMPC on the full coupled model (Crocoddyl Box-FDDP, rotor thrusts, fixed iterations)",
    requires=_NMPC_REQUIRES,
    install=_NMPC_INSTALL,
    pins=_NMPC_PINS,
)
register(
    "nmpc-converged",
    _nmpc_converged,
    "peer: nmpc iterated to tolerance at every step (its accuracy ceiling)",
    requires=_NMPC_REQUIRES,
    install=_NMPC_INSTALL,
    pins=_NMPC_PINS,
)
