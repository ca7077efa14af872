"""The registry of named scenarios (``@SCENARIOS.add("name")``) and the built-in ones."""

from __future__ import annotations

from collections.abc import Callable, Iterator

from testbed.errors import ScenarioError
from testbed.scenarios.sections import (
    Actuation,
    Disturbance,
    ObstacleSpec,
    SensorNoise,
    Triple,
    Uncertainty,
)
from testbed.scenarios.spec import Scenario


class ScenarioRegistry:
    """Named scenario factories, added with ``@SCENARIOS.add("name")``."""

    def __init__(self) -> None:
        self._factories: dict[str, Callable[[], Scenario]] = {}

    def add(self, name: str) -> Callable[[Callable[[], Scenario]], Callable[[], Scenario]]:
        """Register a zero-argument factory under ``name``."""

        def decorator(factory: Callable[[], Scenario]) -> Callable[[], Scenario]:
            if name in self._factories:
                raise ScenarioError(f"scenario {name!r} is registered twice")
            self._factories[name] = factory
            return factory

        return decorator

    def names(self) -> list[str]:
        """Registered names, in registration order."""
        return list(self._factories)

    def get(self, name: str) -> Scenario:
        """The scenario called ``name``."""
        if name not in self._factories:
            raise ScenarioError(f"unknown scenario {name!r}; valid: {', '.join(self.names())}")
        return self._factories[name]()

    def __iter__(self) -> Iterator[Scenario]:
        return (self.get(n) for n in self.names())


SCENARIOS = ScenarioRegistry()

#: Sensor noise of the `paper` scenario: encoder-grade position noise, velocity from a filter.
_PAPER_NOISE = SensorNoise(q_std=2e-5, qdot_std=2e-3)
#: Obstacle-localization error of the `paper` scenario: 5 mm std per axis.
_PAPER_OBSTACLE = ObstacleSpec(belief_error_std_m=0.005)
#: Torque limits of the `saturation` scenario [N m]: equal to the disturbance amplitudes, so
#: disturbance plus tracking torque saturates at the peaks.
SATURATION_TORQUE_LIMITS: Triple = (5.0, 4.0, 3.0)


@SCENARIOS.add("nominal")
def _nominal() -> Scenario:
    return Scenario("nominal", "nominal plant, no disturbance, no noise, torque limits on")


@SCENARIOS.add("uncertain")
def _uncertain() -> Scenario:
    return Scenario(
        "uncertain",
        "link masses and inertias sampled within +-20 % from the seed",
        uncertainty=Uncertainty(mode="sampled", spread=0.2),
    )


@SCENARIOS.add("disturbance")
def _disturbance() -> Scenario:
    return Scenario(
        "disturbance",
        "nominal plant, Sec. V joint disturbance on 3 <= t <= 5 s",
        disturbance=Disturbance(enabled=True),
    )


@SCENARIOS.add("saturation")
def _saturation() -> Scenario:
    return Scenario(
        "saturation",
        "torque limits (5, 4, 3) N m, equal to the Sec. V disturbance amplitudes",
        disturbance=Disturbance(enabled=True),
        actuation=Actuation(torque_limits=SATURATION_TORQUE_LIMITS, saturate=True),
    )


@SCENARIOS.add("paper")
def _paper() -> Scenario:
    return Scenario(
        "paper",
        "all of Sec. V: +-20 % masses/inertias, disturbance, torque limits, noise, obstacle error",
        obstacle=_PAPER_OBSTACLE,
        uncertainty=Uncertainty(mode="sampled", spread=0.2),
        disturbance=Disturbance(enabled=True),
        noise=_PAPER_NOISE,
    )
