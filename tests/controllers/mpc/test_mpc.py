"""Linear MPC: prediction, linearized obstacle rows, hard input bounds, fallbacks, closed loop."""

from __future__ import annotations

import control
import numpy as np
import pytest
from proxsuite import proxqp

from conftest import shortened
from controllers.base import ControllerContext, Observation
from controllers.mpc.controller import MPC
from controllers.mpc.model import prediction_matrices
from controllers.mpc.store import PREDICTION_MODEL_FILE, load_prediction_model
from controllers.registry import SYNTHESIZED_DIR
from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.model import NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.errors import ControllerError
from testbed.runner import simulate
from testbed.runner.log import RunResult
from testbed.scenarios import SCENARIOS

#: Solver tolerance on the hard input rows [rad/s] (ProxQP eps_abs = 1e-7).
BOUND_TOL = 1e-6


@pytest.fixture(scope="module")
def model() -> control.StateSpace:
    return load_prediction_model(SYNTHESIZED_DIR / PREDICTION_MODEL_FILE)


@pytest.fixture(scope="module")
def nominal_run(model: control.StateSpace) -> tuple[MPC, RunResult]:
    mpc = MPC(model)
    return mpc, simulate(SCENARIOS.get("nominal"), mpc, seed=0)


def test_prediction_matrices_match_a_simulation_with_held_inputs(model) -> None:
    a, b, c = (np.asarray(m) for m in (model.A, model.B, model.C))
    phi, gam = prediction_matrices(a, b, c, 20, 5)
    rng = np.random.default_rng(0)
    x0, plan = rng.normal(size=6), rng.normal(size=15)
    x, qs = x0.copy(), []
    for j in range(20):
        x = a @ x + b @ plan[3 * min(j, 4) : 3 * min(j, 4) + 3]
        qs.append(c @ x)
    np.testing.assert_allclose(phi @ x0 + gam @ plan, np.concatenate(qs), atol=1e-12)


def test_batched_barrier_terms_match_the_barrier() -> None:
    barrier = Barrier((1.0, 0.4))
    q = np.random.default_rng(2).uniform(-1.5, 1.5, size=(20, 3))
    h, grad = barrier.value_and_gradient(q)
    np.testing.assert_allclose(h, barrier.h(q), atol=1e-14)
    np.testing.assert_allclose(grad, barrier.gradient(q), atol=1e-14)


def test_mpc_respects_its_hard_input_bounds_on_every_step(nominal_run) -> None:
    mpc, result = nominal_run
    log = result.log
    vlim = 3.0
    dev = 0.9 * np.array([60.0, 40.0, 20.0]) / NominalArm().servo_gain
    assert np.all(np.abs(log.u) <= vlim + BOUND_TOL)
    # No noise on `nominal`: the logged qdot is what the controller measured.
    assert np.all(np.abs(log.u - log.qdot) <= dev + BOUND_TOL)
    assert result.metrics["saturation_fraction"] == 0.0  # so the servo never saturates


def test_mpc_tracks_and_keeps_the_safety_margin_on_nominal(nominal_run) -> None:
    mpc, result = nominal_run
    assert not result.diverged
    assert result.metrics["min_h_m"] >= 0.0
    assert result.metrics["min_h_m"] >= mpc.distance_margin - 1e-4  # rides d_m, no deeper
    err = np.linalg.norm(result.log.p_e - result.log.p_ref, axis=1)
    far = result.log.h > 0.05  # away from the obstacle the MPC tracks
    assert np.max(err[far & (result.log.t > 0.2)]) < 1e-3
    assert result.metrics["rmse_m"] < 0.025  # measured 0.0178 m: the detour around the ring
    assert mpc.stats["solved"] == mpc.stats["steps"] == len(result.log.t)


