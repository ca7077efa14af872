"""The CBF filter for N runs in lockstep: the vectorized exact projection and the closed loop.

The batched filter uses the exact projection only; the single filter returns the ProxQP answer
when it agrees with the exact one within ``tol`` = 1e-6 rad/s (ProxQP runs at eps_abs = 1e-9,
so the measured gap is ~3e-9). The closed-loop comparisons therefore allow the single filter's
own per-step tolerance on the commands, and a state bound set from the measured propagation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import testbed.runner.batched as runner_batched
from conftest import kkt_residual
from controllers.base import ControllerContext
from controllers.baselines import VelocityPD
from controllers.batched import BatchedPD, LoopedPolicy, has_batched
from controllers.lti.batched import BatchedLTI
from controllers.registry import make_mu_cbf, make_pd_cbf
from controllers.safety.cbf.batched import BatchedCBF, project_halfspace_box_batch
from controllers.safety.cbf.filter import DEFAULT_TOLERANCE, CBFFilter, project_halfspace_box
from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.model import NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.runner import run_batch, simulate
from testbed.scenarios import SCENARIOS

#: `paper` cut to 2.5 s: the reference crosses the believed obstacle ring near t = 1.5-2.5 s.
PAPER_SHORT = dataclasses.replace(SCENARIOS.get("paper"), duration_s=2.5,
                                  settle_window_s=(0.0, 2.5))
SEEDS = (0, 1, 2, 3)
#: Closed-loop bound on q [rad], h and p_e [m] and the metrics: measured 5e-11 (q) and 4e-11 (h)
#: on PAPER_SHORT (8 seeds). The per-step command gap (<= 1e-6 by the single filter's check,
#: measured 2.4e-9) moves q by about dt * gap per step and the feedback contracts it: 200x room.
STATE_ATOL = 1e-8
#: The same for qdot [rad/s]: measured 1.9e-9 (the servo follows u within a few periods).
QDOT_ATOL = 1e-6




def _cases(n: int, seed: int):
    """Random problems: per-run boxes, some zero normal components, b over a wide range."""
    rng = np.random.default_rng(seed)
    u_nom = rng.uniform(-2.0, 2.0, (n, 3))
    a = rng.normal(size=(n, 3))
    a[rng.random((n, 3)) < 0.15] = 0.0
    b = rng.uniform(-1.0, 2.5, n)
    lo, hi = -rng.uniform(0.1, 1.5, (n, 3)), rng.uniform(0.1, 1.5, (n, 3))
    return u_nom, a, b, lo, hi


def test_vectorized_projection_equals_the_single_projection_run_by_run() -> None:
    u_nom, a, b, lo, hi = _cases(3000, seed=4)
    u, lam, feasible = project_halfspace_box_batch(u_nom, a, b, lo, hi)
    kinds = {"inactive": 0, "active": 0, "box_active": 0, "infeasible": 0}
    for i in range(len(b)):
        one = project_halfspace_box(u_nom[i], a[i], b[i], lo[i], hi[i])
        assert feasible[i] == one.feasible
        np.testing.assert_allclose(u[i], one.u, rtol=0, atol=1e-12)
        if not one.feasible:
            kinds["infeasible"] += 1
            assert lam[i] == np.inf and a[i] @ u[i] < b[i]
            continue
        assert lam[i] == pytest.approx(one.multiplier, rel=1e-10, abs=1e-14)
        assert kkt_residual(u[i], u_nom[i], a[i], b[i], lo[i], hi[i]) < 1e-9
        if one.multiplier == 0:
            kinds["inactive"] += 1
        elif np.any((u[i] == lo[i]) | (u[i] == hi[i])):
            kinds["box_active"] += 1  # the half-space and a box face bind together
        else:
            kinds["active"] += 1
    assert min(kinds.values()) > 100, kinds  # every regime was exercised


def test_vectorized_projection_handles_known_cases_exactly() -> None:
    lo, hi = -np.ones((3, 3)), np.ones((3, 3))
    u_nom = np.array([[0.2, 0.5, -2.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    a = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    b = np.array([2.0, 0.5, -1.0])
    u, lam, feasible = project_halfspace_box_batch(u_nom, a, b, lo, hi)
    np.testing.assert_array_equal(feasible, [False, True, True])
    np.testing.assert_array_equal(u[0], [1.0, 0.5, -1.0])  # max a.u, the rest clip(u_nom)
    np.testing.assert_allclose(u[1], [0.5, 0.0, 0.0], atol=1e-15)  # moved along a to a.u = b
    assert lam[1] == pytest.approx(0.5)
    np.testing.assert_array_equal(u[2], u_nom[2])  # already safe: untouched, lam = 0
    assert lam[0] == np.inf and lam[2] == 0.0


def _contexts(q: np.ndarray, rng: np.random.Generator) -> list[ControllerContext]:
    """One context per run, its believed obstacle 0.19-0.26 m from the end-effector at q."""
    scenario = SCENARIOS.get("nominal")
    ref = sample_trajectory(scenario.path, 1e-3, 0.01)
    angle = rng.uniform(0.0, 2 * np.pi, len(q))
    dist = rng.uniform(0.195, 0.3, len(q))  # h from -0.005 to 0.1 m (ring radius 0.2 m)
    centres = forward_kinematics(q) + dist[:, None] * np.stack([np.cos(angle), np.sin(angle)], 1)
    return [ControllerContext(
        dt=1e-3, reference=ref, nominal=NominalArm(), barrier=Barrier((float(x), float(y))),
        torque_limits=np.array([60.0, 40.0, 20.0]), velocity_limits=np.full(3, 3.0),
    ) for x, y in centres]


@pytest.mark.parametrize("torque_aware", [False, True])
def test_batched_filter_equals_the_single_filter_with_per_run_obstacles(torque_aware) -> None:
    n = 400
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.5, 1.2, (n, 3))
    contexts = _contexts(q, rng)
    policy = CBFFilter(VelocityPD(), torque_aware=torque_aware).batched(n)
    policy.reset(contexts)
    u_nom = rng.uniform(-1.0, 1.0, (n, 3))
    qdot = np.clip(u_nom, -3.0, 3.0) + rng.uniform(-0.1, 0.1, (n, 3))  # a servo near u_nom
    u = policy.filter(u_nom.copy(), q, qdot)
    singles = []
    for i, ctx in enumerate(contexts):
        one = CBFFilter(VelocityPD(), torque_aware=torque_aware)
        one.reset(ctx)
        h, a = ctx.barrier.value_and_gradient(q[i])
        lo, hi = one.box(qdot[i])
        exact = project_halfspace_box(u_nom[i], a, -20.0 * (h - 0.01), lo, hi)
        np.testing.assert_allclose(u[i], exact.u, rtol=0, atol=1e-12)  # same h, a, b, box
        np.testing.assert_allclose(u[i], one.filter(u_nom[i], q[i], qdot[i]), rtol=0,
                                   atol=DEFAULT_TOLERANCE)
        singles.append(one.stats)
    for key in ("active", "infeasible"):
        assert list(policy.stats[key]) == [getattr(s, key) for s in singles], key
    flags = np.zeros((n, 1), dtype=bool)
    policy.diagnose(flags)  # this step's safety_active: the runs whose constraint bound
    np.testing.assert_array_equal(flags[:, 0], policy.stats["active"] == 1)
    active, infeasible = policy.stats["active"].sum(), policy.stats["infeasible"].sum()
    assert active < n - 50  # many runs pass through unchanged
    # Many exact projections; the torque box (+-0.06..0.13 rad/s) is so small that it leaves
    # most constrained runs infeasible (max over the box of a . u < b).
    assert active - infeasible > (10 if torque_aware else 50)
    assert (infeasible > 10) if torque_aware else (infeasible == 0)


def _run_both(make, seeds, monkeypatch):
    """run_batch (with the policy it built captured) and simulate, seed by seed."""
    built = []
    original = runner_batched.batched_policy
    monkeypatch.setattr(runner_batched, "batched_policy",
                        lambda *a, **k: built.append(original(*a, **k)) or built[-1])
    batched = run_batch(PAPER_SHORT, make(), seeds, nthread=1)
    singles = []
    for seed in seeds:
        filt = make()
        singles.append((simulate(PAPER_SHORT, filt, seed), filt.stats.as_dict()))
    return batched, singles, built[0]


def _compare_closed_loop(batched, singles, policy) -> None:
    assert isinstance(policy, BatchedCBF)
    for i, (b, (s, stats)) in enumerate(zip(batched, singles, strict=True)):
        assert b.seed == s.seed and b.failure == s.failure and not s.diverged
        assert stats["active"] > 500 and stats["disagreements"] == 0  # the filter worked
        # Commands: within the single filter's own QP-vs-exact tolerance, every step.
        np.testing.assert_allclose(b.log.u, s.log.u, rtol=0, atol=DEFAULT_TOLERANCE)
        for name in ("q", "qdot", "h", "p_e"):
            atol = QDOT_ATOL if name == "qdot" else STATE_ATOL
            np.testing.assert_allclose(getattr(b.log, name), getattr(s.log, name), rtol=0,
                                       atol=atol, err_msg=name)
        for key in ("min_h_m", "rmse_m", "max_error_m", "min_clearance_m"):
            assert b.metrics[key] == pytest.approx(s.metrics[key], abs=STATE_ATOL), key
        for key in ("collision", "safety_violation"):
            assert b.metrics[key] == s.metrics[key], key
        # the logged diagnostics: each step's flag, summing to the filter's own count
        np.testing.assert_array_equal(b.log.safety_active, s.log.safety_active)
        assert int(s.log.safety_active.sum()) == stats["active"]
        assert b.log.safety_kind == s.log.safety_kind == "CBF constraint binding"
        mine = policy.run_stats(i)
        assert mine["steps"] == stats["steps"]
        assert mine["active"] == stats["active"] and mine["infeasible"] == stats["infeasible"]
        assert mine["correction_max"] == pytest.approx(stats["correction_max"], abs=1e-6)
        assert mine["correction_mean"] == pytest.approx(stats["correction_mean"], abs=1e-6)


def test_pd_cbf_batched_equals_single_runs_on_paper(monkeypatch) -> None:
    batched, singles, policy = _run_both(make_pd_cbf, SEEDS, monkeypatch)
    assert isinstance(policy.nominal, BatchedPD)
    _compare_closed_loop(batched, singles, policy)


@pytest.mark.shipped("mu.npz")
def test_mu_cbf_batched_equals_single_runs_on_paper(monkeypatch) -> None:
    assert has_batched(make_mu_cbf())
    batched, singles, policy = _run_both(make_mu_cbf, SEEDS[:3], monkeypatch)
    assert isinstance(policy.nominal, BatchedLTI)
    _compare_closed_loop(batched, singles, policy)


def test_vectorized_form_is_offered_and_verification_mode_stays_looped() -> None:
    assert has_batched(make_pd_cbf())
    assert isinstance(make_pd_cbf().batched(3), BatchedCBF)
    assert isinstance(CBFFilter(VelocityPD(), always_solve=True).batched(3), LoopedPolicy)


def test_batched_barrier_uses_each_runs_believed_obstacle() -> None:
    rng = np.random.default_rng(6)
    q = rng.uniform(-0.5, 1.2, (50, 3))
    contexts = _contexts(q + 0.3, rng)  # obstacles placed away from q itself
    policy = make_pd_cbf().batched(50)
    policy.reset(contexts)
    h, a = policy._barrier.value_and_gradient(q)
    for i, ctx in enumerate(contexts):
        h1, a1 = ctx.barrier.value_and_gradient(q[i])
        assert h[i] == pytest.approx(h1, abs=1e-14)
        np.testing.assert_allclose(a[i], a1, atol=1e-14)
        p = forward_kinematics(q[i])
        assert h1 == pytest.approx(np.hypot(*(p - ctx.barrier.centre)) - 0.2, abs=1e-12)
