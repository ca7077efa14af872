"""The batched MPC (N runs in lockstep) equals the single MPC run by run, to solver tolerance."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shortened
from controllers.batched import batched_policy, has_batched
from controllers.mpc.batched import BatchedMPC, stacked_barrier
from controllers.mpc.controller import MPC
from controllers.registry import make_mpc
from testbed.arm.kinematics import Barrier
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.errors import ControllerError
from testbed.runner import run_batch, simulate
from testbed.runner.loop import lockstep

SEEDS = (0, 1, 2, 3)
#: 2.5 s of `paper`: the obstacle arc (~1.5-2.5 s) is inside, so the obstacle rows are active
#: and every seed has soft-QP fallbacks.
DURATION_S = 2.5
#: Tolerances, ~10x the spread of two *single* runs of one seed (ProxQP stops at eps_abs 1e-7,
#: and rounding-level differences, e.g. of its memory alignment, move its iterates by up to
#: that). Measured on 16 seeds of this scenario, batch vs single (single vs single): command
#: 2.4e-7 (5.6e-7) rad/s, q 2.9e-10 (6.7e-10) rad, servo torque 1.2e-4 (6.2e-4) N m, metrics
#: 4e-9 (3e-8) relative.
U_ATOL, Q_ATOL, TAU_ATOL, METRIC_RTOL = 5e-6, 1e-8, 5e-3, 1e-6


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


def test_run_batch_equals_simulate_run_by_run(scenario, singles) -> None:
    batch = run_batch(scenario, make_mpc(), SEEDS)
    for (_, single), result in zip(singles, batch, strict=True):
        assert result.seed == single.seed and not result.diverged
        assert len(result.log.t) == len(single.log.t)
        np.testing.assert_allclose(result.log.u, single.log.u, rtol=0, atol=U_ATOL)
        np.testing.assert_allclose(result.log.q, single.log.q, rtol=0, atol=Q_ATOL)
        np.testing.assert_allclose(result.log.tau, single.log.tau, rtol=0, atol=TAU_ATOL)
        for key, value in single.metrics.items():
            if key.startswith("cpu_"):
                continue
            if isinstance(value, float):
                assert result.metrics[key] == pytest.approx(value, rel=METRIC_RTOL,
                                                            abs=1e-12), key
            else:
                assert result.metrics[key] == value, key
        # The obstacle rows were active: the MPC rode its margin d_m.
        assert single.metrics["min_h_m"] < 0.02
        # Each run's diagnostics are its own MPC's, step for step (measured: no step differs).
        for key in ("safety_active", "mpc_qp"):
            np.testing.assert_array_equal(getattr(result.log, key), getattr(single.log, key))
        assert result.log.safety_kind == single.log.safety_kind


def test_batched_solver_counts_per_run_equal_the_single_runs(scenario, singles) -> None:
    policy = batched_policy(make_mpc(), len(SEEDS))
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    batch = lockstep(scenario, policy, [scenario.realize(s) for s in SEEDS], traj)
    assert isinstance(policy, BatchedMPC)
    steps = round(DURATION_S / CONTROL_PERIOD_S)
    for (mpc, _), stats, run in zip(singles, policy.stats, batch, strict=True):
        # the logged shortcut flags are the run's own solver counts
        assert int(run.log.mpc_qp.sum()) == stats["steps"] - stats["unconstrained"]
        print({k: stats[k] for k in ("solved", "soft_fallback", "shift_fallback",
                                     "iterations_mean")})
        assert stats["steps"] == steps
        for key in ("solved", "not_solved", "soft_fallback", "shift_fallback"):
            assert stats[key] == mpc.stats[key], key
        assert stats["soft_fallback"] > 0  # the fallback path ran in the batch too
        # Iteration counts move where rounding changes when ProxQP stops: between two
        # processes (and two batches of one) seed 1's total was 12941-13233 (measured), 2.3 %.
        assert stats["iterations_total"] == pytest.approx(mpc.stats["iterations_total"],
                                                          rel=0.05)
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
