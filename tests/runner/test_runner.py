"""The closed loop: determinism, nominal-model isolation, CTC on nominal, divergence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import shortened
from controllers.base import Controller, ControllerContext, Observation
from controllers.baselines import ComputedTorque, VelocityPD
from testbed.runner import simulate
from testbed.runner.metrics import REQUIRED_KEYS, settling_time
from testbed.scenarios import SCENARIOS


def test_same_seed_gives_identical_trajectory() -> None:
    scenario = shortened("paper", 1.5)
    a = simulate(scenario, VelocityPD(), seed=11)
    b = simulate(scenario, VelocityPD(), seed=11)
    c = simulate(scenario, VelocityPD(), seed=12)
    for field in ("q", "qdot", "u", "tau", "h"):
        np.testing.assert_array_equal(getattr(a.log, field), getattr(b.log, field))
    assert not np.array_equal(a.log.q, c.log.q)
    assert a.metrics["rmse_m"] == b.metrics["rmse_m"]


class _Spy(Controller):
    """Records what the runner hands a controller."""

    name = "spy"
    command_level = "velocity"

    def reset(self, context: ControllerContext) -> None:
        self.context = context

    def step(self, obs: Observation) -> np.ndarray:
        return obs.qdot_d + 20.0 * (obs.q_d - obs.q)


def test_controller_sees_nominal_model_and_belief_not_the_truth() -> None:
    scenario = dataclasses.replace(
        shortened("paper", 0.2),
        obstacle=dataclasses.replace(SCENARIOS.get("paper").obstacle, belief_offset_m=(0.01, 0)),
    )
    spy = _Spy()
    result = simulate(scenario, spy, seed=3)
    real = result.realization
    assert real is not None and not np.allclose(real.mass_scale, 1.0)
    np.testing.assert_allclose(spy.context.nominal.masses(), 2.0)
    np.testing.assert_allclose(
        spy.context.nominal.inertias(), NominalArmReference.inertias(), rtol=1e-5
    )
    np.testing.assert_allclose(spy.context.barrier.centre, real.obstacle_belief)
    assert not np.allclose(spy.context.barrier.centre, real.obstacle_true)
    # The logged barrier uses the true obstacle.
    error = np.linalg.norm(real.obstacle_belief - real.obstacle_true)
    assert error > 0
    assert result.metrics["obstacle_belief_error_m"] == pytest.approx(error)


class NominalArmReference:
    """Table I inertias of the MJCF (solid rods of radius 0.025 m)."""

    @staticmethod
    def inertias() -> np.ndarray:
        r, m = 0.025, 2.0
        return np.array(
            [[m * r**2 / 2, m * (3 * r**2 + ell**2) / 12, m * (3 * r**2 + ell**2) / 12]
             for ell in (0.5, 0.4, 0.3)]
        )


def test_perturbation_changes_the_closed_loop() -> None:
    """Same seed stream, different plant: CTC (model-based) sees the mismatch."""
    nominal = simulate(shortened("nominal", 2.0), ComputedTorque(), seed=5)
    uncertain = simulate(shortened("uncertain", 2.0), ComputedTorque(), seed=5)
    assert not np.allclose(nominal.log.tau, uncertain.log.tau)
    assert uncertain.metrics["rmse_m"] != nominal.metrics["rmse_m"]


def test_ctc_tracks_nominal_and_enters_safety_zone() -> None:
    result = simulate(SCENARIOS.get("nominal"), ComputedTorque(), seed=0)
    m = result.metrics
    assert not m["diverged"]
    assert m["rmse_m"] < 1e-3  # sub-millimetre on the nominal plant
    assert m["min_h_m"] < 0  # no safety mechanism: the reference goes into the zone
    assert m["safety_violation"]
    assert m["min_h_m"] == pytest.approx(-SCENARIOS.get("nominal").obstacle.intrusion_m, abs=2e-3)
    assert all(key in m for key in REQUIRED_KEYS)


class _Blowup(Controller):
    name = "blowup"
    command_level = "torque"

    def reset(self, context: ControllerContext) -> None:
        pass

    def step(self, obs: Observation) -> np.ndarray:
        return np.full(3, np.nan) if obs.t > 0.1 else np.zeros(3)


class _Runaway(Controller):
    name = "runaway"
    command_level = "torque"

    def reset(self, context: ControllerContext) -> None:
        pass

    def step(self, obs: Observation) -> np.ndarray:
        return 20.0 * obs.qdot + np.array([20.0, 0.0, 0.0])  # positive velocity feedback


@pytest.mark.parametrize("controller,reason", [(_Blowup(), "BADCTRL|non-finite"),
                                                (_Runaway(), "runaway")])
def test_divergence_is_recorded_not_raised(controller: Controller, reason: str) -> None:
    scenario = dataclasses.replace(shortened("nominal", 1.0),
                                   actuation=SCENARIOS.get("nominal").actuation.__class__(
                                       saturate=False))
    result = simulate(scenario, controller, seed=0)
    assert result.diverged and result.metrics["diverged"]
    assert result.failure is not None
    import re

    assert re.search(reason, result.failure), result.failure
    assert len(result.log.t) < 1000


class _Kick(Controller):
    """A torque impulse far beyond what the integrator can take, from t = 0.300 s on."""

    name = "kick"
    command_level = "torque"

    def reset(self, context: ControllerContext) -> None:
        pass

    def step(self, obs: Observation) -> np.ndarray:
        return np.array([1e30, -1e30, 1e30]) if obs.k >= 300 else np.zeros(3)


def test_a_warned_run_keeps_its_steps_before_the_failure_and_the_true_time() -> None:
    """MuJoCo resets a bad-acceleration state; none of that reset state may reach the log."""
    scenario = dataclasses.replace(shortened("nominal", 1.0),
                                   actuation=SCENARIOS.get("nominal").actuation.__class__(
                                       saturate=False))
    result = simulate(scenario, _Kick(), seed=0)
    assert result.diverged and "MuJoCo warning" in result.failure, result.failure
    assert "t = 0.300 s" in result.failure, result.failure  # the step count, not the reset clock
    assert len(result.log.t) == 300  # every step before the kick, none after
    reference = simulate(scenario, VelocityPD(), seed=0)  # any controller: same start
    np.testing.assert_array_equal(result.log.t, reference.log.t[:300])
    assert np.all(np.abs(result.log.q - result.log.q_d) < 1e-2)  # no reset state (q = q0)
    assert result.metrics["max_error_m"] < 0.01 and not result.metrics["collision"]


class _Unstable(Controller):
    """Stable by itself, destabilizing in the loop: PD with the sign flipped (positive feedback
    of the error), saturated by the servo range, so the arm drives away without NaN."""

    name = "unstable"
    command_level = "velocity"

    def reset(self, context: ControllerContext) -> None:
        pass

    def step(self, obs: Observation) -> np.ndarray:
        return obs.qdot_d - 50.0 * (obs.q_d - obs.q)


def test_a_loop_that_stops_tracking_is_a_failed_unstable_run() -> None:
    from testbed.runner.divergence import UNSTABLE_ERROR_M

    result = simulate(shortened("nominal", 2.0), _Unstable(), seed=0)
    assert result.diverged and result.failure.startswith("unstable"), result.failure
    error = np.linalg.norm(result.log.p_e - result.log.p_ref, axis=-1)
    assert error[-1] > UNSTABLE_ERROR_M > error[-11]  # stopped at the first check above it
    assert len(result.log.t) < 2000


def test_an_empty_log_has_no_safety_verdict() -> None:
    """A run that failed in its first step says nothing about collisions (None, not False)."""
    from testbed.runner.log import RunLog
    from testbed.runner.metrics import compute_metrics

    shapes = {"t": (0,), "h": (0,), "clearance": (0,), "cpu_s": (0,), "p_e": (0, 2),
              "p_ref": (0, 2)}
    required = [f.name for f in dataclasses.fields(RunLog)
                if f.default is dataclasses.MISSING]  # the diagnostics have defaults
    empty = RunLog(**{f: np.zeros(shapes.get(f, (0, 3))) for f in required})
    m = compute_metrics(empty, SCENARIOS.get("nominal"), diverged=True)
    assert m["collision"] is None and m["safety_violation"] is None and m["rmse_m"] is None


def test_settling_time_definition() -> None:
    t = np.arange(0, 2.0, 1e-3)
    err = np.where(t < 0.5, 0.01, 0.001)
    assert settling_time(t, err, (0.0, 1.9), 0.003) == pytest.approx(0.5)
    assert settling_time(t, np.full_like(t, 0.001), (0.0, 1.9), 0.003) == 0.0
    assert settling_time(t, np.full_like(t, 0.01), (0.0, 1.9), 0.003) is None
    assert settling_time(t, err, (0.0, 5.0), 0.003) is None  # log ends before the window


def test_static_repulsive_law_gives_way_by_its_gain_ratio() -> None:
    """In the zone the law balances at alpha = beta / (1 + beta): min h ~= alpha h_act -
    (1 - alpha) depth, up to the path's motion (measured 1.03 cm against 1.05 cm)."""
    from controllers.baselines import StaticRepulsive

    law = StaticRepulsive()
    result = simulate(shortened("nominal", 3.0), law, seed=0)
    alpha = law.ratio / (1 + law.ratio)
    predicted = alpha * law.activation_m - (1 - alpha) * 0.03
    assert result.metrics["min_h_m"] == pytest.approx(predicted, abs=0.003)
    assert result.metrics["min_h_m"] > 0  # and it is safe on the nominal plant
