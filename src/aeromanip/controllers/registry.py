"""Registered controllers: a name maps to a factory ``factory(cfg) -> Cascade``.

Factories import their modules lazily, so listing names costs nothing and a controller's heavy set-up
(models, invariant sets) happens only when it is built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from aeromanip.params import Config

if TYPE_CHECKING:
    from aeromanip.controllers.cascade import Cascade

__all__ = [
    "ControllerEntry",
    "UnknownController",
    "register",
    "make_controller",
    "controller_names",
    "entries",
]

ControllerFactory = Callable[[Config], "Cascade"]


class UnknownController(KeyError):
    """No controller of that name is registered."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller: its name, factory and a one-line description."""

    name: str
    factory: ControllerFactory
    description: str


_REGISTRY: dict[str, ControllerEntry] = {}


def register(name: str, factory: ControllerFactory, description: str, *, replace: bool = False) -> None:
    """Register ``factory`` under ``name`` (``replace=True`` to overwrite an existing entry)."""
    if name in _REGISTRY and not replace:
        raise ValueError(f"controller {name!r} is already registered")
    _REGISTRY[name] = ControllerEntry(name=name, factory=factory, description=description)


def controller_names() -> list[str]:
    """Registered names, sorted."""
    return sorted(_REGISTRY)


def entries() -> list[ControllerEntry]:
    """Registered controllers, sorted by name."""
    return [_REGISTRY[k] for k in controller_names()]


def make_controller(name: str, cfg: Config) -> Cascade:
    """Build the controller ``name`` for ``cfg``.

    Raises
    ------
    UnknownController : ``name`` is not registered (the message lists the registered names).
    ConfigError : the configuration does not suit the controller.
    """
    if name not in _REGISTRY:
        raise UnknownController(f"unknown controller {name!r}; registered: {', '.join(controller_names())}")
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
