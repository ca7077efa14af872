"""The CBF-QP filter: exact projection, inactive pass-through, infeasibility, closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import kkt_residual, paper_corner
from controllers.base import ControllerContext, Observation
from controllers.baselines import ComputedTorque, VelocityPD
from controllers.registry import make_mu_cbf, make_pd_cbf
from controllers.safety.cbf.filter import CBFFilter, project_halfspace_box
from controllers.safety.cbf.qp import solve_filter_qp
from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.model import NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.errors import ControllerError
from testbed.runner import simulate
from testbed.scenarios import SCENARIOS

BOX = (-np.ones(3), np.ones(3))


def _context(barrier: Barrier) -> ControllerContext:
    scenario = SCENARIOS.get("nominal")
    return ControllerContext(
        dt=1e-3, reference=sample_trajectory(scenario.path, 1e-3, 0.01), nominal=NominalArm(),
        barrier=barrier, torque_limits=np.array([60.0, 40.0, 20.0]),
        velocity_limits=np.full(3, 3.0),
    )


def _diagnosed(filt: CBFFilter) -> bool:
    """The filter's ``safety_active`` of its last step, as the runner reads it."""
    out = np.zeros(len(filt.diagnostics), dtype=bool)
    filt.diagnose(out)
    return bool(out[0])


def test_barrier_terms_match_the_barrier_and_finite_differences() -> None:
    barrier = Barrier((1.0, 0.4))
    rng = np.random.default_rng(0)
    for q in rng.uniform(-1.5, 1.5, size=(20, 3)):
        h, grad = barrier.value_and_gradient(q)
        assert h == pytest.approx(float(barrier.h(q)), abs=1e-14)
        np.testing.assert_allclose(grad, barrier.gradient(q), atol=1e-14)
        fd = [(barrier.h(q + 1e-6 * e) - barrier.h(q - 1e-6 * e)) / 2e-6 for e in np.eye(3)]
        np.testing.assert_allclose(grad, fd, atol=1e-8)


def test_projection_is_optimal_and_matches_proxqp_on_random_cases() -> None:
    rng = np.random.default_rng(1)
    for _ in range(100):
        u_nom = rng.uniform(-1.5, 1.5, 3)
        a = rng.normal(size=3)
        b = float(rng.uniform(-1.0, 1.5))
        exact = project_halfspace_box(u_nom, a, b, *BOX)
        if not exact.feasible:
            assert a @ exact.u < b and np.sum(np.abs(a)) < b
            continue
        assert kkt_residual(exact.u, u_nom, a, b, *BOX) < 1e-9
        u_qp, _ = solve_filter_qp(u_nom, a, b, *BOX)
        np.testing.assert_allclose(u_qp, exact.u, atol=1e-6)


def test_inactive_constraint_leaves_the_command_unchanged() -> None:
    barrier = Barrier((-1.0, -1.0))  # far behind the arm: h ~ 2 m
    filt = CBFFilter(VelocityPD(), always_solve=True)
    filt.reset(_context(barrier))
    u_nom = np.array([0.3, -0.2, 0.1])
    q = np.array([0.2, 0.4, 0.3])
    u = filt.filter(u_nom.copy(), q, np.zeros(3))
    np.testing.assert_allclose(u, u_nom, atol=1e-9)  # the QP (always_solve) agrees
    fast = CBFFilter(VelocityPD())
    fast.reset(_context(barrier))
    np.testing.assert_array_equal(fast.filter(u_nom.copy(), q, np.zeros(3)), u_nom)
    assert fast.stats.active == 0 and fast.stats.qp_solves == 0
    assert filt.stats.active == 0 and filt.stats.disagreements == 0
    assert fast.diagnostics == ("safety_active",)
    assert not _diagnosed(fast) and not _diagnosed(filt)  # solved, but not binding


def test_active_constraint_returns_the_exact_projection() -> None:
    q = np.array([0.2, 0.6, 0.4])
    p = forward_kinematics(q)
    barrier = Barrier((float(p[0]) + 0.21, float(p[1])))  # h = 0.01 m, obstacle ahead in x
    filt = CBFFilter(VelocityPD(), gamma=20.0, distance_margin=0.0)
    filt.reset(_context(barrier))
    h, a = barrier.value_and_gradient(q)
    u_nom = 2.0 * a / np.linalg.norm(a) * -1.0  # straight into the obstacle
    u = filt.filter(u_nom, q, np.zeros(3))
    b = -20.0 * h
    exact = project_halfspace_box(u_nom, a, b, -np.full(3, 3.0), np.full(3, 3.0))
    np.testing.assert_allclose(u, exact.u, atol=1e-7)
    assert a @ u == pytest.approx(b, abs=1e-7)  # on the boundary of the half-space
    assert kkt_residual(u, u_nom, a, b, -np.full(3, 3.0), np.full(3, 3.0)) < 1e-7
    assert filt.stats.active == 1 and filt.stats.qp_solves == 1
    assert filt.stats.disagreements == 0 and filt.stats.max_disagreement < 1e-7
    assert _diagnosed(filt)
    filt.filter(-u_nom, q, np.zeros(3))  # away from the obstacle: the flag falls again
    assert not _diagnosed(filt) and filt.stats.active == 1


