"""The batched MPC (N runs in lockstep) equals the single MPC run by run.

The batch solves its hard QPs exactly (``controllers/mpc/active_set.py``); the single MPC solves
them with ProxQP at eps_abs = 1e-7, whose plans are off the exact optimum by up to ~1e-4 rad/s
on the near-parallel obstacle rows. So the batch is compared twice: against the single MPC
(to ProxQP's own error) and, with every QP left to the batched solver, against a single MPC
whose ProxQP runs at eps_abs = 1e-11 (to rounding).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shortened
from controllers.batched import batched_policy, has_batched
from controllers.mpc import model as mpc_model
from controllers.mpc.active_set import MAX_ITER
from controllers.mpc.batched import BatchedMPC, stacked_barrier
from controllers.mpc.controller import MPC
from controllers.mpc.hard_qps import BatchQPs
from controllers.registry import make_mpc
from testbed.arm.kinematics import Barrier
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.errors import ControllerError
from testbed.runner import run_batch, simulate
from testbed.runner.loop import lockstep
from testbed.scenarios import SCENARIOS

SEEDS = (0, 1, 2, 3)
#: 2.5 s of `paper`: the obstacle arc (~1.5-2.5 s) is inside, so the obstacle rows are active
#: and every seed has soft-QP fallbacks.
DURATION_S = 2.5
#: Batch against the single MPC: ProxQP's own error (measured on these 4 seeds: command
#: 8.9e-5 rad/s, q 1.0e-7 rad; metrics relative: tracking and clearance 5e-8, the command's
#: variation and effort 3e-6; two single runs of one seed in one process: 3e-10 at most).
U_ATOL, Q_ATOL, TAU_ATOL, METRIC_RTOL = 5e-4, 1e-6, 0.5, 1e-5
#: Batch (every QP its own) against the tight single MPC: rounding (measured 1e-8 rad/s,
#: 1e-11 rad, 1e-12 relative).
EXACT_U_ATOL, EXACT_Q_ATOL, EXACT_METRIC_RTOL = 1e-6, 1e-9, 1e-9


@pytest.fixture(scope="module")
def scenario():
    return shortened("paper", DURATION_S)


@pytest.fixture(scope="module")
def singles(scenario):
    runs = []
    for seed in SEEDS:
        mpc = make_mpc()
        runs.append((mpc, simulate(scenario, mpc, seed=seed)))
    return runs


def test_mpc_offers_a_batched_form() -> None:
    mpc = make_mpc()
    assert has_batched(mpc)
    assert isinstance(batched_policy(mpc, 3), BatchedMPC)
    assert not isinstance(batched_policy(mpc, 3, vectorize=False), BatchedMPC)


def assert_metrics_close(result, single, rtol) -> None:
    for key, value in single.metrics.items():
        if key.startswith("cpu_"):
            continue
        if isinstance(value, float):
            assert result.metrics[key] == pytest.approx(value, rel=rtol, abs=1e-12), key
        else:
            assert result.metrics[key] == value, key


@pytest.fixture(scope="module")
def batched(scenario):
    """The batched MPC of the seeds (the policy, for its counts) and its runs."""
    policy = batched_policy(make_mpc(), len(SEEDS))
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    return policy, lockstep(scenario, policy, [scenario.realize(s) for s in SEEDS], traj)


def test_run_batch_equals_simulate_run_by_run(scenario, singles, batched) -> None:
    batch = batched[1]
    for (_, single), result in zip(singles, batch, strict=True):
        assert result.seed == single.seed and not result.diverged
        assert len(result.log.t) == len(single.log.t)
        np.testing.assert_allclose(result.log.u, single.log.u, rtol=0, atol=U_ATOL)
        np.testing.assert_allclose(result.log.q, single.log.q, rtol=0, atol=Q_ATOL)
        np.testing.assert_allclose(result.log.tau, single.log.tau, rtol=0, atol=TAU_ATOL)
        assert_metrics_close(result, single, METRIC_RTOL)
        # The obstacle rows were active: the MPC rode its margin d_m.
        assert single.metrics["min_h_m"] < 0.02
        # Each run's diagnostics are its own MPC's, step for step (measured: no step differs;
        # a multiplier at the threshold could flip one).
        for key in ("safety_active", "mpc_qp"):
            assert np.count_nonzero(getattr(result.log, key) != getattr(single.log, key)) <= 2
        assert result.log.safety_kind == single.log.safety_kind


def test_batch_with_exact_qps_equals_a_tight_single_mpc(scenario) -> None:
    """Every hard QP to the batched solver (no tail to ProxQP) against ProxQP at 1e-11."""
    seeds, scenario = SEEDS[:1], shortened("paper", 2.2)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mpc_model, "QP_EPS_ABS", 1e-11)
        mp.setattr(mpc_model, "QP_MAX_ITER", 200)
        mp.setattr(mpc_model, "QP_MAX_ITER_IN", 500)
        tight = [simulate(scenario, make_mpc(), seed=s) for s in seeds]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(BatchQPs, "tail_iter", MAX_ITER)
        batch = run_batch(scenario, make_mpc(), seeds)
    for single, result in zip(tight, batch, strict=True):
        np.testing.assert_allclose(result.log.u, single.log.u, rtol=0, atol=EXACT_U_ATOL)
        np.testing.assert_allclose(result.log.q, single.log.q, rtol=0, atol=EXACT_Q_ATOL)
        assert_metrics_close(result, single, EXACT_METRIC_RTOL)


def test_batched_solver_counts_per_run_equal_the_single_runs(singles, batched) -> None:
    policy, batch = batched
    assert isinstance(policy, BatchedMPC)
    steps = round(DURATION_S / CONTROL_PERIOD_S)
    for (mpc, _), stats, run in zip(singles, policy.stats, batch, strict=True):
        # the logged shortcut flags are the run's own solver counts
        hard = stats["steps"] - stats["unconstrained"]
        assert int(run.log.mpc_qp.sum()) == hard
        print({k: stats[k] for k in ("solved", "soft_fallback", "shift_fallback", "batched_qp",
                                     "batched_infeasible", "proxqp_fallback")})
        assert stats["steps"] == steps
        # every hard QP: solved by the batch, certified infeasible by it, or ProxQP's
        assert stats["batched_qp"] + stats["batched_infeasible"] + stats["proxqp_fallback"] == hard
        assert stats["batched_qp"] > 0.9 * hard
        assert stats["batched_infeasible"] == stats["hard_status"]["BATCHED_INFEASIBLE"] > 0
        # The same steps fail as the single MPC's, where ProxQP's tolerance does not decide it
        # (measured: equal on these seeds).
        for key in ("solved", "not_solved", "soft_fallback", "shift_fallback"):
            assert abs(stats[key] - mpc.stats[key]) <= 2, key
        assert stats["soft_fallback"] > 0  # the fallback path ran in the batch too
    assert np.all(policy.cpu_s > 0)


def test_stacked_barrier_evaluates_each_run_at_its_own_centre() -> None:
    barriers = [Barrier((1.0, 0.4)), Barrier((0.9, 0.5))]
    q = np.random.default_rng(3).uniform(-1.5, 1.5, size=(2 * 4, 3))
    h, grad = stacked_barrier(barriers, 4).value_and_gradient(q)
    for i, barrier in enumerate(barriers):
        rows = slice(4 * i, 4 * i + 4)
        h_i, grad_i = barrier.value_and_gradient(q[rows])
        np.testing.assert_array_equal(h[rows], h_i)
        np.testing.assert_array_equal(grad[rows], grad_i)
    with pytest.raises(ControllerError, match="radius"):
        stacked_barrier([Barrier((1.0, 0.4)), Barrier((1.0, 0.4), radius=0.2)], 4)


def test_batched_mpc_refuses_another_number_of_runs(scenario) -> None:
    policy = MPC.batched(make_mpc(), 2)
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, 0.01)
    with pytest.raises(ControllerError, match="2 runs"):
        lockstep(scenario, policy, [scenario.realize(s) for s in SEEDS], traj)


@pytest.mark.slow
def test_a_200_run_campaign_equals_the_single_proxqp_mpc() -> None:
    """Table V's campaign of `mpc`: the batched QPs against 200 single ProxQP MPCs, run by run.

    Tolerance: ProxQP's own error (its plans are up to ~1e-4 rad/s off the exact ones the batch
    finds). Measured over the 200 runs: RMSE 1.7e-5 relative at most (3e-4 mm; typically 5e-9),
    min h 9.5e-9 m at most; the same runs fail.
    """
    from testbed.runner.batched import batch_metrics
    from testbed.study.frontier.ideal import campaign_seeds

    scenario = SCENARIOS.get("paper")
    seeds = campaign_seeds(scenario, 200)
    batched = batch_metrics(scenario, make_mpc(), seeds)
    single = batch_metrics(scenario, make_mpc(), seeds, vectorize=False)
    rmse = np.array([[b["rmse_m"], s["rmse_m"]] for b, s in zip(batched, single, strict=True)])
    min_h = np.array([[b["min_h_m"], s["min_h_m"]] for b, s in zip(batched, single, strict=True)])
    d_rmse = np.abs(rmse[:, 0] - rmse[:, 1]) / rmse[:, 1]
    d_min_h = np.abs(min_h[:, 0] - min_h[:, 1])
    print(f"200 runs: RMSE {d_rmse.max():.1e} relative, min h {d_min_h.max():.1e} m at most")
    assert [b.get("failure") for b in batched] == [s.get("failure") for s in single]
    assert d_rmse.max() < 5e-5 and np.median(d_rmse) < 1e-7 and d_min_h.max() < 1e-7
    assert np.mean(rmse[:, 0]) == pytest.approx(np.mean(rmse[:, 1]), rel=1e-6)