def test_mpc_logs_its_shortcut_and_its_obstacle_rows_per_step(nominal_run) -> None:
    """``mpc_qp``: the steps without the shortcut; ``safety_active``: the rows that bind."""
    mpc, result = nominal_run
    log = result.log
    assert mpc.diagnostics == ("safety_active", "mpc_qp")
    assert int(log.mpc_qp.sum()) == mpc.stats["steps"] - mpc.stats["unconstrained"] > 0
    assert not (log.safety_active & ~log.mpc_qp).any()  # the shortcut has zero multipliers
    assert log.safety_active.any() and log.safety_kind == "MPC obstacle rows binding"
    # No belief error on `nominal`: 5 cm from the ring no row of the 20 ms horizon binds ...
    assert not log.safety_active[log.h > 0.05].any()
    # ... and where the plan rides its margin d_m = 1 cm, they do
    riding = np.flatnonzero(np.abs(log.h - mpc.distance_margin) < 2e-4)
    assert riding.size > 50 and log.safety_active[riding].mean() > 0.9


def test_predicted_constraint_matches_the_barrier_linearization(model) -> None:
    mpc = MPC(model)
    scenario = shortened("nominal", 2.0)  # ends on the obstacle arc, constraint active
    simulate(scenario, mpc, seed=0)
    last = mpc.last
    barrier = Barrier(scenario.obstacle_centre)
    lin_q, h_bar, grad = last["lin_q"], last["h_bar"], last["grad"]
    np.testing.assert_allclose(h_bar, barrier.h(lin_q), atol=1e-14)
    eye = np.eye(3)
    fd = np.stack([(barrier.h(lin_q + 1e-6 * e) - barrier.h(lin_q - 1e-6 * e)) / 2e-6
                   for e in eye], axis=1)
    np.testing.assert_allclose(grad, fd, atol=1e-8)
    # The row values reproduce h_bar + grad . (q_j - lin_q_j) - d_m on the predicted path.
    q_pred = (mpc.design.phi @ last["x0"] + mpc.design.gmat @ last["plan"]).reshape(-1, 3)
    row_value = last["rows"] @ last["plan"] - last["lower"]
    lin = h_bar + np.einsum("jk,jk->j", grad, q_pred - lin_q) - mpc.distance_margin
    np.testing.assert_allclose(row_value, lin, atol=1e-10)
    assert np.min(lin) >= -1e-6 and np.min(lin) < 1e-4  # feasible and active
    out = np.zeros(2, dtype=bool)
    mpc.diagnose(out)
    assert out.tolist() == [True, True]  # and so reported: rows binding, a QP solved
    # The linearization is second-order accurate along the predicted path.
    assert np.max(np.abs(barrier.h(q_pred) - (lin + mpc.distance_margin))) < 1e-5


def test_warm_started_solution_matches_a_cold_tight_solve(model) -> None:
    mpc = MPC(model)
    simulate(shortened("nominal", 2.0), mpc, seed=0)
    mpc.load_qp(mpc.last["terms"], 0)  # the last step's QP (also if it took the shortcut)
    qp = mpc.qp
    cold = proxqp.dense.QP(15, 0, len(mpc._l), False)
    cold.settings.eps_abs, cold.settings.eps_rel = 1e-11, 0.0
    cold.init(mpc.design.hess, np.asarray(qp.model.g), None, None, mpc._cmat, mpc._l, mpc._u)
    cold.solve()
    assert cold.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
    np.testing.assert_allclose(mpc.last["plan"], cold.results.x, atol=1e-4)


def test_soft_qp_equals_the_hard_solution_when_feasible(model) -> None:
    mpc = MPC(model)
    simulate(shortened("nominal", 2.0), mpc, seed=0)
    mpc.load_qp(mpc.last["terms"], 0)  # the last step's QP (also if it took the shortcut)
    g = np.asarray(mpc.qp.model.g)
    hard = mpc.last["plan"]
    soft = mpc._fallback(g, hard, np.zeros(3))
    assert mpc.stats["soft_fallback"] == 1
    np.testing.assert_allclose(soft, hard, atol=1e-4)
    assert mpc.stats["violation_max_m"] < 1e-6
    assert mpc.obstacle_active  # the hard plan rode its rows, and so does the soft one


