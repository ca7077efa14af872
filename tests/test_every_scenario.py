"""Every registered scenario steps cleanly with a default controller (Menagerie's scene test).

Each scenario of ``SCENARIOS.names(None)`` (every group: the study's and the regimes') is run
for its whole registered duration with the baseline of its actuation level (``pd`` at the
velocity level, ``ctc`` at the torque level), seed 0: 7 s each, 0.3-0.6 s of wall time, so the
Sec. V disturbance window and the obstacle arc are inside the run. The run must finish every
step, stay finite, track within ``TRACKING_BOUND_M``, keep the torques within the scenario's
limits, and leave every MuJoCo warning counter at zero (not only the bad-state ones that end
a run in testbed/runner/loop.py).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controllers.registry import make_controller
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.runner import simulate
from testbed.runner.plant import make_plant
from testbed.scenarios import SCENARIOS

#: The default controller of each actuation level: the plain baseline that needs no stored file.
DEFAULT_CONTROLLER = {"velocity": "pd", "torque": "ctc"}
#: Largest end-effector tracking error allowed [m]: measured 21.5 mm at most (ctc on
#: paper_torque's disturbance), 14.7 mm for pd (paper_soft); a tenth of the runner's own
#: "unstable" bound (0.3 m), so a loop that tracks badly without diverging fails here.
TRACKING_BOUND_M = 0.05
#: Every scenario the registry resolves by name, of every group.
ALL_SCENARIOS = SCENARIOS.names(None)


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    """MuJoCo's warning counters of ``data`` that are not zero, by warning name."""
    counts = np.asarray(data.warning.number)
    return {mujoco.mjtWarning(int(i)).name: int(counts[i]) for i in np.flatnonzero(counts)}


def test_the_registry_has_scenarios_of_both_levels() -> None:
    """The parametrization below is not empty and every level has a default controller."""
    levels = {SCENARIOS.get(name).actuation.level for name in ALL_SCENARIOS}
    assert levels == set(DEFAULT_CONTROLLER), levels
    assert len(ALL_SCENARIOS) >= 12 and set(SCENARIOS.names()) <= set(ALL_SCENARIOS)


@pytest.mark.parametrize("name", ALL_SCENARIOS)
def test_every_scenario_steps_without_a_warning(name: str) -> None:
    scenario = SCENARIOS.get(name)
    level = scenario.actuation.level
    controller = make_controller(DEFAULT_CONTROLLER[level])
    assert controller.command_level == level
    seen: dict[str, int] = {}
    steps: list[int] = []

    def watch(model: mujoco.MjModel, data: mujoco.MjData, k: int) -> None:
        seen.update(_warnings(data))
        steps.append(k)

    result = simulate(scenario, controller, seed=0, frame_callback=watch)
    n_steps = round(scenario.duration_s / CONTROL_PERIOD_S)
    assert not result.diverged and result.failure is None, (name, result.failure)
    assert len(result.log.t) == n_steps and steps == list(range(n_steps)), name
    assert not seen, (name, seen)
    log = result.log
    for field in ("q", "qdot", "u", "tau", "p_e", "h"):
        assert np.all(np.isfinite(getattr(log, field))), (name, field)
    error = np.linalg.norm(log.p_e - log.p_ref, axis=1).max()
    assert error < TRACKING_BOUND_M, (name, error)
    limits = np.asarray(scenario.actuation.torque_limits, dtype=float)
    assert np.all(np.abs(log.tau) <= limits * (1 + 1e-9)), (name, np.abs(log.tau).max(axis=0))
    assert np.isfinite(result.metrics["rmse_m"]) and not result.metrics["collision"], name


def test_the_warning_probe_reads_mujocos_counters() -> None:
    """A NaN command is MuJoCo's mjWARN_BADCTRL: the probe above reports it by name."""
    scenario = SCENARIOS.get("nominal")
    model = make_plant(scenario, scenario.realize(0), "velocity")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert _warnings(data) == {}
    data.ctrl[:] = np.nan
    mujoco.mj_step(model, data)
    assert _warnings(data) == {"mjWARN_BADCTRL": 1}
