"""One safety vocabulary: the env, the metrics and the ``run`` table agree on the same run.

Violation: h < 0 at the true obstacle; collision: clearance < 0 (contact cannot occur: the
obstacle is visual only); margin: min h (``testbed/runner/safety.py``, docs/formulation.md).
``mu`` has no safety layer and follows the ``paper`` reference into the safety ring at about
t = 1.54 s: a violation, never a collision (the ring is 5 cm outside the obstacle).
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import testbed.envs.gymnasium as gym_env
from conftest import shortened
from controllers.base import Observation
from controllers.registry import make_controller
from testbed.cli import main
from testbed.runner import simulate
from testbed.runner.safety import COLLISION, VIOLATION
from testbed.study.fmt import METRICS_COLUMNS

SCENARIO = shortened("paper", 1.8)
SEED = 0


def _episode() -> tuple[int, dict]:
    """``mu``'s actions through the env until it ends: the last step k and its info."""
    env = gymnasium.make(gym_env.ENV_ID, scenario=SCENARIO)
    obs, _ = env.reset(seed=SEED)
    controller = make_controller("mu")
    controller.reset(env.unwrapped.context)
    ref, k = env.unwrapped.traj, 0
    while True:
        m = np.concatenate([obs["q"], obs["qdot"]])
        u = controller.step(Observation(k, k * 1e-3, m[:3], m[3:], ref.q[k], ref.qdot[k],
                                        ref.qddot[k], m))
        obs, _, terminated, truncated, info = env.step(np.array(u))
        k += 1
        if terminated or truncated:
            assert terminated and not truncated, info
            return info["k"], info


@pytest.fixture(scope="module")
def runs() -> tuple[int, dict, dict]:
    k, info = _episode()
    return k, info, simulate(SCENARIO, make_controller("mu"), SEED).metrics


def test_the_env_terminates_on_a_violation_and_names_it(runs) -> None:
    k, info, _ = runs
    assert info[VIOLATION] is True and info[COLLISION] is False
    assert info["h_m"] < 0 < info["clearance_m"]
    assert info["failure"].startswith(f"{VIOLATION}: h = ") and COLLISION not in info["failure"]
    env = info["metrics"]  # the episode's metrics judge the state it ended in
    assert env["safety_violation"] is True and env["collision"] is False
    assert env["min_h_m"] == info["h_m"] and env["violation_t_s"] == pytest.approx(k * 1e-3)


def test_the_runner_says_the_same_of_the_same_run(runs) -> None:
    """The same seed through ``simulate``: the first h < 0 is the state that ended the episode."""
    k, info, full = runs
    assert full["safety_violation"] is True and full["collision"] is False
    assert full["violation_t_s"] == pytest.approx(k * 1e-3)  # bit-identical loops
    assert full["min_h_m"] <= info["h_m"] < 0 < full["min_clearance_m"]
    assert full["min_clearance_m"] == pytest.approx(full["min_h_m"]
                                                    + SCENARIO.obstacle.safety_distance)


def test_the_run_table_prints_the_same_words(runs, capsys: pytest.CaptureFixture[str]) -> None:
    _, _, full = runs
    assert main(["run", "--scenario", "paper", "--set", "duration=1.8", "--controllers", "mu",
                 "--seed", str(SEED)]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[1].split()
    row = dict(zip([label for _, label, _ in METRICS_COLUMNS],
                   lines[3].split()[1:], strict=True))
    assert "violation" in header and "collision" in header
    assert row["violation"] == "yes" and row["collision"] == "no"
    assert float(row["min h [mm]"]) == pytest.approx(1e3 * full["min_h_m"], rel=1e-3)
    assert "violation" in lines[4] and "collision" in lines[4]  # the words explained below
