"""The batched dual active-set QP solver equals a tight ProxQP, run by run, and is deterministic.

Tolerances (stated once): a CONVERGED run's x is within ``X_RTOL`` = 1e-6 (relative to
max(1, |x_ref|)) of ProxQP's solution at eps_abs = 1e-12 (measured: below 1e-9 on every QP
here); its own KKT residuals are at rounding level: rows violated by at most
``active_set.PRIMAL_TOL`` = 1e-9, stationarity |H x + g + C^T z| <= ``KKT_TOL`` = 1e-8 relative
to max(1, |g|), multipliers with their signs and zero off the rows they hold.
"""

from __future__ import annotations

import numpy as np
import pytest
from proxsuite import proxqp

from conftest import shortened
from controllers.mpc import active_set, hard_qps
from controllers.mpc.active_set import CONVERGED, INFEASIBLE, NOT_CONVERGED, factor, solve
from controllers.registry import make_mpc
from testbed.runner import run_batch

X_RTOL, KKT_TOL = 1e-6, 1e-8
N, M_SHARED, M_OBS = 15, 27, 20


def tight_proxqp(hess, g, cmat, lower, upper):
    """ProxQP's solution at eps_abs = 1e-12, cold, and whether it solved."""
    qp = proxqp.dense.QP(hess.shape[0], 0, cmat.shape[0], False, proxqp.dense.HessianType.Dense)
    qp.settings.eps_abs, qp.settings.eps_rel = 1e-12, 0.0
    qp.settings.max_iter, qp.settings.max_iter_in = 1000, 100  # bounded on infeasible QPs
    qp.settings.verbose = False
    qp.init(hess, g, None, None, cmat, lower, upper)
    qp.solve()
    return qp.results.x.copy(), qp.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED


def assert_kkt(hess, g, cmat, lower, upper, x, z):
    """One run's x, z satisfy the KKT conditions to rounding (ProxQP's signs for z)."""
    r = cmat @ x
    assert np.all(r >= lower - active_set.PRIMAL_TOL) and np.all(r <= upper + active_set.PRIMAL_TOL)
    stat = hess @ x + g + cmat.T @ z
    assert np.max(np.abs(stat)) <= KKT_TOL * max(1.0, np.max(np.abs(g)))
    at_lower, at_upper = np.abs(r - lower) <= 1e-9, np.abs(r - upper) <= 1e-9
    assert np.all(z[z < 0] <= 0) and np.all(at_lower[z < 0]) and np.all(at_upper[z > 0])


def random_qps(rng, b, degenerate=False):
    """B feasible QPs of the MPC's shape: 15 inputs, 27 shared box-like rows, 20 unit rows."""
    q, _ = np.linalg.qr(rng.normal(size=(N, N)))
    hess = q @ np.diag(rng.uniform(1.0, 30.0, N)) @ q.T
    shared = np.vstack([np.eye(N), np.eye(N)[3:]])
    obs = rng.normal(size=(b, M_OBS, N))
    if degenerate:  # a duplicated row, a near-parallel chain, and the chain ends parallel
        obs[:, 1] = obs[:, 0]
        obs[:, 2:8] = obs[:, 2:3] + 1e-3 * rng.normal(size=(b, 6, N))
    obs /= np.linalg.norm(obs, axis=2, keepdims=True)
    cmat = np.concatenate([np.broadcast_to(shared, (b, M_SHARED, N)), obs], axis=1)
    x_in = rng.uniform(-0.5, 0.5, (b, N))  # a feasible point
    width = rng.uniform(0.3, 1.0, (b, M_SHARED))
    margin = rng.uniform(0.0, 0.2, (b, M_OBS))
    lower = np.concatenate([-width, np.einsum("bjn,bn->bj", obs, x_in) - margin], axis=1)
    upper = np.concatenate([width, np.full((b, M_OBS), 1e3)], axis=1)
    lower[:, :M_SHARED] = np.minimum(lower[:, :M_SHARED], x_in[:, np.r_[0:N, 3:N]] - 1e-3)
    upper[:, :M_SHARED] = np.maximum(upper[:, :M_SHARED], x_in[:, np.r_[0:N, 3:N]] + 1e-3)
    g = -(rng.uniform(-3.0, 3.0, (b, N)) @ hess)  # optima outside the box: rows bind
    return hess, g, cmat, lower, upper


@pytest.mark.parametrize("degenerate", [False, True])
def test_random_feasible_qps_equal_a_tight_proxqp(degenerate) -> None:
    rng = np.random.default_rng(7 + degenerate)
    hess, g, cmat, lower, upper = random_qps(rng, 40, degenerate)
    sol = solve(factor(hess), g, cmat, lower, upper, np.zeros(lower.shape, dtype=np.int8),
                tail_iter=active_set.MAX_ITER)
    assert np.all(sol.status == CONVERGED)
    held = np.count_nonzero(sol.side, axis=1)
    assert held.mean() >= 3 and held.max() >= 5  # active rows included
    for i in range(len(g)):
        x_ref, ok = tight_proxqp(hess, g[i], cmat[i], lower[i], upper[i])
        assert ok
        assert np.max(np.abs(sol.x[i] - x_ref)) <= X_RTOL * max(1.0, np.max(np.abs(x_ref)))
        assert_kkt(hess, g[i], cmat[i], lower[i], upper[i], sol.x[i], sol.z[i])


