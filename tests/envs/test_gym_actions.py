"""The Gymnasium env refuses actions that are not 3 finite real numbers, never casting them."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import testbed.envs.gymnasium as gym_env
from conftest import shortened
from testbed.errors import ControllerError


@pytest.mark.parametrize("action", [
    np.array([0.1 + 0.5j, 0.0, 0.0]), [1j, 0, 0], np.zeros(3, dtype=np.complex64),
    np.array([True, False, True]), ["0.1", "0", "0"], np.array([None, 0.0, 0.0], dtype=object),
], ids=["complex128", "complex-list", "complex64", "bool", "str", "object"])
def test_an_action_that_is_not_real_numbers_is_refused(action) -> None:
    env = gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05))
    env.reset(seed=0)
    with pytest.raises(ControllerError, match="3 finite real numbers"):
        env.step(action)
    _, _, terminated, truncated, _ = env.step(np.zeros(3))  # the episode goes on untouched
    assert not (terminated or truncated)


def test_integer_and_float32_actions_still_work() -> None:
    env = gymnasium.make(gym_env.ENV_ID, scenario=shortened("paper", 0.05))
    obs, _ = env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.int64))
    env.step(obs["reference"][3:6].astype(np.float32))