def _context(barrier: Barrier, duration: float = 0.05) -> ControllerContext:
    path = SCENARIOS.get("nominal").path
    return ControllerContext(
        dt=1e-3, reference=sample_trajectory(path, 1e-3, duration), nominal=NominalArm(),
        barrier=barrier, torque_limits=np.array([60.0, 40.0, 20.0]),
        velocity_limits=np.full(3, 3.0),
    )


def test_infeasible_obstacle_rows_fall_back_and_are_counted(model) -> None:
    path = SCENARIOS.get("nominal").path
    q0 = sample_trajectory(path, 1e-3, 0.01).q[0]
    p0 = forward_kinematics(q0)
    barrier = Barrier((float(p0[0]) + 0.05, float(p0[1])))  # deep inside: h = -0.15 m
    mpc = MPC(model)
    ctx = _context(barrier)
    mpc.reset(ctx)
    state = np.concatenate([q0, np.zeros(3)])
    obs = Observation(0, 0.0, state[:3], state[3:], q0, np.zeros(3), np.zeros(3), state)
    u = mpc.step(obs)
    assert mpc.stats["not_solved"] == 1
    assert mpc.stats["soft_fallback"] + mpc.stats["shift_fallback"] == 1
    dev = 0.9 * ctx.torque_limits / ctx.nominal.servo_gain
    assert np.all(np.abs(u) <= dev + BOUND_TOL)  # hard input rows hold in the fallback
    out = np.zeros(2, dtype=bool)
    mpc.diagnose(out)
    assert out.tolist() == [True, True]  # a QP step whose plan the obstacle rows decided


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"horizon": 4, "control_horizon": 5}, "Nc <= Np"),
        ({"q_weight": 0.0}, "weights"),
        ({"torque_fraction": 1.5}, "torque_fraction"),
        ({"linearize": "bogus"}, "linearize"),
    ],
)
def test_bad_mpc_arguments(model, kwargs, match: str) -> None:
    with pytest.raises(ControllerError, match=match):
        MPC(model, **kwargs)


def test_damaged_or_misshapen_prediction_model_is_refused(model, tmp_path) -> None:
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(ControllerError, match="readable"):
        load_prediction_model(empty)
    small = tmp_path / "small.npz"
    np.savez(small, A=np.eye(2), B=np.ones((2, 3)), C=np.ones((3, 2)), D=np.zeros((3, 3)),
             dt=1e-3)
    with pytest.raises(ControllerError, match="expected A"):
        load_prediction_model(small)
    with pytest.raises(ControllerError, match="does not exist"):
        load_prediction_model(tmp_path / "missing.npz")


def test_mpc_rejects_a_model_at_another_period(model) -> None:
    slow = control.ss(model.A, model.B, model.C, model.D, 0.002)
    with pytest.raises(ControllerError, match="dt"):
        MPC(slow).reset(_context(Barrier((2.0, 2.0))))


def test_an_unconstrained_step_is_the_exact_qp_solution(model) -> None:
    """Where U* = -H^-1 g satisfies every row, the shortcut equals a cold, tight ProxQP solve."""
    mpc = MPC(model)
    simulate(shortened("nominal", 0.6), mpc, seed=0)  # far from the obstacle: rows inactive
    assert mpc.last["unconstrained"] and mpc.stats["unconstrained"] > 0
    out = np.ones(2, dtype=bool)
    mpc.diagnose(out)
    assert out.tolist() == [False, False]  # no QP, no binding row
    mpc.load_qp(mpc.last["terms"], 0)  # the full QP of that step
    cold = proxqp.dense.QP(15, 0, len(mpc._l), False)
    cold.settings.eps_abs, cold.settings.eps_rel = 1e-11, 0.0
    cold.init(mpc.design.hess, mpc.last["g"], None, None, mpc._cmat, mpc._l, mpc._u)
    cold.solve()
    assert cold.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
    np.testing.assert_allclose(mpc.last["plan"], cold.results.x, atol=1e-8)
    assert np.max(np.abs(cold.results.z)) < 1e-8  # every multiplier zero
