"""``mu_proj``: the reference governor tracks the reference projected onto the safe set."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shortened
from controllers.registry import make_controller
from testbed.arm.kinematics import forward_kinematics
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.projection import disc_barrier, project_reference
from testbed.arm.reference import sample_trajectory
from testbed.runner import simulate
from testbed.scenarios import SCENARIOS
from testbed.study.frontier.ideal import ideal_study


@pytest.fixture(scope="module")
def scenario():
    return shortened("nominal", 3.0)


def test_projected_joint_reference_is_safe_reachable_and_equal_where_unmoved(scenario) -> None:
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    centre, ring = np.array(scenario.obstacle_centre), 0.2
    proj = project_reference(traj, centre, ring, 0.01, CONTROL_PERIOD_S)
    assert np.all(disc_barrier(proj.p, centre, ring) >= 0.01 - 1e-12)
    np.testing.assert_allclose(forward_kinematics(proj.q), proj.p, atol=1e-12)  # IK consistent
    moved = np.any(proj.p != traj.p, axis=1)
    assert 0 < moved.sum() < len(moved)
    inner = ~(moved | np.roll(moved, 1) | np.roll(moved, -1))
    for name in ("q", "qdot", "qddot"):
        np.testing.assert_array_equal(getattr(proj, name)[inner], getattr(traj, name)[inner])
    assert np.allclose(np.sum(proj.q, axis=1), np.sum(traj.q[0]))  # the tool angle is kept


def test_mu_proj_is_safe_and_near_the_ideal_on_the_nominal_plant(scenario) -> None:
    controller = make_controller("mu_proj")
    result = simulate(scenario, controller, seed=0)
    margin = controller.margin
    ideal = ideal_study(scenario, [0], [margin])
    assert result.metrics["min_h_m"] >= 0.0
    assert result.metrics["min_h_m"] >= margin - 0.005  # tracking lag of at most 5 mm
    assert result.metrics["rmse_m"] <= 1.3 * float(ideal.rmse_m[0, 0])
    assert controller.reference is not None and controller.reference.p.shape[1] == 2


def test_mu_proj_beats_the_paper_cascade_on_paper_seed_0() -> None:
    """Same safety mechanism underneath (mu + CBF), a belief-aware reference on top."""
    scenario = SCENARIOS.get("paper")
    proj = simulate(scenario, make_controller("mu_proj"), seed=0).metrics
    cascade = simulate(scenario, make_controller("mu_cbf"), seed=0).metrics
    assert proj["min_h_m"] >= 0 and proj["rmse_m"] < 0.8 * cascade["rmse_m"]
