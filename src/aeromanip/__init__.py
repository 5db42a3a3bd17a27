"""aeromanip: decoupled modelling and tube-based LPV-MPC of aerial manipulators."""

from aeromanip.config import load_config
from aeromanip.params import Config, ConfigError, UAMParams
from aeromanip.types import Accelerations, Inputs, State, StateLayout

__version__ = "0.1.0"


def __getattr__(name: str):  # lazy: the symbolic model pulls in sympy
    if name == "UAMModel":
        from aeromanip.modelling import UAMModel

        return UAMModel
    raise AttributeError(name)


__all__ = [
    "load_config",
    "Config",
    "ConfigError",
    "UAMParams",
    "State",
    "Inputs",
    "Accelerations",
    "StateLayout",
    "UAMModel",
]
