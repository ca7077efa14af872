"""Reference IK, the barrier and its gradient, and the scenario geometry."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.arm.kinematics import Barrier, forward_kinematics, task_jacobian
from testbed.arm.reference import CirclePath, sample_trajectory
from testbed.runner.plant import compile_scene, reference_marker_positions
from testbed.scenarios import SCENARIOS

DT = 1e-3


@pytest.fixture(scope="module")
def paper_traj():
    scenario = SCENARIOS.get("paper")
    return scenario, sample_trajectory(scenario.path, DT, scenario.duration_s)


def test_ik_reproduces_the_path_and_its_derivatives(paper_traj) -> None:
    _, traj = paper_traj
    np.testing.assert_allclose(forward_kinematics(traj.q), traj.p, atol=1e-12)
    np.testing.assert_allclose(np.sum(traj.q, axis=1), 0.0, atol=1e-12)  # fixed tool angle
    # Finite differences of the precomputed q_d and qdot_d (central, O(dt^2)).
    fd_qdot = (traj.q[2:] - traj.q[:-2]) / (2 * DT)
    fd_qddot = (traj.qdot[2:] - traj.qdot[:-2]) / (2 * DT)
    np.testing.assert_allclose(fd_qdot, traj.qdot[1:-1], atol=1e-6)
    np.testing.assert_allclose(fd_qddot, traj.qddot[1:-1], atol=2e-5)
    # Starts at rest, with zero commanded acceleration too (smooth ramp).
    np.testing.assert_allclose(traj.qdot[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.qddot[0], 0.0, atol=1e-12)


def test_reference_clear_of_singularities_and_joint_limits(paper_traj) -> None:
    scenario, traj = paper_traj
    model = compile_scene(scenario)
    sv = np.linalg.svd(task_jacobian(traj.q), compute_uv=False)
    assert sv.min() > 0.2  # well-conditioned task Jacobian everywhere
    assert np.abs(np.sin(traj.q[:, 1])).min() > 0.7  # elbow far from stretched/folded
    for j, name in enumerate(("joint1", "joint2", "joint3")):
        lo, hi = model.joint(name).range
        assert traj.q[:, j].min() - lo > 0.5 and hi - traj.q[:, j].max() > 0.5


def test_reference_enters_safety_zone_by_stated_depth_over_limited_arc(paper_traj) -> None:
    scenario, traj = paper_traj
    barrier = Barrier(scenario.obstacle_centre)
    h = barrier.h(traj.q)
    assert h.min() == pytest.approx(-scenario.obstacle.intrusion_m, abs=1e-6)
    inside = h < 0
    # One contiguous intrusion, about 15 % of a lap, centred at the crossing time.
    edges = np.flatnonzero(np.diff(inside.astype(int)))
    assert len(edges) == 2
    fraction_of_lap = inside.sum() * DT / scenario.path.period_s
    assert 0.05 < fraction_of_lap < 0.25
    assert traj.t[np.argmin(h)] == pytest.approx(scenario.path.crossing_time_s, abs=2 * DT)
    # The settle window after the disturbance stays away from the obstacle.
    lo, hi = scenario.settle_window_s
    window = (traj.t >= lo) & (traj.t <= hi)
    assert h[window].min() > 0.05
    # The disturbance window too, so disturbance rejection and avoidance are separate tests.
    dist = (traj.t >= scenario.disturbance.start_s) & (traj.t <= scenario.disturbance.end_s)
    assert h[dist].min() > 0.05


def test_barrier_gradient_matches_finite_differences() -> None:
    barrier = Barrier((1.05, 0.2))
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(20):
        q = rng.uniform(-2.5, 2.5, size=3)
        fd = np.array(
            [(barrier.h(q + eps * e) - barrier.h(q - eps * e)) / (2 * eps) for e in np.eye(3)]
        )
        np.testing.assert_allclose(barrier.gradient(q), fd, atol=1e-8)
    q = rng.uniform(-2.5, 2.5, size=(5, 3))  # batched
    np.testing.assert_allclose(barrier.gradient(q)[2], barrier.gradient(q[2]))


def test_barrier_and_clearance_geometry() -> None:
    barrier = Barrier((0.0, 0.0), radius=0.15, safety_distance=0.05)
    q = np.array([0.0, 0.0, 0.0])  # end-effector at (1.2, 0)
    assert barrier.h(q) == pytest.approx(1.2 - 0.2)
    assert barrier.clearance(q) == pytest.approx(1.2 - 0.15)
    assert barrier.ring_radius == pytest.approx(0.2)


def test_scene_markers_follow_the_scenario() -> None:
    scenario = SCENARIOS.get("nominal")
    model = compile_scene(scenario)
    expected = reference_marker_positions(scenario)
    got = np.array([model.site(f"ref_{i:02d}").pos for i in range(len(expected))])
    np.testing.assert_allclose(got, expected, atol=1e-4)
    np.testing.assert_allclose(model.body("obstacle").pos[:2], scenario.obstacle_centre, atol=1e-9)
    # Markers lie on the circle that the path traces.
    p, _, _ = CirclePath().position(np.linspace(0, 6, 50))
    assert np.allclose(np.linalg.norm(p - np.array(scenario.path.centre), axis=1), 0.15)


def test_disturbance_is_the_paper_formula() -> None:
    dist = SCENARIOS.get("disturbance").disturbance
    t = np.array([2.9, 3.0, 4.0, 5.0, 5.1])
    tau = dist.torque(t)
    expected = np.stack([5 * np.sin(2 * t), 4 * np.cos(3 * t), 3 * np.sin(4 * t)], axis=1)
    active = (t >= 3) & (t <= 5)
    np.testing.assert_allclose(tau[active], expected[active], atol=1e-12)
    np.testing.assert_allclose(tau[~active], 0.0)
    assert not SCENARIOS.get("nominal").disturbance.torque(t).any()
