"""Scenario specification: one experiment as frozen data, and what a seed makes of it.

Everything a scenario can vary lives here and in :mod:`testbed.scenarios.sections`: the
plant's mass/inertia scaling, the joint disturbance of Sec. V, torque limits, sensor noise, the
controller's belief about the obstacle position, the reference path and the duration.
Stochastic fields are drawn by :meth:`Scenario.realize` from a seed, so one (scenario, seed)
pair gives one plant, bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import CirclePath
from testbed.arm.types import Array
from testbed.errors import ScenarioError
from testbed.scenarios.sections import (
    Actuation,
    Disturbance,
    ObstacleSpec,
    Physics,
    SensorNoise,
    Uncertainty,
)


@dataclass(frozen=True)
class Realization:
    """What one seed makes of a scenario: the concrete plant and the controller's belief."""

    seed: int
    mass_scale: Array
    inertia_scale: Array
    obstacle_true: Array
    obstacle_belief: Array
    noise_rng: np.random.Generator


@dataclass(frozen=True)
class Scenario:
    """One experiment: plant, disturbance, limits, noise, obstacle, reference and timing.

    Parameters
    ----------
    name : str
        Registry name.
    description : str
        One line for ``list``.
    duration_s : float
        Simulated time [s].
    settle_window_s : tuple of 2 float
        Window [s] in which the settling time after the disturbance is measured: it starts when
        the disturbance ends and closes before the reference nears the obstacle again.
    settle_band_m : float
        Settling band on the end-effector error [m].

    """

    name: str
    description: str = ""
    path: CirclePath = field(default_factory=CirclePath)
    obstacle: ObstacleSpec = field(default_factory=ObstacleSpec)
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    disturbance: Disturbance = field(default_factory=Disturbance)
    actuation: Actuation = field(default_factory=Actuation)
    noise: SensorNoise = field(default_factory=SensorNoise)
    physics: Physics = field(default_factory=Physics)
    duration_s: float = 7.0
    settle_window_s: tuple[float, float] = (5.0, 7.0)
    settle_band_m: float = 0.003

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ScenarioError(f"scenario name must be a non-empty string, got {self.name!r}")
        duration = self.duration_s
        if (isinstance(duration, bool) or not isinstance(duration, int | float)
                or not CONTROL_PERIOD_S <= duration <= 600):
            raise ScenarioError(f"duration_s must be a number in [{CONTROL_PERIOD_S}, 600] s (at "
                                f"least one control period), got {duration!r}")
        lo, hi = (float(v) for v in self.settle_window_s)
        if not 0 <= lo < hi <= self.duration_s:
            raise ScenarioError(
                f"settle_window_s must satisfy 0 <= start < end <= duration_s "
                f"({self.duration_s}), got {self.settle_window_s!r}"
            )
        object.__setattr__(self, "settle_window_s", (lo, hi))
        if self.settle_band_m <= 0:
            raise ScenarioError(f"settle_band_m must be > 0, got {self.settle_band_m!r}")

    @property
    def obstacle_centre(self) -> tuple[float, float]:
        """True obstacle centre [m]."""
        return self.obstacle.centre(self.path)

    def realize(self, seed: int) -> Realization:
        """Draw the seeded quantities: plant scaling, believed obstacle, noise stream."""
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ScenarioError(f"seed must be a non-negative integer, got {seed!r}")
        plant_ss, obstacle_ss, noise_ss = np.random.SeedSequence(int(seed)).spawn(3)
        mass, inertia = self.uncertainty.realize(np.random.default_rng(plant_ss))
        true_centre = np.array(self.obstacle_centre)
        error = _standard_belief_draw(obstacle_ss)
        belief = true_centre + self.obstacle.belief_error_std_m * error
        belief = belief + np.array(self.obstacle.belief_offset_m)
        return Realization(
            seed=int(seed),
            mass_scale=mass,
            inertia_scale=inertia,
            obstacle_true=true_centre,
            obstacle_belief=belief,
            noise_rng=np.random.default_rng(noise_ss),
        )

    @staticmethod
    def belief_draw(seed: int) -> Array:
        """The standard normal draw z (2,) of seed ``seed``'s belief error.

        :meth:`realize` puts the believed centre at true + ``belief_error_std_m`` z +
        ``belief_offset_m``; the rare-event estimator (:mod:`testbed.study.frontier.rare`)
        reweights runs by z.
        """
        return _standard_belief_draw(np.random.SeedSequence(int(seed)).spawn(3)[1])

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON-ready)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """Build a scenario from plain data, rejecting unknown or malformed fields."""
        return _build(cls, data, "scenario")


def _standard_belief_draw(stream: np.random.SeedSequence) -> Array:
    """The standard normal draw z ~ N(0, I_2) from a realization's obstacle stream."""
    return np.random.default_rng(stream).normal(0.0, 1.0, size=2)


_NESTED: dict[str, type] = {
    "path": CirclePath,
    "obstacle": ObstacleSpec,
    "uncertainty": Uncertainty,
    "disturbance": Disturbance,
    "actuation": Actuation,
    "noise": SensorNoise,
    "physics": Physics,
}


def _build(cls: type, data: Mapping[str, Any], where: str) -> Any:
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where} must be a JSON object, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ScenarioError(
            f"unknown field(s) {unknown} in {where}; valid fields: {sorted(names)}"
        )
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if where == "scenario" and key in _NESTED:
            value = _build(_NESTED[key], value, f"{where}.{key}")
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ScenarioError:
        raise
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"malformed {where}: {exc}") from exc
