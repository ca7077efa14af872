"""Physics validation testbed for robust, safety-critical control of a planar 3-link arm."""

from testbed.errors import (
    ControllerError,
    ModelError,
    ScenarioError,
    TestbedError,
)

__all__ = [
    "ControllerError",
    "ModelError",
    "ScenarioError",
    "TestbedError",
]
