"""A Gymnasium environment on the runner's own closed loop: ``dsamu/Arm3Obstacle-v0``.

``import testbed.envs.gymnasium`` registers it (Gymnasium 1.x has no plugin entry points); the id
with its module, ``gymnasium.make("testbed.envs.gymnasium:dsamu/Arm3Obstacle-v0", ...)``, imports it
on the way. ``gymnasium.make("dsamu/Arm3Obstacle-v0", scenario="paper", level="velocity")``
gives :class:`Arm3ObstacleEnv`. One step is one 1 ms control period of
:class:`testbed.runner.loop.Lockstep` itself, through its public steps (``begin``; per period
``advance`` with the action as the command, then ``observe``), the same ones ``Lockstep.run``
takes, so a rollout with a controller's actions is :func:`testbed.runner.simulate` bit for bit
under the same seed (tests/envs/test_gym_env.py).

Seeds: ``reset(seed=s)`` plays realization ``s`` of the scenario (plant masses and inertias,
believed obstacle, sensor-noise stream), exactly as ``simulate(scenario, controller, s)``;
``reset()`` without a seed draws the next realization seed from the env's ``np_random``.

Observation (a ``Dict`` of float64 vectors, what a controller may know, as in
:mod:`testbed.envs.dm_control`): ``q`` (3,) [rad] and ``qdot`` (3,) [rad/s], the measured joint
state (true state plus the scenario's sensor noise); ``reference`` (9,): q_d [rad], qdot_d [rad/s],
qddot_d [rad/s^2] of the current step; ``barrier`` (4,): h [m] and dh/dq [m/rad] at the
*believed* obstacle, from the measured q. The plant's perturbation and the true obstacle stay
hidden.

Action (``Box`` (3,), float64): joint velocity commands [rad/s] within the servos' ctrlrange
(``level="velocity"``), or joint torques [N m] within the torque limits (``"torque"``); it is
applied as given (MuJoCo clamps a limited actuator to its range, as in the runner).

Reward of the step to state k+1, with e = ||p_e(q) - p_ref|| [m] the true tracking error and h
the barrier at the *true* obstacle [m]::

    r = -min(e / 0.01 m, 10) - 1.0 * max(0, 1 - h / 0.02 m)^2

(:data:`TRACKING_SCALE_M`, :data:`TRACKING_CAP`, :data:`BARRIER_WEIGHT`,
:data:`BARRIER_MARGIN_M`) while h >= 0, so a step costs at most 11; a *violation*, h < 0 at
the true obstacle (the safety vocabulary of :mod:`testbed.runner.safety`, the metrics' own),
terminates the episode with r = -11 * (steps left, this one included), the worst cost of the
rest of the episode, so ending it early never pays. A run
the loop stops (runaway, non-finite state, MuJoCo warning, tracking error > 0.3 m) terminates
the same way, with the reason in ``info["failure"]``. The episode is truncated at the
scenario's duration. Every step's ``info`` holds ``h_m``, ``clearance_m``, ``violation``
(h < 0) and ``collision`` (clearance < 0) of the new state; the last step's
``info["metrics"]`` holds the runner's metrics of the episode's applied steps
(``testbed.runner.metrics``; the controller time is 0; ``label`` "gymnasium", no knob), and
of a terminated episode also the state it ended in, so its ``safety_violation``,
``collision`` and ``min_h_m`` agree with the termination.

``render_mode="rgb_array"``: :meth:`Arm3ObstacleEnv.render` returns an (H, W, 3) uint8 frame
of the current state from :class:`testbed.media.render.VideoRecorder` (EGL, offscreen:
:mod:`testbed.offscreen`).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

import testbed.offscreen  # noqa: F401, I001  (before MuJoCo is imported)
from controllers.base import ControllerContext
from controllers.batched import BatchPolicy
from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.model import ACTUATOR_GROUP, CONTROL_PERIOD_S, actuator_ids
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError, ScenarioError
from testbed.media.render import VideoRecorder
from testbed.runner.log import RunResult
from testbed.runner.loop import Lockstep
from testbed.runner.plant import SinglePlant
from testbed.runner.safety import COLLISION, VIOLATION, collided, violated, with_final_state
from testbed.scenarios import Scenario
from testbed.scenarios.resolve import resolve_scenario

ENV_ID = "dsamu/Arm3Obstacle-v0"
#: Tracking error that costs 1 per step [m], and the most a step's tracking term costs.
TRACKING_SCALE_M, TRACKING_CAP = 0.01, 10.0
#: Distance to the true safety ring within which the barrier term grows [m], and its weight.
BARRIER_MARGIN_M, BARRIER_WEIGHT = 0.02, 1.0
#: The largest cost of one step before a violation (h < 0).
WORST_STEP_COST = TRACKING_CAP + BARRIER_WEIGHT


class ActionPolicy(BatchPolicy):
    """The policy slot of the loop when the actions come from outside: it keeps the contexts."""

    name = "gymnasium"

    def __init__(self, level: CommandLevel) -> None:
        self.command_level = level
        self.contexts: list[ControllerContext] = []

    def reset(self, contexts: Any) -> None:  # noqa: D102
        super().reset(contexts)
        self.contexts = list(contexts)

    def step(self, k: int, meas: Array) -> Array:  # noqa: D102
        raise ControllerError("an ActionPolicy's commands are the env's actions "
                              "(Lockstep.advance), the loop never asks it")


class Arm3ObstacleEnv(gymnasium.Env[dict[str, Any], Array]):
    """Track the scenario's circle past the obstacle (module docstring: spaces, reward).

    Parameters
    ----------
    scenario : str or Scenario
        A registered name, a ``.json``/``.toml`` scenario file, or a Scenario (default
        ``"paper"``).
    level : {"velocity", "torque"}, optional
        What the action drives: the velocity servos [rad/s] or the torque motors [N m];
        default the scenario's ``actuation.level``.
    render_mode : {"rgb_array"}, optional
        Offscreen frames from :meth:`render`.
    render_size : tuple of 2 int
        (width, height) of a frame [px].

    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / CONTROL_PERIOD_S)}

    def __init__(self, scenario: str | Scenario = "paper", level: str | None = None,
                 render_mode: str | None = None,
                 render_size: tuple[int, int] = (640, 480)) -> None:
        if isinstance(scenario, str):
            scenario = resolve_scenario(scenario)
        elif not isinstance(scenario, Scenario):
            raise ScenarioError(f"scenario must be a name, a file or a Scenario, got "
                                f"{type(scenario).__name__}")
        level = scenario.actuation.level if level is None else level
        if level not in ACTUATOR_GROUP:
            raise ControllerError(f"unknown level {level!r}; valid: {', '.join(ACTUATOR_GROUP)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ControllerError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.scenario, self.render_mode, self.render_size = scenario, render_mode, render_size
        self.level: CommandLevel = "velocity" if level == "velocity" else "torque"
        self.traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
        self.barrier_true = Barrier(scenario.obstacle_centre, scenario.obstacle.radius,
                                    scenario.obstacle.safety_distance)
        self._start(0)
        low, high = self._action_bounds()
        self.action_space = spaces.Box(low, high, shape=(3,), dtype=np.float64)
        box = lambda n: spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)  # noqa: E731
        self.observation_space = spaces.Dict(
            {"q": box(3), "qdot": box(3), "reference": box(9), "barrier": box(4)})
        self._recorder: VideoRecorder | None = None

    def _start(self, seed: int) -> Array:
        """A fresh loop on realization ``seed``; the measured state of step 0, (6,)."""
        self.seed_used, self._over = seed, False
        self.policy = ActionPolicy(self.level)
        self.loop = Lockstep(self.scenario, self.policy, [self.scenario.realize(seed)],
                             self.traj, nthread=1)
        with np.errstate(all="ignore"):  # as Lockstep.run: divergence is detected, not warned
            self.loop.begin()
            return np.array(self.loop.observe()[0])

    def _final_measurement(self) -> Array:
        """The measured state after the last step (row n of the noise stream), (6,)."""
        data, loop = self.loop.batch.data, self.loop
        state = np.concatenate([data.qpos[:3], data.qvel[:3]])
        if not loop.noisy:
            return state
        return state + self.scenario.noise.sample(loop.realizations[0].noise_rng, 1)[0]

    def result(self) -> RunResult:
        """The episode's result over the steps applied so far (the runner's metrics)."""
        return self.loop.results()[0]

    def _action_bounds(self) -> tuple[Array, Array]:
        """The ctrlrange of the level's actuators; +-inf where they are not ctrllimited."""
        model = self.loop.batch.model
        acts = actuator_ids(model, self.level)
        limited = model.actuator_ctrllimited[acts].astype(bool)
        low = np.where(limited, model.actuator_ctrlrange[acts, 0], -np.inf)
        high = np.where(limited, model.actuator_ctrlrange[acts, 1], np.inf)
        return low, high

    @property
    def context(self) -> ControllerContext:
        """What a controller may know in this episode (reset a testbed controller with it)."""
        return self.policy.contexts[0]

    def _observation(self, meas: Array, k: int) -> dict[str, Array]:
        ref = self.traj
        q = meas[:3]
        h, grad = self.context.barrier.value_and_gradient(q)
        return {"q": q.copy(), "qdot": meas[3:].copy(),
                "reference": np.concatenate([ref.q[k], ref.qdot[k], ref.qddot[k]]),
                "barrier": np.concatenate([[h], grad])}

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, Array], dict[str, Any]]:
        """Start an episode on realization ``seed`` (else one drawn from ``np_random``)."""
        super().reset(seed=seed)
        real = seed if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        meas = self._start(int(real))
        return self._observation(meas, 0), {"seed": int(real), "k": 0}

    def step(self, action: Array) -> tuple[dict[str, Array], float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for one control period (module docstring: reward, termination)."""
        loop = self.loop
        if self._over or not loop.running:
            raise ControllerError("the episode has ended: call reset() first")
        raw = np.asarray(action)
        if raw.dtype.kind not in "iuf":  # complex, bool, str, object: never cast silently
            raise ControllerError(f"action must be 3 finite real numbers (joint1..3), got "
                                  f"{action!r} (dtype {raw.dtype})")
        u = raw.astype(np.float64)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            raise ControllerError(f"action must be 3 finite numbers (joint1..3), got {action!r}")
        with np.errstate(all="ignore"):  # as Lockstep.run: divergence is detected, not warned
            loop.advance(u[None])
            going = loop.running
            meas = np.array(loop.observe()[0]) if going else self._final_measurement()
        k = loop.k
        q = np.array(loop.batch.data.qpos[:3])
        error = float(np.linalg.norm(forward_kinematics(q) - self.traj.p[k]))
        h, clearance = float(self.barrier_true.h(q)), float(self.barrier_true.clearance(q))
        failure, violation = loop.failures[0], bool(violated(h))
        terminated = violation or failure is not None
        if terminated:
            reward = -WORST_STEP_COST * (loop.n - k + 1)
        else:
            reward = -(min(error / TRACKING_SCALE_M, TRACKING_CAP)
                       + BARRIER_WEIGHT * max(0.0, 1.0 - h / BARRIER_MARGIN_M) ** 2)
        truncated = not terminated and k >= loop.n
        info: dict[str, Any] = {"k": k, "tracking_error_m": error, "h_m": h,
                                "clearance_m": clearance, VIOLATION: violation,
                                COLLISION: bool(collided(clearance))}
        if terminated or truncated:
            t = k * CONTROL_PERIOD_S
            if failure is None and violation:
                failure = f"{VIOLATION}: h = {h:.4g} m < 0 at t = {t:.3f} s" + (
                    f", {COLLISION}: clearance = {clearance:.4g} m < 0" if info[COLLISION] else "")
            info["failure"] = failure
            result = self.result()  # label "gymnasium": the actions came from outside
            # a terminated episode ends in a state the log does not hold: judged too
            info["metrics"] = (with_final_state(result.metrics, result.log, t, h, clearance)
                               if terminated else result.metrics)
            self._over = True  # a violation ends the episode while the loop could go on
        return self._observation(meas, k), float(reward), terminated, truncated, info

    def render(self) -> Array | None:
        """An (H, W, 3) uint8 frame of the current state (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array":
            return None
        plant = self.loop.batch
        assert isinstance(plant, SinglePlant)
        if self._recorder is None:
            self._recorder = VideoRecorder(size=self.render_size, trail_s=0.0)
            self._recorder(plant.model, plant.data, 0)  # attaches and renders one frame
            return np.asarray(self._recorder.frames.pop())
        return np.asarray(self._recorder.render(plant.data))

    def close(self) -> None:
        """Free the renderer (idempotent)."""
        if self._recorder is not None:
            self._recorder.close()
            self._recorder = None


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="testbed.envs.gymnasium:Arm3ObstacleEnv")
