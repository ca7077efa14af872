"""The Gymnasium environment: API conformance, bit-identity with simulate, collision, render."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import testbed.envs.gymnasium as gym_env
from conftest import CPU_KEYS, shortened
from controllers.base import Controller, Observation
from controllers.registry import make_controller
from testbed.arm.kinematics import forward_kinematics
from testbed.errors import ControllerError
from testbed.runner import simulate
from testbed.scenarios import Scenario


def _short_disturbed(duration_s: float = 1.2) -> Scenario:
    """`paper` cut to 1.2 s (past the 1000-step noise block), disturbance on 0.1..0.3 s."""
    scenario = shortened("paper", duration_s)
    return dataclasses.replace(
        scenario, disturbance=dataclasses.replace(scenario.disturbance, start_s=0.1, end_s=0.3))


def _drive(env: gymnasium.Env, controller: Controller, seed: int) -> tuple[list, list, dict]:
    """Roll the env out with ``controller``'s actions; the actions, observations, last info."""
    obs, _ = env.reset(seed=seed)
    base = env.unwrapped
    controller.reset(base.context)
    ref, actions, seen, k = base.traj, [], [], 0
    while True:
        m = np.concatenate([obs["q"], obs["qdot"]])
        seen.append(m)
        u = np.array(controller.step(Observation(k, k * 1e-3, m[:3], m[3:], ref.q[k],
                                                 ref.qdot[k], ref.qddot[k], m)))
        actions.append(u)
        obs, _, terminated, truncated, info = env.step(u)
        k += 1
        if terminated or truncated:
            assert truncated and not terminated, info
            return actions, seen, info


@pytest.mark.parametrize("name,level", [("mu", "velocity"), ("ctc", "torque")])
def test_rollout_is_simulate_bit_for_bit(name: str, level: str) -> None:
    scenario = _short_disturbed()
    env = gymnasium.make(gym_env.ENV_ID, scenario=scenario, level=level)
    actions, seen, info = _drive(env, make_controller(name), seed=7)
    result = simulate(scenario, make_controller(name), seed=7)
    # step for step: what the env showed is what the runner's controller measured (sensor
    # noise included), and the actions it took are the runner's commands
    assert np.array_equal(np.array(seen)[:, :3], result.log.q_measured)
    assert np.array_equal(np.array(actions), result.log.u)
    log = env.unwrapped.result().log
    for key in ("q", "qdot", "q_measured", "u", "tau", "h", "p_e", "t"):
        assert np.array_equal(getattr(log, key), getattr(result.log, key)), key
    assert not log.cpu_s.any()  # no controller was timed: the actions came from outside
    who = {"controller", "label", "knob", "knob_m", "design_regime"}  # the env has no controller
    strip = lambda m: {k: v for k, v in m.items() if k not in CPU_KEYS | who}  # noqa: E731
    assert strip(info["metrics"]) == strip(result.metrics)
    assert info["metrics"]["label"] == "gymnasium" and info["metrics"]["robot"] == "arm3"
    assert info["k"] == len(result.log.t) == 1200


def test_the_env_steps_the_runners_own_loop() -> None:
    """No second copy: the env holds a plain Lockstep and calls its public steps only."""
    import inspect

    from testbed.runner.loop import Lockstep

    env = gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05))
    env.reset(seed=0)
    assert type(env.unwrapped.loop) is Lockstep
    source = inspect.getsource(gym_env)
    assert "loop._" not in source and "_BAD" not in source and "(Lockstep)" not in source
    partial = env.unwrapped.result()  # before any step: an empty run, not an error
    assert len(partial.log.t) == 0
    env.step(np.zeros(3))
    assert len(env.unwrapped.result().log.t) == 1


def test_check_env_passes() -> None:
    env = gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05),
                         render_size=(64, 48))
    with warnings.catch_warnings():
        # SI units, not [-1, 1]; unbounded measured states: both on purpose (module docstring)
        warnings.filterwarnings("ignore", message=".*(symmetric and normalized|infinity)")
        check_env(env.unwrapped)
    env.close()


def test_reward_is_tracking_error_plus_barrier_term() -> None:
    env = gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05))
    obs, info = env.reset(seed=1)
    assert info["seed"] == 1
    _, reward, terminated, truncated, info = env.step(obs["reference"][3:6])
    q = env.unwrapped.loop.batch.data.qpos[:3]
    error = np.linalg.norm(forward_kinematics(q) - env.unwrapped.traj.p[1])
    h = env.unwrapped.barrier_true.h(q)
    assert info["h_m"] == h > gym_env.BARRIER_MARGIN_M  # far from the ring: no barrier term
    assert reward == -(error / gym_env.TRACKING_SCALE_M) and not (terminated or truncated)


def test_a_violation_terminates_with_the_worst_remaining_cost() -> None:
    """An obstacle 3 mm beyond the ring at the start, joint 1 driven into it at 1 rad/s."""
    scenario = shortened("paper", 0.2)
    env = gymnasium.make(gym_env.ENV_ID, scenario=scenario)
    start = forward_kinematics(env.unwrapped.traj.q[0])
    tangent = np.array([-start[1], start[0]]) / np.hypot(*start)  # where joint 1 moves it
    ring = scenario.obstacle.radius + scenario.obstacle.safety_distance
    centre = start + (ring + 0.003) * tangent
    scenario = dataclasses.replace(scenario, obstacle=dataclasses.replace(
        scenario.obstacle, position=(float(centre[0]), float(centre[1])),
        belief_error_std_m=0.0))
    env = gymnasium.make(gym_env.ENV_ID, scenario=scenario)
    obs, _ = env.reset(seed=0)
    assert obs["barrier"][0] > 0
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0, 0.0]))
        if terminated:
            break
        assert info["h_m"] >= 0
    k = info["k"]  # the state that collided
    assert terminated and not truncated and info["h_m"] < 0 and k < 20
    assert reward == -gym_env.WORST_STEP_COST * (200 - k + 1)
    assert info["failure"].startswith("violation") and info["violation"] and not info["collision"]
    assert info["metrics"]["min_h_m"] == info["h_m"] < 0 and info["metrics"]["safety_violation"]
    with pytest.raises(ControllerError, match="episode has ended"):
        env.step(np.zeros(3))


def test_render_returns_an_rgb_frame() -> None:
    env = gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05),
                         render_mode="rgb_array", render_size=(96, 64))
    env.reset(seed=0)
    frames = [env.render()]
    env.step(np.zeros(3))
    frames.append(env.render())
    for frame in frames:
        assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()
    env.close()


def test_bad_arguments() -> None:
    with pytest.raises(ControllerError, match="unknown level 'joint'"):
        gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05), level="joint")
    env = gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05))
    env.reset(seed=0)
    with pytest.raises(ControllerError, match="3 finite numbers"):
        env.unwrapped.step(np.array([np.nan, 0.0, 0.0]))


def test_make_with_the_module_in_the_id_needs_no_import() -> None:
    code = ("import gymnasium; env = gymnasium.make("
            "'testbed.envs.gymnasium:dsamu/Arm3Obstacle-v0', "
            "scenario='nominal', level='torque'); obs, _ = env.reset(seed=0); "
            "print(env.action_space.high.tolist(), sorted(obs))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[60.0, 40.0, 20.0] ['barrier', 'q', 'qdot', 'reference']"
