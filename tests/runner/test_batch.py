"""Batched lockstep runner: equal to the single runner, run for run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import shortened
from controllers.baselines import ComputedTorque, VelocityPD
from controllers.lti.executor import LTIController
from controllers.lti.spec import LTISpec
from controllers.measurements import safety_signal, safety_signals
from testbed.arm.model import NominalArm
from testbed.runner import simulate
from testbed.runner.batched import has_batched, run_batch
from testbed.scenarios import Scenario

SEEDS = (0, 1, 2, 7)
#: Activation of the test LTI's safety signal [m] (within the h range of ``_scenario``).
ACTIVATION_M = 0.145
#: Metrics that are wall time, not physics.
CPU_KEYS = ("cpu_ms_mean", "cpu_ms_p95", "cpu_ms_max")


def _scenario(duration: float = 0.6) -> Scenario:
    """`paper` (mass/inertia samples, noise, obstacle error) with the disturbance moved early."""
    base = shortened("paper", duration)
    return dataclasses.replace(
        base, disturbance=dataclasses.replace(base.disturbance, start_s=0.1, end_s=0.3)
    )


def _lti(order: int = 30, seed: int = 0, inputs: tuple[str, ...] = (
        "tracking_error", "reference_velocity"), activation_m: float = 0.05) -> LTISpec:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(order, order))
    a *= 0.95 / np.max(np.abs(np.linalg.eigvals(a)))
    p = {"tracking_error": 3, "reference_velocity": 3, "barrier_h": 1, "safety_signal": 3}
    width = sum(p[g] for g in inputs)
    d = np.zeros((3, width))
    d[:, :3] = 20 * np.eye(3)
    return LTISpec(A=a, B=1e-3 * rng.normal(size=(order, width)),
                   C=1e-3 * rng.normal(size=(3, order)), D=d, dt=1e-3, name="lti_test",
                   command_level="velocity", inputs=inputs, feedforward="reference_velocity",
                   input_params={"safety_signal": {"activation_m": activation_m}})


def _compare(batched, single, *, exact: bool) -> None:
    tol = {"rtol": 0.0, "atol": 0.0} if exact else {"rtol": 1e-12, "atol": 1e-12}
    for b, s in zip(batched, single, strict=True):
        assert b.seed == s.seed and b.failure == s.failure
        for name in ("t", "q", "qdot", "q_measured", "u", "p_e", "h"):
            np.testing.assert_allclose(getattr(b.log, name), getattr(s.log, name), **tol)
        # tau = servo gain * (u - qdot): a 1e-12 command difference shows times the gain.
        scale = float(np.max(NominalArm().servo_gain)) * max(1.0, float(np.max(np.abs(s.log.u))))
        np.testing.assert_allclose(b.log.tau, s.log.tau, rtol=0, atol=tol["atol"] * scale)
        for name in ("safety_active", "mpc_qp"):  # the diagnostics, flag for flag
            got, want = getattr(b.log, name), getattr(s.log, name)
            assert (got is None) == (want is None), name
            if want is not None:
                np.testing.assert_array_equal(got, want, err_msg=name)
        assert b.log.safety_kind == s.log.safety_kind
        assert set(b.metrics) == set(s.metrics)
        for key, value in s.metrics.items():
            if key in CPU_KEYS:
                continue
            if isinstance(value, float) and not exact:
                assert b.metrics[key] == pytest.approx(value, rel=1e-10, abs=1e-12), key
            else:
                assert b.metrics[key] == value, key


@pytest.mark.parametrize("make", [VelocityPD, ComputedTorque], ids=["pd", "ctc"])
def test_baselines_batched_equal_single_bit_for_bit(make) -> None:
    scenario = _scenario()
    assert has_batched(make())
    batched = run_batch(scenario, make(), SEEDS)
    _compare(batched, [simulate(scenario, make(), s) for s in SEEDS], exact=True)
    # The realizations really differ: the plants and the noise are the seeds'.
    assert len({r.metrics["rmse_m"] for r in batched}) == len(SEEDS)


@pytest.mark.parametrize(
    "inputs", [("tracking_error", "reference_velocity"),
               ("tracking_error", "barrier_h", "safety_signal")],
    ids=["linear", "nonlinear-groups"],
)
def test_lti_batched_equals_single(inputs) -> None:
    # h runs 0.134-0.153 m on this stretch: the safety signal is on for part of it
    spec = _lti(inputs=inputs, activation_m=ACTIVATION_M)
    scenario = _scenario()
    batched = run_batch(scenario, LTIController(spec), SEEDS)
    single = [simulate(scenario, LTIController(spec), s) for s in SEEDS]
    _compare(batched, single, exact=False)
    if "safety_signal" not in inputs:
        assert all(r.log.safety_active is None for r in batched)
        return
    for run in single:  # safety_active: the signal at the measured q and believed obstacle
        belief = tuple(float(v) for v in run.realization.obstacle_belief)
        ring = run.scenario.obstacle.radius + run.scenario.obstacle.safety_distance
        on = [any(x != 0.0 for x in safety_signal(q, belief, ring, ACTIVATION_M)[:3])
              for q in run.log.q_measured]
        np.testing.assert_array_equal(run.log.safety_active, on)
    assert any(r.log.safety_active.any() for r in single)
    assert not all(r.log.safety_active.all() for r in single)


def test_looped_policy_is_bit_exact() -> None:
    """Without vectorization (N copies in a loop) the physics batch alone is exact."""
    spec, scenario = _lti(order=8), _scenario(0.4)
    batched = run_batch(scenario, LTIController(spec), SEEDS[:3], vectorize=False)
    _compare(batched, [simulate(scenario, LTIController(spec), s) for s in SEEDS[:3]],
             exact=True)


def test_divergence_is_recorded_like_the_single_runner() -> None:
    """Positive velocity feedback at torque level runs away; both runners stop alike."""
    gain = np.zeros((3, 3))
    gain[:, :] = 50 * np.eye(3)
    spec = LTISpec(A=np.zeros((0, 0)), B=np.zeros((0, 3)), C=np.zeros((3, 0)), D=gain,
                   dt=1e-3, name="runaway", command_level="torque", inputs=("joint_velocity",))
    scenario = dataclasses.replace(_scenario(1.5), actuation=dataclasses.replace(
        _scenario().actuation, saturate=False))
    batched = run_batch(scenario, LTIController(spec), SEEDS[:2])
    single = [simulate(scenario, LTIController(spec), s) for s in SEEDS[:2]]
    assert all(s.diverged and "runaway" in str(s.failure) for s in single)
    _compare(batched, single, exact=False)
    assert [len(b.log.t) for b in batched] == [len(s.log.t) for s in single]


def test_safety_signals_match_the_scalar_form() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.5, 1.5, size=(64, 3))
    centres = rng.uniform(0.4, 1.0, size=(64, 2))
    got = safety_signals(q, centres, 0.1, 0.8)
    want = np.array([safety_signal(qi, tuple(c), 0.1, 0.8)[:3] for qi, c in zip(q, centres,
                                                                                 strict=True)])
    assert np.any(got != 0) and np.any(np.all(got == 0, axis=1))  # both branches exercised
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_no_seeds_gives_no_results() -> None:
    assert run_batch(_scenario(), VelocityPD(), []) == []


def test_the_reference_governor_batched_equals_single() -> None:
    """``mu_proj``: one projected reference per run (its believed obstacle), in lockstep."""
    from controllers.registry import make_controller
    from controllers.safety.governor import BatchedGovernor
    from testbed.runner.batched import batched_policy

    scenario = shortened("paper", 2.2)  # through the obstacle arc: the projections differ
    design = make_controller("mu_proj@0.02")
    assert isinstance(batched_policy(design, 3), BatchedGovernor)
    batched = run_batch(scenario, design, SEEDS[:3])
    _compare(batched, [simulate(scenario, make_controller("mu_proj@0.02"), s)
                       for s in SEEDS[:3]], exact=False)
    assert len({round(r.metrics["min_h_m"], 9) for r in batched}) == 3
