"""A dm_control environment on the testbed's arm, for learning-based and dm_env users.

:func:`load` returns a :class:`dm_control.rl.control.Environment` whose physics is the
*perturbed* plant of one scenario realization (:func:`testbed.model.make_plant`) and whose task
is :class:`ArmTrackingTask`. One environment step is one 1 ms control period with the runner's
semantics (:mod:`testbed.runner`): the action and the disturbance torque are written, then
``mj_step2`` plus the remaining substeps run with them held, then ``mj_step1`` refreshes the
kinematics (dm_control's ``legacy_step``). The task exposes only what a controller may know:
measured (noisy) joint states, the reference and the barrier at the *believed* obstacle; the
plant's mass scaling and the true obstacle position never enter an observation.

Reward (per step, in [0, 1])::

    r = tolerance(||p_e(q) - p_ref||, bounds=(0, 5 mm), margin=50 mm, gaussian) * [h_true(q) >= 0]

with q the true joint angles and h_true the barrier at the true obstacle: full reward within
5 mm of the reference, 0.1 at 55 mm, and zero whenever the end-effector is inside the safety
ring R_o + d_s (the safety penalty).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np
from dm_control.mujoco import Physics
from dm_control.mujoco.wrapper import MjModel
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import rewards
from dm_env import specs

import testbed.offscreen  # noqa: F401, I001  (before MuJoCo is imported)
from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.model import ACTUATOR_GROUP, CONTROL_PERIOD_S, actuator_ids
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import (
    Array,
    CommandLevel,
)
from testbed.errors import ControllerError, ModelError, ScenarioError
from testbed.runner.plant import make_plant
from testbed.scenarios import SCENARIOS, Scenario

#: End-effector error that still earns the full tracking reward [m].
TRACKING_BOUND_M = 0.005
#: Distance beyond the bound at which the tracking reward falls to ``TRACKING_VALUE_AT_MARGIN``.
TRACKING_MARGIN_M = 0.05
TRACKING_VALUE_AT_MARGIN = 0.1
#: Name of the action spec per command level.
ACTION_NAMES: dict[str, str] = {"velocity": "velocity_command", "torque": "torque_command"}
_RESERVED_KWARGS = ("control_timestep", "n_sub_steps", "time_limit")


class ArmTrackingTask(base.Task):
    """Track the scenario's reference with servo velocity commands or joint torques.

    Parameters
    ----------
    scenario : Scenario
        The experiment (reference, obstacle, disturbance, noise, duration).
    level : {"velocity", "torque"}
        Actuator level the action drives: servo velocity commands [rad/s] or torques [N m].
    seed : int
        Realization seed; every episode replays this realization (same plant, same obstacle
        belief, same noise stream), so identical actions give identical episodes.
    n_steps : int
        Control steps per episode (the episode's last observation is at ``n_steps * dt``).

    """

    def __init__(self, scenario: Scenario, level: CommandLevel, seed: int, n_steps: int) -> None:
        super().__init__(random=seed)
        self.scenario = scenario
        self.level: CommandLevel = level
        self.seed = seed
        self.n_steps = n_steps
        self.dt = CONTROL_PERIOD_S
        self.reference = sample_trajectory(scenario.path, self.dt, scenario.duration_s)
        self._n_run = len(self.reference.t) - 1  # control steps of the full scenario
        self._tau_d = scenario.disturbance.torque(self.reference.t[: self._n_run])
        self._tau_d.setflags(write=False)
        self._true_barrier = Barrier(
            scenario.obstacle_centre, scenario.obstacle.radius, scenario.obstacle.safety_distance
        )
        self._acts: list[int] | None = None
        self._realize()

    def _realize(self) -> None:
        """Redraw the realization: believed obstacle and noise, drawn exactly as the runner."""
        realization = self.scenario.realize(self.seed)
        belief = realization.obstacle_belief
        self.barrier = Barrier(
            (float(belief[0]), float(belief[1])),
            self.scenario.obstacle.radius,
            self.scenario.obstacle.safety_distance,
        )
        rng, noise, n = realization.noise_rng, self.scenario.noise, self._n_run
        # The runner's draws (SensorNoise.sample) plus one row for the observation at the very
        # end (the runner never observes t = duration).
        samples = noise.sample(rng, n + 1)
        self._noise_q = samples[:, :3]
        self._noise_qd = samples[:, 3:]

    def step_index(self, physics: Physics) -> int:
        """Control step k of the current state, from the physics time t = k dt."""
        return int(round(physics.data.time / self.dt))

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """Bounded by the ctrlrange of the level's actuators [rad/s] or [N m].

        A level whose actuators are not ``ctrllimited`` (saturation off) gets infinite bounds.
        """
        model = physics.model.ptr
        ids = actuator_ids(model, self.level)
        limited = model.actuator_ctrllimited[ids].astype(bool)
        low = np.where(limited, model.actuator_ctrlrange[ids, 0], -np.inf)
        high = np.where(limited, model.actuator_ctrlrange[ids, 1], np.inf)
        return specs.BoundedArray(
            (3,), np.float64, low, high, name=ACTION_NAMES[self.level]
        )

    def initialize_episode(self, physics: Physics) -> None:
        """Put the arm on the reference start q_d(0), qdot_d(0) at t = 0."""
        self._realize()
        self._acts = actuator_ids(physics.model.ptr, self.level)
        physics.data.qpos[:] = self.reference.q[0]
        physics.data.qvel[:] = self.reference.qdot[0]
        physics.data.ctrl[:] = 0.0
        physics.data.qfrc_applied[:] = 0.0
        super().initialize_episode(physics)

    def before_step(self, action: Any, physics: Physics) -> None:
        """Write the command to the level's actuators and the disturbance to ``qfrc_applied``.

        Raises
        ------
        ControllerError
            If the action is not 3 finite real numbers (a complex, bool, string or object
            array is refused, never cast).

        """
        raw = np.asarray(getattr(action, "continuous_actions", action))
        if raw.dtype.kind not in "iuf":  # complex, bool, str, object: never cast silently
            raise ControllerError(f"{ACTION_NAMES[self.level]} must be 3 finite real numbers "
                                  f"(joint1..3), got {action!r} (dtype {raw.dtype})")
        action = raw.astype(np.float64)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ControllerError(
                f"{ACTION_NAMES[self.level]} must be 3 finite numbers (joint1..3), got {action!r}"
            )
        if self._acts is None:
            self._acts = actuator_ids(physics.model.ptr, self.level)
        k = min(self.step_index(physics), self._n_run - 1)
        physics.data.ctrl[self._acts] = action
        physics.data.qfrc_applied[:] = self._tau_d[k]

    def get_observation(self, physics: Physics) -> OrderedDict[str, Array]:
        """Measured state, reference and barrier at the current control step k.

        The environment infers its observation spec from this (so ``flat_observation``
        works): four float64 vectors named as below.

        Returns
        -------
        OrderedDict
            ``q`` (3,) [rad] and ``qdot`` (3,) [rad/s]: true state plus sensor noise;
            ``reference`` (9,): q_d [rad], qdot_d [rad/s], qddot_d [rad/s^2];
            ``barrier`` (4,): h [m] and dh/dq [m/rad] at the believed obstacle, from the
            measured q.

        """
        k = min(self.step_index(physics), self._n_run)
        q = physics.data.qpos[:3] + self._noise_q[k]
        qdot = physics.data.qvel[:3] + self._noise_qd[k]
        ref = self.reference
        return OrderedDict(
            q=q,
            qdot=qdot,
            reference=np.concatenate([ref.q[k], ref.qdot[k], ref.qddot[k]]),
            barrier=np.concatenate([[self.barrier.h(q)], self.barrier.gradient(q)]),
        )

    def get_reward(self, physics: Physics) -> float:
        """Tracking reward in [0, 1], zeroed inside the true safety ring (module docstring)."""
        k = min(self.step_index(physics), self._n_run)
        q = np.array(physics.data.qpos[:3])
        error = float(np.linalg.norm(forward_kinematics(q) - self.reference.p[k]))
        tracking = rewards.tolerance(
            error,
            bounds=(0.0, TRACKING_BOUND_M),
            margin=TRACKING_MARGIN_M,
            sigmoid="gaussian",
            value_at_margin=TRACKING_VALUE_AT_MARGIN,
        )
        return float(tracking) if float(self._true_barrier.h(q)) >= 0.0 else 0.0

    def get_termination(self, physics: Physics) -> float | None:
        """End the episode (discount 1, a time limit) after ``n_steps`` control steps."""
        return 1.0 if self.step_index(physics) >= self.n_steps else None


def _scenario(scenario: str | Scenario) -> Scenario:
    if isinstance(scenario, str):
        return SCENARIOS.get(scenario)
    if not isinstance(scenario, Scenario):
        raise ScenarioError(
            f"scenario must be a name ({', '.join(SCENARIOS.names())}) or a Scenario, "
            f"got {type(scenario).__name__}"
        )
    return scenario


def _episode_steps(scenario: Scenario, time_limit: float | None) -> int:
    """Control steps of an episode: a whole number of periods in (0, duration_s]."""
    duration = scenario.duration_s
    limit = duration if time_limit is None else float(time_limit)
    n_steps = int(round(limit / CONTROL_PERIOD_S))
    if not (np.isfinite(limit) and 1 <= n_steps and limit <= duration + 1e-12
            and abs(n_steps * CONTROL_PERIOD_S - limit) < 1e-9):
        raise ScenarioError(
            f"time_limit must be a whole number of {CONTROL_PERIOD_S} s steps in "
            f"(0, {duration}] s (the scenario's duration), got {time_limit!r}"
        )
    return n_steps


def load(
    scenario: str | Scenario = "nominal",
    controller_level: str = "velocity",
    seed: int = 0,
    *,
    time_limit: float | None = None,
    environment_kwargs: dict[str, Any] | None = None,
) -> control.Environment:
    """The arm-tracking environment for one scenario realization.

    Parameters
    ----------
    scenario : str or Scenario
        A registered scenario name (``testbed.scenarios.SCENARIOS``) or a scenario object.
    controller_level : {"velocity", "torque"}
        What the action drives: the velocity servos [rad/s] or the torque motors [N m].
    seed : int
        Realization seed (plant scaling, believed obstacle, sensor noise), as in the runner.
    time_limit : float, optional
        Episode length [s], a whole number of 1 ms steps in (0, duration_s]; default the
        scenario's duration.
    environment_kwargs : dict, optional
        Extra keyword arguments of :class:`dm_control.rl.control.Environment` (for example
        ``flat_observation``); the control period is fixed, so ``control_timestep``,
        ``n_sub_steps`` and ``time_limit`` are refused here.

    Raises
    ------
    ScenarioError
        Unknown scenario name, bad seed or bad time limit.
    ControllerError
        Unknown controller level.
    ModelError
        An ``environment_kwargs`` key that would change the control period.

    """
    scenario = _scenario(scenario)
    if controller_level not in ACTUATOR_GROUP:
        raise ControllerError(
            f"unknown controller_level {controller_level!r}; valid: {', '.join(ACTUATOR_GROUP)}"
        )
    level: CommandLevel = "velocity" if controller_level == "velocity" else "torque"
    n_steps = _episode_steps(scenario, time_limit)
    kwargs = dict(environment_kwargs or {})
    reserved = sorted(set(kwargs) & set(_RESERVED_KWARGS))
    if reserved:
        raise ModelError(
            f"environment_kwargs may not set {reserved}: one env step is the fixed "
            f"{CONTROL_PERIOD_S} s control period; use time_limit= for the episode length"
        )
    realization = scenario.realize(seed)  # validates the seed
    physics = Physics.from_model(MjModel(make_plant(scenario, realization, level)))
    task = ArmTrackingTask(scenario, level, int(seed), n_steps)
    return control.Environment(
        physics, task, time_limit=n_steps * CONTROL_PERIOD_S,
        control_timestep=CONTROL_PERIOD_S, **kwargs,
    )
