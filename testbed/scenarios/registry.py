"""The registry of named scenarios (``@SCENARIOS.add("name")``) and the built-in ones."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

from testbed.arm.types import CommandLevel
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

#: The group of the paper-regime scenarios (iterated by ``for s in SCENARIOS``).
STUDY_GROUP = "study"
#: The group of the other regimes' scenarios and the obstacle-free twins (docs/regimes.md).
REGIME_GROUP = "regimes"


class ScenarioRegistry:
    """Named scenario factories, added with ``@SCENARIOS.add("name")``."""

    def __init__(self) -> None:
        self._factories: dict[str, Callable[[], Scenario]] = {}
        self._groups: dict[str, str] = {}

    def add(self, name: str, group: str = STUDY_GROUP
            ) -> Callable[[Callable[[], Scenario]], Callable[[], Scenario]]:
        """Register a zero-argument factory under ``name`` in ``group``.

        ``group`` is :data:`STUDY_GROUP` (the paper-regime scenarios that ``reproduce`` runs every
        controller on) or :data:`REGIME_GROUP` (the other regimes and the obstacle-free twins,
        resolved by name but not iterated).
        """

        def decorator(factory: Callable[[], Scenario]) -> Callable[[], Scenario]:
            if name in self._factories:
                raise ScenarioError(f"scenario {name!r} is registered twice")
            self._factories[name] = factory
            self._groups[name] = group
            return factory

        return decorator

    def names(self, group: str | None = STUDY_GROUP) -> list[str]:
        """Registered names of ``group`` (None: every group), in registration order."""
        return [n for n in self._factories if group is None or self._groups[n] == group]

    def get(self, name: str) -> Scenario:
        """The scenario called ``name`` (of any group)."""
        if name not in self._factories:
            raise ScenarioError(f"unknown scenario {name!r}; valid: "
                                f"{', '.join(self.names(None))}")
        return self._factories[name]()

    def __iter__(self) -> Iterator[Scenario]:
        """The scenarios of :data:`STUDY_GROUP` (what ``reproduce`` runs)."""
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


#: kv scale of the soft-servo regime (slowest servo mode 9.6 rad/s instead of 319 rad/s).
SOFT_KV_SCALE = 0.03
#: Lap time of the fast regime [s] (the paper's is 6 s): the inertial torque peak rises ~5x.
FAST_PERIOD_S = 2.0
#: Intrusion of the obstacle-free twins [m]: the safety ring 1 m beyond the path, out of reach.
FREE_INTRUSION_M = -1.0


def _regime(base: Scenario, name: str, description: str, *, free: bool = False,
            level: CommandLevel | None = None, kv_scale: float | None = None,
            period_s: float | None = None) -> Scenario:
    """``base`` with the regime's actuation and path, obstacle-free if ``free``."""
    actuation = dataclasses.replace(
        base.actuation, level=level or base.actuation.level,
        kv_scale=base.actuation.kv_scale if kv_scale is None else kv_scale)
    path = base.path if period_s is None else dataclasses.replace(base.path, period_s=period_s)
    obstacle = (dataclasses.replace(base.obstacle, intrusion_m=FREE_INTRUSION_M) if free
                else base.obstacle)
    return dataclasses.replace(base, name=name, description=description, actuation=actuation,
                               path=path, obstacle=obstacle)


def _regime_factory(name: str, description: str, free: bool,
                    settings: dict[str, Any]) -> Callable[[], Scenario]:
    def factory() -> Scenario:
        return _regime(_paper(), name, description, free=free, **settings)

    return factory


#: The regimes' settings on top of ``paper`` and what they mean (docs/regimes.md).
REGIME_VARIANTS: dict[str, tuple[dict[str, Any], str]] = {
    "paper": ({}, "the paper's regime"),
    "paper_soft": ({"kv_scale": SOFT_KV_SCALE}, f"servo gains kv x {SOFT_KV_SCALE}"),
    "paper_fast": ({"period_s": FAST_PERIOD_S}, f"a {FAST_PERIOD_S:g} s lap"),
    "paper_torque": ({"level": "torque"}, "torque level: the motors carry every command"),
}

for _name, (_settings, _what) in REGIME_VARIANTS.items():
    for _free in (False, True):
        if _name != "paper" or _free:  # paper itself is registered above
            _full = f"{_name}_free" if _free else _name
            SCENARIOS.add(_full, REGIME_GROUP)(_regime_factory(
                _full, f"paper, {_what}" + (", obstacle out of reach" if _free else ""),
                _free, _settings))
