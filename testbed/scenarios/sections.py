"""The sections of a scenario: uncertainty, disturbance, actuation, sensor noise, obstacle, physics.

Each is a frozen, validating dataclass; :class:`testbed.scenarios.spec.Scenario` holds one of
each (plus the reference path) and builds them from plain data by field name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from testbed.arm.kinematics import OBSTACLE_RADIUS, SAFETY_DISTANCE
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import CirclePath
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ScenarioError

Triple = tuple[float, float, float]

#: Torque limits of the actuators [N m] (joint 1..3); chosen, the paper gives none (README).
DEFAULT_TORQUE_LIMITS: Triple = (60.0, 40.0, 20.0)


def _triple(value: Any, name: str) -> Triple:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{name} must be 3 finite numbers (one per joint), got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class Uncertainty:
    """Per-link scaling of the simulated plant's masses and rotational inertias.

    Parameters
    ----------
    mode : {"none", "sampled", "fixed"}
        ``sampled`` draws each factor uniformly in [1 - spread, 1 + spread] from the seed;
        ``fixed`` uses ``mass_scale`` / ``inertia_scale`` as given (for corners).
    spread : float
        Relative half-range for ``sampled`` (0.2 is the paper's +-20 %).
    mass_scale, inertia_scale : tuple of 3 float
        Factors for ``fixed`` mode, links 1..3.

    """

    mode: Literal["none", "sampled", "fixed"] = "none"
    spread: float = 0.2
    mass_scale: Triple = (1.0, 1.0, 1.0)
    inertia_scale: Triple = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if self.mode not in ("none", "sampled", "fixed"):
            raise ScenarioError(
                f"uncertainty.mode must be one of none, sampled, fixed; got {self.mode!r}"
            )
        if not 0.0 <= self.spread < 1.0:
            raise ScenarioError(f"uncertainty.spread must be in [0, 1), got {self.spread!r}")
        for name in ("mass_scale", "inertia_scale"):
            value = _triple(getattr(self, name), f"uncertainty.{name}")
            if min(value) <= 0:
                raise ScenarioError(f"uncertainty.{name} must be positive, got {value}")
            object.__setattr__(self, name, value)

    def realize(self, rng: np.random.Generator) -> tuple[Array, Array]:
        """Mass and inertia factors for links 1..3 (always consumes 6 draws from rng)."""
        draws = rng.uniform(1.0 - self.spread, 1.0 + self.spread, size=6)
        if self.mode == "sampled":
            return draws[:3], draws[3:]
        if self.mode == "fixed":
            return np.array(self.mass_scale), np.array(self.inertia_scale)
        return np.ones(3), np.ones(3)


@dataclass(frozen=True)
class Disturbance:
    """Joint torque disturbance tau_d,i = a_i sin(w_i t + phi_i) on start_s <= t <= end_s.

    The defaults are Sec. V: tau_d = [5 sin 2t, 4 cos 3t, 3 sin 4t] N m on 3 <= t <= 5 s.
    """

    enabled: bool = False
    amplitude: Triple = (5.0, 4.0, 3.0)
    frequency: Triple = (2.0, 3.0, 4.0)
    phase: Triple = (0.0, float(np.pi / 2), 0.0)
    start_s: float = 3.0
    end_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "phase"):
            object.__setattr__(self, name, _triple(getattr(self, name), f"disturbance.{name}"))
        if not self.end_s >= self.start_s >= 0:
            raise ScenarioError(
                f"disturbance needs 0 <= start_s <= end_s, got {self.start_s}, {self.end_s}"
            )

    def torque(self, t: Array) -> Array:
        """Disturbance torque at times t [N m], shape (N, 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        tau = np.asarray(self.amplitude) * np.sin(
            np.asarray(self.frequency) * t + np.asarray(self.phase)
        )
        active = (t >= self.start_s) & (t <= self.end_s) & self.enabled
        return np.where(active, tau, 0.0)


@dataclass(frozen=True)
class Actuation:
    """Actuator torque limits, the command level of the regime's designs, the servo stiffness.

    Parameters
    ----------
    torque_limits : tuple of 3 float
        Actuator torque limits [N m], joint 1..3.
    saturate : bool
        Whether the limits are enforced.
    level : {"velocity", "torque"}
        The level at which the regime's designs command the arm: ``velocity`` (the servos carry
        the command; CTC still drives the motors, reading note 9) or ``torque`` (the motor
        actuators carry every command; the servos are off).
    kv_scale : float
        Factor (> 0) on the velocity servos' gains kv = (1000, 500, 150) N m s/rad of
        ``assets/arm3/arm3.xml``; 0.03 is the soft-servo regime.

    """

    torque_limits: Triple = DEFAULT_TORQUE_LIMITS
    saturate: bool = True
    level: CommandLevel = "velocity"
    kv_scale: float = 1.0

    def __post_init__(self) -> None:
        limits = _triple(self.torque_limits, "actuation.torque_limits")
        if min(limits) <= 0:
            raise ScenarioError(f"actuation.torque_limits must be positive, got {limits}")
        object.__setattr__(self, "torque_limits", limits)
        if self.level not in ("velocity", "torque"):
            raise ScenarioError(
                f"actuation.level must be 'velocity' or 'torque', got {self.level!r}")
        scale = self.kv_scale
        if (isinstance(scale, bool) or not isinstance(scale, int | float)
                or not np.isfinite(scale) or scale <= 0):
            raise ScenarioError(f"actuation.kv_scale must be a finite number > 0, got {scale!r}")
        object.__setattr__(self, "kv_scale", float(scale))


@dataclass(frozen=True)
class Physics:
    """How finely MuJoCo integrates one control period.

    Parameters
    ----------
    substeps : int
        Physics steps per 1 ms control period (1 to 50): the timestep is
        ``CONTROL_PERIOD_S / substeps`` [s], integrator ``implicitfast`` (``assets/arm3``).
        The default 2 (0.5 ms) is the one the stored designs were identified at; the
        measured effect of 1 (1 ms) is in ``docs/benchmarks.md``.

    """

    substeps: int = 2

    def __post_init__(self) -> None:
        value: Any = self.substeps  # as read: a file may hold 2.0
        if isinstance(value, float) and value.is_integer():
            value = int(value)  # a TOML or JSON writer's 2.0
        if (isinstance(value, bool) or not isinstance(value, int | np.integer)
                or not 1 <= value <= 50):
            raise ScenarioError(
                f"physics.substeps must be a whole number in [1, 50] (physics steps per 1 ms "
                f"control period), got {value!r}")
        object.__setattr__(self, "substeps", int(value))

    @property
    def timestep_s(self) -> float:
        """The physics timestep [s]."""
        return CONTROL_PERIOD_S / self.substeps


@dataclass(frozen=True)
class SensorNoise:
    """White Gaussian noise on the measured joint positions [rad] and velocities [rad/s]."""

    q_std: float = 0.0
    qdot_std: float = 0.0

    def __post_init__(self) -> None:
        if self.q_std < 0 or self.qdot_std < 0:
            raise ScenarioError(
                f"sensor noise std must be >= 0, got q_std={self.q_std}, qdot_std={self.qdot_std}"
            )

    @property
    def std(self) -> Array:
        """Per-signal std of the measured state [q; qdot], shape (6,)."""
        return np.repeat([self.q_std, self.qdot_std], 3)

    def sample(self, rng: np.random.Generator, n: int) -> Array:
        """Noise on [q; qdot] for n control steps, shape (n, 6) [rad, rad/s].

        Row k depends only on the stream, not on n: drawing n + 1 rows extends n rows.
        """
        return rng.standard_normal((n, 6)) * self.std


@dataclass(frozen=True)
class ObstacleSpec:
    """Static obstacle placed relative to the reference circle, and the controller's belief.

    The true centre lies on the ray from the circle centre at ``angle``, at the distance that
    makes the reference enter the safety ring (h < 0) by ``intrusion_m``, unless ``position``
    places it explicitly (then ``angle`` and ``intrusion_m`` are not used).

    Parameters
    ----------
    angle : float
        Direction of the obstacle seen from the circle centre [rad].
    intrusion_m : float
        Depth by which the reference path enters the safety zone, min over the path of -h [m].
    radius, safety_distance : float
        R_o and d_s [m] (Table I).
    belief_error_std_m : float
        Std of the per-axis Gaussian error of the controller's believed centre [m].
    belief_offset_m : tuple of 2 float
        Fixed error added to the believed centre [m].
    position : tuple of 2 float, optional
        Explicit true centre (x, y) [m] in the arm's base frame; None places it by ``angle``
        and ``intrusion_m``.

    """

    angle: float = float(np.pi / 4)
    intrusion_m: float = 0.03
    radius: float = OBSTACLE_RADIUS
    safety_distance: float = SAFETY_DISTANCE
    belief_error_std_m: float = 0.0
    belief_offset_m: tuple[float, float] = (0.0, 0.0)
    position: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.safety_distance < 0 or self.belief_error_std_m < 0:
            raise ScenarioError(
                "obstacle needs radius > 0, safety_distance >= 0, belief_error_std_m >= 0; got "
                f"{self.radius}, {self.safety_distance}, {self.belief_error_std_m}"
            )
        offset = np.asarray(self.belief_offset_m, dtype=float)
        if offset.shape != (2,) or not np.all(np.isfinite(offset)):
            raise ScenarioError(f"obstacle.belief_offset_m must be 2 numbers, got {offset!r}")
        object.__setattr__(self, "belief_offset_m", (float(offset[0]), float(offset[1])))
        if self.position is not None:
            try:
                pos = np.asarray(self.position, dtype=float)
            except (TypeError, ValueError):
                pos = np.full(1, np.nan)
            if pos.shape != (2,) or not np.all(np.isfinite(pos)):
                raise ScenarioError(
                    f"obstacle.position must be 2 finite numbers [x, y] in m, got "
                    f"{self.position!r}"
                )
            object.__setattr__(self, "position", (float(pos[0]), float(pos[1])))

    def centre(self, path: CirclePath) -> tuple[float, float]:
        """True obstacle centre p_o [m] for the given path."""
        if self.position is not None:
            return self.position
        dist = path.radius + self.radius + self.safety_distance - self.intrusion_m
        return (
            path.centre[0] + dist * float(np.cos(self.angle)),
            path.centre[1] + dist * float(np.sin(self.angle)),
        )