def test_empty_intersection_is_reported_and_falls_back_to_the_least_violating_point() -> None:
    exact = project_halfspace_box(np.array([0.2, 0.5, -2.0]), np.array([1.0, 0.0, 0.0]), 2.0,
                                  *BOX)
    assert not exact.feasible and exact.multiplier == np.inf
    np.testing.assert_array_equal(exact.u, [1.0, 0.5, -1.0])  # max a.u, rest clip(u_nom)
    # Through the filter: torque-aware box around qdot = 0 is far too small to escape.
    q = np.array([0.2, 0.6, 0.4])
    p = forward_kinematics(q)
    barrier = Barrier((float(p[0]) + 0.1, float(p[1])))  # deep inside: h = -0.1 m
    filt = CBFFilter(VelocityPD(), torque_aware=True)
    filt.reset(_context(barrier))
    u = filt.filter(np.zeros(3), q, np.zeros(3))
    lo, hi = filt.box(np.zeros(3))
    assert filt.stats.infeasible == 1 and filt.stats.qp_solves == 0
    assert filt.stats.active == 1 and _diagnosed(filt)  # infeasible: acting, as counted
    assert np.all(u >= lo) and np.all(u <= hi)
    _, a = barrier.value_and_gradient(q)
    np.testing.assert_allclose(u, np.where(a > 0, hi, lo))


def test_filter_rejects_torque_controllers_and_bad_gains() -> None:
    with pytest.raises(ControllerError, match="velocity-level"):
        CBFFilter(ComputedTorque())
    with pytest.raises(ControllerError, match="gamma"):
        CBFFilter(VelocityPD(), gamma=-1.0)
    with pytest.raises(ControllerError, match="distance_margin"):
        CBFFilter(VelocityPD(), distance_margin=-0.1)
    with pytest.raises(ControllerError, match="before reset"):
        CBFFilter(VelocityPD()).filter(np.zeros(3), np.zeros(3), np.zeros(3))


def test_mu_cbf_needs_the_synthesized_controller(monkeypatch, tmp_path) -> None:
    import controllers.registry as registry

    monkeypatch.setattr(registry, "SYNTHESIZED_DIR", tmp_path)
    with pytest.raises(ControllerError, match="mu"):
        make_mu_cbf()


@pytest.mark.parametrize("mass,inertia", [(0.8, 0.8), (0.8, 1.2), (1.2, 0.8), (1.2, 1.2)])
def test_pd_cbf_keeps_min_h_nonnegative_on_paper_at_the_mass_corners(
    mass: float, inertia: float
) -> None:
    scenario = paper_corner((mass,) * 3, (inertia,) * 3, duration_s=3.0)
    filt = make_pd_cbf()
    result = simulate(scenario, filt, seed=0)
    assert not result.diverged
    assert result.metrics["min_h_m"] >= 0.0
    stats = filt.stats.as_dict()
    assert stats["active"] > 0 and stats["correction_max"] > 0  # the filter did work
    assert stats["disagreements"] == 0 and stats["qp_failures"] == 0
    assert stats["infeasible"] == 0
    unfiltered = simulate(scenario, VelocityPD(), seed=0)
    assert unfiltered.metrics["min_h_m"] < 0  # the scenario does test the filter


@pytest.mark.shipped("mu.npz")
@pytest.mark.parametrize("mass", [0.8, 1.2])
@pytest.mark.parametrize("inertia", [0.8, 1.2])
def test_mu_cbf_keeps_min_h_nonnegative_on_paper_at_the_mass_corners(
    mass: float, inertia: float
) -> None:
    scenario = paper_corner((mass,) * 3, (inertia,) * 3, duration_s=3.0)
    filt = make_mu_cbf()
    result = simulate(scenario, filt, seed=0)
    assert not result.diverged and result.metrics["min_h_m"] >= 0.0
    assert filt.stats.disagreements == 0 and filt.stats.active > 0


def test_filter_passes_observation_through_step() -> None:
    barrier = Barrier((-1.0, -1.0))
    filt = make_pd_cbf()
    filt.reset(_context(barrier))
    q = np.array([0.1, 0.2, 0.3])
    state = np.concatenate([q, np.zeros(3)])
    obs = Observation(0, 0.0, state[:3], state[3:], q + 0.01, np.zeros(3), np.zeros(3), state)
    np.testing.assert_allclose(filt.step(obs), VelocityPD().step(obs))
