"""The dm_control environment: dm_env conformance, runner equivalence, hidden perturbation."""

from __future__ import annotations

import dataclasses
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import dm_env  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from absl.testing import absltest  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_control.suite.wrappers import action_scale  # noqa: E402
from dm_env import specs, test_utils  # noqa: E402

from controllers.base import Controller, ControllerContext, Observation  # noqa: E402
from controllers.baselines import VelocityPD  # noqa: E402
from testbed.arm.kinematics import Barrier  # noqa: E402
from testbed.arm.model import LINKS, MOTORS, SERVOS  # noqa: E402
from testbed.envs import dm_control as testbed_env  # noqa: E402
from testbed.errors import ControllerError, ModelError, ScenarioError  # noqa: E402
from testbed.runner import simulate  # noqa: E402
from testbed.runner.plant import compile_scene  # noqa: E402
from testbed.scenarios import SCENARIOS  # noqa: E402

PD_GAIN = 20.0
N_COMPARE = 500


def _pd(obs: dict[str, np.ndarray]) -> np.ndarray:
    ref = obs["reference"]
    return ref[3:6] + PD_GAIN * (ref[0:3] - obs["q"])


def _rollout(env: control.Environment, law, n: int) -> tuple[np.ndarray, np.ndarray, list]:
    """True q before each step (as the runner logs it), the actions, and the time steps."""
    step = env.reset()
    q, u, steps = np.empty((n, 3)), np.empty((n, 3)), [step]
    for k in range(n):
        q[k] = env.physics.data.qpos
        u[k] = law(step.observation)
        step = env.step(u[k])
        steps.append(step)
    return q, u, steps


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_loads_with_specs(level: str) -> None:
    env = testbed_env.load("nominal", level)
    spec = env.action_spec()
    assert isinstance(spec, specs.BoundedArray) and spec.shape == (3,)
    assert spec.name == testbed_env.ACTION_NAMES[level]
    model = env.physics.model.ptr
    names = SERVOS if level == "velocity" else MOTORS
    np.testing.assert_array_equal(spec.minimum, [model.actuator(n).ctrlrange[0] for n in names])
    np.testing.assert_array_equal(spec.maximum, [model.actuator(n).ctrlrange[1] for n in names])
    obs_spec = env.observation_spec()
    assert {k: v.shape for k, v in obs_spec.items()} == {
        "q": (3,), "qdot": (3,), "reference": (9,), "barrier": (4,)
    }
    assert env.control_timestep() == pytest.approx(1e-3)
    assert env.physics.timestep() * 2 == pytest.approx(env.control_timestep())


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_episode_step_types_and_reward(level: str) -> None:
    env = testbed_env.load("disturbance", level, time_limit=0.3)
    step = env.reset()
    assert step.first() and step.reward is None and step.discount is None
    np.testing.assert_array_equal(step.observation["reference"][:3], env.task.reference.q[0])
    action = np.full(3, 0.1)
    for k in range(300):
        step = env.step(action)
        assert step.last() == (k == 299)
        assert 0.0 <= step.reward <= 1.0 and step.discount == 1.0
        for name, value in step.observation.items():
            env.observation_spec()[name].validate(value)
            assert np.all(np.isfinite(value))
    assert env.physics.data.time == pytest.approx(0.3)
    assert env.step(action).first()  # dm_control resets after LAST


def test_same_seed_same_observations_different_seed_differs() -> None:
    obs = []
    for seed in (4, 4, 5):
        env = testbed_env.load("paper", seed=seed, time_limit=0.2)
        _, _, steps = _rollout(env, _pd, 200)
        obs.append(np.concatenate([np.concatenate(list(s.observation.values())) for s in steps]))
    np.testing.assert_array_equal(obs[0], obs[1])
    assert not np.array_equal(obs[0], obs[2])


@pytest.mark.parametrize("name", ["nominal", "uncertain", "paper"])
def test_velocity_pd_matches_runner_bit_for_bit(name: str) -> None:
    # Same plant, same substeps (mj_step2 + 1 mj_step + mj_step1 per 1 ms), same noise draws:
    # the trajectories agree exactly, noise on or off; tolerance 0.
    scenario = dataclasses.replace(SCENARIOS.get(name), duration_s=1.0, settle_window_s=(0, 1))
    env = testbed_env.load(scenario, "velocity", seed=2)
    q, u, _ = _rollout(env, _pd, N_COMPARE)
    result = simulate(scenario, VelocityPD(PD_GAIN), 2)
    np.testing.assert_array_equal(q, result.log.q[:N_COMPARE])
    np.testing.assert_array_equal(u, result.log.u[:N_COMPARE])


class _TorquePD(Controller):
    name = "torque_pd"
    command_level = "torque"

    def reset(self, context: ControllerContext) -> None:
        """Static law."""

    def step(self, obs: Observation) -> np.ndarray:
        return 60.0 * (obs.q_d - obs.q) + 8.0 * (obs.qdot_d - obs.qdot)