def test_infeasible_and_singular_warm_starts_are_handled() -> None:
    rng = np.random.default_rng(3)
    hess, g, cmat, lower, upper = random_qps(rng, 6, degenerate=True)
    row = M_SHARED + 5
    cmat[:3, row + 1] = -cmat[:3, row]  # c x >= l and -c x >= -(l - 1): no x
    lower[:3, row], lower[:3, row + 1] = 1.0, -lower[:3, row] + 1.0
    side = np.zeros(lower.shape, dtype=np.int8)
    side[3:, [M_SHARED, M_SHARED + 1]] = -1  # a warm W with two identical rows: singular
    sol = solve(factor(hess), g, cmat, lower, upper, side, tail_iter=active_set.MAX_ITER)
    assert np.all(sol.status[:3] == INFEASIBLE)
    for i in range(3):
        assert not tight_proxqp(hess, g[i], cmat[i], lower[i], upper[i])[1]
    assert np.all(sol.status[3:] == CONVERGED)
    for i in range(3, 6):
        assert_kkt(hess, g[i], cmat[i], lower[i], upper[i], sol.x[i], sol.z[i])


def test_an_iteration_cap_is_reported_not_converged() -> None:
    hess, g, cmat, lower, upper = random_qps(np.random.default_rng(5), 8)
    sol = solve(factor(hess), g, cmat, lower, upper, np.zeros(lower.shape, dtype=np.int8),
                max_iter=2)
    assert np.any(sol.status == NOT_CONVERGED) and np.all(sol.iterations <= 2)


@pytest.fixture(scope="module")
def captured():
    """Every 5th step's batch of hard QPs of 3 `paper` runs through the obstacle arc."""
    calls = []

    def capture(linv, g, cmat, lower, upper, side, **kwargs):
        sol = solve(linv, g, cmat, lower, upper, side, **kwargs)
        calls.append(tuple(np.array(v) for v in (linv, g, cmat, lower, upper, side))
                     + (sol,))
        return sol

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(hard_qps, "solve", capture)
        run_batch(shortened("paper", 2.2), make_mpc(), (0, 1, 2), keep_logs=False)
    return calls


def test_qps_of_real_mpc_steps_equal_a_tight_proxqp(captured) -> None:
    checked = infeasible = 0
    for linv, g, cmat, lower, upper, _, sol in captured[::4]:
        lmat = np.linalg.inv(linv)
        hess = lmat @ lmat.T
        for i in range(0, len(g), 4):  # a sample: the tight ProxQP solves are the slow part
            if sol.status[i] == INFEASIBLE and infeasible < 3:  # ProxQP is slow to give up
                assert not tight_proxqp(hess, g[i], cmat[i], lower[i], upper[i])[1]
                infeasible += 1
            elif sol.status[i] == CONVERGED:
                x_ref, ok = tight_proxqp(hess, g[i], cmat[i], lower[i], upper[i])
                assert ok
                tol = X_RTOL * max(1.0, np.max(np.abs(x_ref)))
                assert np.max(np.abs(sol.x[i] - x_ref)) <= tol
                assert_kkt(hess, g[i], cmat[i], lower[i], upper[i], sol.x[i], sol.z[i])
                checked += 1
    assert checked > 20 and infeasible > 0
    held = [np.count_nonzero(s.side[s.status == CONVERGED], axis=1) for *_, s in captured]
    assert np.concatenate(held).max() >= 3  # obstacle rows (and input rows) active


def test_warm_start_reduces_iterations(captured) -> None:
    """The same QPs, warm (last step's W) and cold: same solutions, far fewer iterations."""
    warm_its, cold_its = [], []
    for linv, g, cmat, lower, upper, side, _ in captured[::2]:
        warm = solve(linv, g, cmat, lower, upper, side, tail_iter=active_set.MAX_ITER)
        cold = solve(linv, g, cmat, lower, upper, np.zeros_like(side),
                     tail_iter=active_set.MAX_ITER)
        both = (warm.status == CONVERGED) & (cold.status == CONVERGED)
        np.testing.assert_allclose(warm.x[both], cold.x[both], rtol=0, atol=1e-9)
        warm_its.append(warm.iterations[both])
        cold_its.append(cold.iterations[both])
    warm_mean, cold_mean = np.concatenate(warm_its).mean(), np.concatenate(cold_its).mean()
    print(f"iterations per QP: warm {warm_mean:.2f}, cold {cold_mean:.2f}")
    assert warm_mean < 0.75 * cold_mean  # measured 4.0 against 6.6 (the warm solves counted)


def test_the_solver_is_deterministic_and_each_run_its_own(captured) -> None:
    linv, g, cmat, lower, upper, side, _ = max(captured, key=lambda c: len(c[1]))
    first = solve(linv, g, cmat, lower, upper, side)
    again = solve(linv, g, cmat, lower, upper, side)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)  # bit for bit
    order = np.arange(len(g))[::-1]
    flipped = solve(linv, g[order], cmat[order], lower[order], upper[order], side[order],
                    tail_iter=active_set.MAX_ITER)
    alone = solve(linv, g, cmat, lower, upper, side, tail_iter=active_set.MAX_ITER)
    np.testing.assert_array_equal(flipped.status[order], alone.status)
    np.testing.assert_allclose(flipped.x[order], alone.x, rtol=0, atol=1e-12)
