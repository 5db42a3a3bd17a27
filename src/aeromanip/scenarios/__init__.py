"""Scenarios: references as pure functions of time, disturbances, and the versioned registry."""

from aeromanip.scenarios.references import ScenarioReference, square_wave
from aeromanip.scenarios.registry import (
    UnknownScenario,
    get_scenario,
    load_scenario_file,
    scenario_dir,
    scenario_names,
)
from aeromanip.scenarios.spec import (
    AxisMotion,
    Disturbances,
    InitialState,
    JointSteps,
    ScenarioSpec,
    scenario_from_dict,
)

__all__ = [
    "ScenarioSpec",
    "AxisMotion",
    "JointSteps",
    "InitialState",
    "Disturbances",
    "scenario_from_dict",
    "ScenarioReference",
    "square_wave",
    "UnknownScenario",
    "get_scenario",
    "load_scenario_file",
    "scenario_names",
    "scenario_dir",
]