def test_torque_level_with_disturbance_matches_runner() -> None:
    # The full `saturation` episode: disturbance on 3..5 s and torque limits hit.
    scenario = SCENARIOS.get("saturation")
    env = testbed_env.load(scenario, "torque", seed=1)
    n = len(env.task.reference.t) - 1
    law = _TorquePD()

    def act(obs: dict[str, np.ndarray]) -> np.ndarray:
        ref = obs["reference"]
        state = np.concatenate([obs["q"], obs["qdot"]])
        return law.step(Observation(0, 0.0, state[:3], state[3:], ref[:3], ref[3:6], ref[6:],
                                    state))

    q, _, steps = _rollout(env, act, n)
    assert steps[-1].last() and sum(s.last() for s in steps) == 1
    result = simulate(scenario, law, 1)
    assert not result.diverged
    np.testing.assert_array_equal(q, result.log.q)


def test_perturbation_in_physics_not_in_observations() -> None:
    seed = 7
    nominal = compile_scene(SCENARIOS.get("uncertain"))
    env = testbed_env.load("uncertain", seed=seed)
    realization = SCENARIOS.get("uncertain").realize(seed)
    for i, link in enumerate(LINKS):
        mass = env.physics.model.ptr.body(link).mass[0]
        assert mass == pytest.approx(nominal.body(link).mass[0] * realization.mass_scale[i])
        assert abs(mass - nominal.body(link).mass[0]) > 1e-6
    # What the task exposes at reset is identical for the nominal and the perturbed plant.
    first_nominal = testbed_env.load("nominal", seed=seed).reset().observation
    first_uncertain = env.reset().observation
    for key in first_nominal:
        np.testing.assert_array_equal(first_nominal[key], first_uncertain[key])
    exposed = {type(v).__name__ for v in vars(env.task).values()}
    assert "Realization" not in exposed


def test_barrier_is_at_believed_obstacle() -> None:
    env = testbed_env.load("paper", seed=3)
    obs = env.reset().observation
    belief = SCENARIOS.get("paper").realize(3).obstacle_belief
    barrier = Barrier((belief[0], belief[1]))
    assert obs["barrier"][0] == pytest.approx(float(barrier.h(obs["q"])), abs=1e-15)
    np.testing.assert_allclose(obs["barrier"][1:], barrier.gradient(obs["q"]), atol=1e-15)
    true = Barrier(SCENARIOS.get("paper").obstacle_centre)
    assert abs(obs["barrier"][0] - float(true.h(obs["q"]))) > 1e-4


def test_reward_is_zero_inside_safety_ring() -> None:
    env = testbed_env.load("nominal")
    env.reset()
    task, physics = env.task, env.physics
    assert task.get_reward(physics) == pytest.approx(1.0)  # on the reference, outside the ring
    inside = np.argmin(task._true_barrier.h(task.reference.q))
    with physics.reset_context():
        physics.data.qpos[:] = task.reference.q[inside]
        physics.data.time = inside * 1e-3
    assert float(task._true_barrier.h(task.reference.q[inside])) < 0
    assert task.get_reward(physics) == 0.0


def test_wrappers_and_flat_observation() -> None:
    env = testbed_env.load("nominal", environment_kwargs={"flat_observation": True},
                           time_limit=0.01)
    assert env.observation_spec()["observations"].shape == (19,)
    scaled = action_scale.Wrapper(env, minimum=-np.ones(3), maximum=np.ones(3))
    scaled.reset()
    scaled.step(np.ones(3))
    np.testing.assert_array_equal(env.physics.data.ctrl[:3], [3.0, 3.0, 3.0])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"scenario": "bogus"}, ScenarioError, "valid: nominal"),
        ({"scenario": 3}, ScenarioError, "a name .*nominal"),
        ({"controller_level": "position"}, ControllerError, "valid: velocity, torque"),
        ({"seed": -1}, ScenarioError, "non-negative"),
        ({"time_limit": 8.0}, ScenarioError, r"\(0, 7.0\]"),
        ({"time_limit": 0.0005}, ScenarioError, "whole number"),
        ({"environment_kwargs": {"n_sub_steps": 4}}, ModelError, "n_sub_steps"),
    ],
)
def test_bad_input(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        testbed_env.load(**kwargs)


def test_bad_action_shape() -> None:
    env = testbed_env.load("nominal")
    env.reset()
    with pytest.raises(ControllerError, match="3 finite numbers"):
        env.step(np.zeros(2))
    with pytest.raises(ControllerError, match="3 finite numbers"):
        env.step(np.array([0.0, np.nan, 0.0]))


@pytest.mark.parametrize("action", [
    np.array([0.1 + 0.5j, 0.0, 0.0]), [1j, 0, 0], np.array([True, False, True]),
    ["0.1", "0", "0"], np.array([None, 0.0, 0.0], dtype=object),
], ids=["complex", "complex-list", "bool", "str", "object"])
def test_an_action_that_is_not_real_numbers_is_refused_not_cast(action) -> None:
    env = testbed_env.load("nominal")
    env.reset()
    before = env.physics.data.qpos.copy()
    with pytest.raises(ControllerError, match="3 finite real numbers"):
        env.step(action)
    np.testing.assert_array_equal(env.physics.data.qpos, before)  # nothing was stepped
    env.step(np.zeros(3, dtype=np.int64))  # integers are real numbers: accepted


class DmEnvConformanceTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's own conformance checks, with an action sequence that ends an episode."""

    def make_object_under_test(self) -> dm_env.Environment:
        return testbed_env.load("paper", "torque", seed=0, time_limit=0.02)

    def make_action_sequence(self):
        for _ in range(50):
            yield self.make_action()
