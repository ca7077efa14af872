"""Scenarios: the spec, the registry of named ones and the one resolver (names, files, --set)."""

from testbed.scenarios.registry import SCENARIOS, ScenarioRegistry
from testbed.scenarios.resolve import load_scenario_file, resolve_scenario
from testbed.scenarios.sections import (
    Actuation,
    Disturbance,
    ObstacleSpec,
    Physics,
    SensorNoise,
    Uncertainty,
)
from testbed.scenarios.spec import Realization, Scenario

__all__ = [
    "SCENARIOS",
    "Actuation",
    "Disturbance",
    "ObstacleSpec",
    "Physics",
    "Realization",
    "Scenario",
    "ScenarioRegistry",
    "SensorNoise",
    "Uncertainty",
    "load_scenario_file",
    "resolve_scenario",
]
