"""``mpc_task``: the task-space tracking cost is the stated one, and it removes the ring lag."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shortened
from controllers.base import ControllerContext
from controllers.mpc.controller import MPC
from controllers.mpc.model import design, step_terms
from controllers.mpc.store import PREDICTION_MODEL_FILE, load_prediction_model
from controllers.registry import SYNTHESIZED_DIR, make_controller
from testbed.arm.kinematics import Barrier, task_jacobian
from testbed.arm.model import NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.runner import run_batch, simulate
from testbed.scenarios import SCENARIOS

SCALE, WEIGHT = (2.0, 2.0, 1.0), 1e4
WEIGHTS = (WEIGHT, 5.0, 1.0)


@pytest.fixture(scope="module")
def task_design():
    model = load_prediction_model(SYNTHESIZED_DIR / PREDICTION_MODEL_FILE)
    abc = tuple(np.asarray(m, dtype=float) for m in (model.A, model.B, model.C))
    ctx = ControllerContext(
        dt=1e-3, reference=sample_trajectory(SCENARIOS.get("paper").path, 1e-3, 0.5),
        nominal=NominalArm(), barrier=Barrier((0.85, 0.3), 0.15, 0.02),
        torque_limits=np.array([60.0, 40.0, 20.0]), velocity_limits=np.full(3, 3.0))
    return design(abc, ctx, 20, 5, WEIGHTS, 0.9, 0.01, True, SCALE)


def _cost(d, k: int, x0, u_prev, plan) -> float:
    """The stated cost, summed term by term (no QP algebra)."""
    q_w = d.task_q[k]
    cost = 0.0
    for j in range(1, d.n_p + 1):
        u_j = plan[3 * min(j - 1, d.n_c - 1):][:3]
        q_j = d.phi[3 * (j - 1):3 * j] @ x0 + d.gmat[3 * (j - 1):3 * j] @ plan
        err = q_j - d.ref_q[k + j]
        cost += err @ q_w @ err + WEIGHTS[1] * np.sum((u_j - d.ref_v[k + j - 1]) ** 2)
    steps = [u_prev, *plan.reshape(d.n_c, 3)]
    pairs = zip(steps[:-1], steps[1:], strict=True)
    cost += WEIGHTS[2] * sum(np.sum((b - a) ** 2) for a, b in pairs)
    return float(cost)


def test_the_qp_is_the_stated_task_space_cost(task_design) -> None:
    """0.5 U'HU + g'U differs from the term-by-term cost by a constant, for any plan U."""
    d, rng = task_design, np.random.default_rng(3)
    k, x_s, q = 137, rng.normal(size=(1, 3)) * 0.01, d.ref_q[137][None] + 0.01
    qdot, u_prev = rng.normal(size=(1, 3)) * 0.1, rng.normal(size=(1, 3)) * 0.1
    barrier = Barrier((0.85, 0.3), 0.15, 0.02)
    terms = step_terms(d, barrier, k, x_s, q, qdot, np.zeros((1, 15)), u_prev)
    x0 = terms.x0[0]
    plans = rng.normal(size=(4, 15)) * 0.2
    qp = [0.5 * p @ terms.hess @ p + terms.g[0] @ p for p in plans]
    exact = [_cost(d, k, x0, u_prev[0], p) for p in plans]
    offsets = np.array(exact) - np.array(qp)
    np.testing.assert_allclose(offsets, offsets[0], rtol=0, atol=1e-8 * max(map(abs, exact)))


def test_a_metre_of_end_effector_error_costs_the_same_in_every_direction(task_design) -> None:
    q_d = task_design.ref_q[250]
    jac = task_jacobian(q_d)
    costs = []
    for angle in np.linspace(0.0, np.pi, 7):
        dq = np.linalg.solve(jac, [np.cos(angle), np.sin(angle), 0.0])  # 1 m, tool angle held
        costs.append(dq @ task_design.task_q[250] @ dq)
    np.testing.assert_allclose(costs, WEIGHT * SCALE[0] ** 2, rtol=1e-10)


@pytest.fixture(scope="module")
def arc_runs():
    scenario = shortened("paper", 2.6)  # past the obstacle arc (about 1.5-2.5 s)
    return {name: simulate(scenario, make_controller(name), seed=0).metrics
            for name in ("mpc", "mpc_task")}


def test_task_space_cost_removes_most_of_the_lag_along_the_ring(arc_runs) -> None:
    joint, task = arc_runs["mpc"], arc_runs["mpc_task"]
    assert task["tangential_rms_m"] < 0.5 * joint["tangential_rms_m"]
    assert task["rmse_m"] < joint["rmse_m"]
    assert task["min_h_m"] > 0 and not task["diverged"]


def test_batched_mpc_task_equals_single_runs() -> None:
    """The batch solves its QPs exactly, the single MPC with ProxQP (eps_abs 1e-7): they agree
    to ProxQP's error (``test_mpc_batched.py``; measured here 1.6e-5 rad/s, 2e-8 rad)."""
    scenario = shortened("paper", 2.0)
    batch = run_batch(scenario, make_controller("mpc_task"), (0, 1))
    for seed, result in zip((0, 1), batch, strict=True):
        single = simulate(scenario, make_controller("mpc_task"), seed=seed)
        np.testing.assert_allclose(result.log.u, single.log.u, rtol=0, atol=5e-4)
        np.testing.assert_allclose(result.log.q, single.log.q, rtol=0, atol=1e-6)


def test_mpc_task_is_an_mpc_with_the_distance_margin_knob() -> None:
    controller = make_controller("mpc_task")
    assert isinstance(controller, MPC) and controller.name == "mpc_task"
    assert controller.task_scale == SCALE
