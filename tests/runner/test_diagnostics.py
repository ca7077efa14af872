"""The run log's diagnostics and the loop's public steps.

Each controller reports what it did per step (``controllers.base``: ``safety_active``,
``mpc_qp``), the loop logs it, and the log agrees with the controller's own counters, single
and batched. ``Lockstep``'s steps, taken by hand, are ``Lockstep.run`` bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import shortened
from controllers.base import DIAGNOSTIC_CHANNELS, Controller, Observation
from controllers.baselines import VelocityPD
from controllers.batched import LoopedPolicy, batched_policy
from controllers.measurements import safety_signal
from controllers.registry import make_controller
from controllers.safety.cbf.filter import CBFFilter
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.errors import ControllerError
from testbed.runner import RunLog, run_batch, simulate
from testbed.runner.loop import EMPTY_LOG, Lockstep

#: `paper` through the obstacle arc (~1.3-2.7 s), where every safety mechanism acts.
SCENARIO = shortened("paper", 2.5)


def _own_count(name: str, controller: Controller) -> int:
    """The steps the controller itself counted as acting (its own statistics)."""
    if name == "ctc_hocbf":
        return controller.active_steps  # type: ignore[attr-defined]
    if name == "mu_proj":
        return controller.inner.stats.active  # type: ignore[attr-defined]
    return controller.stats.active  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["mu_cbf", "mu_cbf_aw", "mu_cbf_bc", "pd_cbf", "mu_proj@0.005",
                                  "ctc_hocbf"])
def test_the_logged_activity_is_the_controllers_own_count(name: str) -> None:
    controller = make_controller(name)
    log = simulate(SCENARIO, controller, seed=1).log
    assert log.safety_active is not None and log.safety_active.dtype == bool
    assert len(log.safety_active) == len(log.t) and log.mpc_qp is None
    assert int(log.safety_active.sum()) == _own_count(name.partition("@")[0], controller)
    assert log.safety_kind.endswith("constraint binding")
    assert name.startswith("mu_proj") or log.safety_active.any()


def test_a_knob_moves_the_logged_activation_of_a_safety_signal() -> None:
    """``dsa_mu@0.02`` is logged at its own 2 cm, not at the sidecar's 3 cm."""
    run = simulate(SCENARIO, make_controller("dsa_mu@0.02"), seed=1)
    belief = tuple(float(v) for v in run.realization.obstacle_belief)
    ring = run.scenario.obstacle.radius + run.scenario.obstacle.safety_distance

    def on(activation_m: float) -> np.ndarray:
        return np.array([any(s != 0.0 for s in safety_signal(q, belief, ring,
                                                                activation_m)[:3])
                         for q in run.log.q_measured])

    np.testing.assert_array_equal(run.log.safety_active, on(0.02))
    assert run.log.safety_kind == "safety signal on (h < 20 mm)"
    assert 0 < run.log.safety_active.sum() < on(0.03).sum()


def test_pd_repulsive_logs_where_its_repulsive_term_acts() -> None:
    """``pd_repulsive@0.02``: active exactly where its signal at 2 cm is non-zero."""
    run = simulate(SCENARIO, make_controller("pd_repulsive@0.02"), seed=1)
    belief = tuple(float(v) for v in run.realization.obstacle_belief)
    ring = run.scenario.obstacle.radius + run.scenario.obstacle.safety_distance
    on = [any(s != 0.0 for s in safety_signal(q, belief, ring, 0.02)[:3])
          for q in run.log.q_measured]
    np.testing.assert_array_equal(run.log.safety_active, on)
    assert run.log.safety_active.any() and run.log.safety_kind == "safety signal on (h < 20 mm)"


def test_a_torque_level_design_reports_its_safety_signal() -> None:
    """``paper_torque/dsa_mu`` runs through the inverse dynamics, which passes it on."""
    controller = make_controller("paper_torque/dsa_mu")
    run = simulate(shortened("paper_torque", 2.5), controller, seed=1)
    activation = controller.spec.input_params["safety_signal"]["activation_m"]
    belief = tuple(float(v) for v in run.realization.obstacle_belief)
    ring = run.scenario.obstacle.radius + run.scenario.obstacle.safety_distance
    on = [any(s != 0.0 for s in safety_signal(q, belief, ring, activation)[:3])
          for q in run.log.q_measured]
    np.testing.assert_array_equal(run.log.safety_active, on)
    assert run.log.safety_active.any() and run.log.safety_kind.startswith("safety signal")


@pytest.mark.parametrize("name", ["pd_cbf", "dsa_mu", "mu_cbf_aw"])
@pytest.mark.parametrize("vectorize", [True, False], ids=["vectorized", "looped"])
def test_batched_forms_log_the_single_runs_diagnostics(name: str, vectorize: bool) -> None:
    scenario, seeds = shortened("paper", 2.0), (1, 2)
    controller = make_controller(name)
    assert (type(batched_policy(controller, 2, vectorize=vectorize)) is LoopedPolicy) == (
        not vectorize)
    batch = run_batch(scenario, controller, seeds, nthread=1, vectorize=vectorize)
    for seed, run in zip(seeds, batch, strict=True):
        single = simulate(scenario, make_controller(name), seed=seed)
        np.testing.assert_array_equal(run.log.safety_active, single.log.safety_active)
        assert run.log.safety_kind == single.log.safety_kind != ""
        assert run.log.safety_active.any()


def test_controllers_without_diagnostics_log_none() -> None:
    for name in ("mu", "pd", "ctc"):
        log = simulate(shortened("paper", 0.1), make_controller(name), seed=0).log
        assert log.safety_active is None and log.mpc_qp is None and log.safety_kind == ""


def test_metrics_only_runs_keep_no_diagnostics() -> None:
    scenario = shortened("paper", 0.1)
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    reals = [scenario.realize(s) for s in (0, 1)]
    loop = Lockstep(scenario, batched_policy(make_controller("pd_cbf"), 2), reals, traj,
                    keep_logs=False)
    assert loop.diag is None and loop.channels == ()  # nothing allocated, nothing asked
    assert all(r.log is EMPTY_LOG for r in loop.run())


def test_every_channel_is_a_field_of_the_run_log() -> None:
    fields = {f.name: f for f in dataclasses.fields(RunLog)}
    for channel in DIAGNOSTIC_CHANNELS:
        assert fields[channel].default is None  # None: not reported
    assert fields["safety_kind"].default == ""


class _Claims(VelocityPD):
    """A PD that names a channel: without ``diagnose``, or an unknown one."""

    def __init__(self, channels: tuple[str, ...]) -> None:
        super().__init__()
        self.diagnostics = channels


def test_bad_diagnostics_are_refused() -> None:
    scenario = shortened("paper", 0.05)
    with pytest.raises(ControllerError, match="defines no diagnose"):
        simulate(scenario, _Claims(("safety_active",)), seed=0)
    with pytest.raises(ControllerError, match="not among the log's channels"):
        simulate(scenario, _Claims(("bogus",)), seed=0)
    with pytest.raises(ControllerError, match="report different diagnostics"):
        LoopedPolicy([VelocityPD(), _Claims(("safety_active",))])


class _Stopper(CBFFilter):
    """``pd_cbf`` that commands NaN from step ``at`` on: its run stops there."""

    def __init__(self, at: int) -> None:
        super().__init__(VelocityPD(), name="pd_cbf")
        self.at = at

    def step(self, obs: Observation) -> np.ndarray:  # noqa: D102
        u = super().step(obs)
        return np.full(3, np.nan) if obs.k >= self.at else u


def _loop(scenario, seeds=(0, 1, 2)) -> Lockstep:
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    policy = LoopedPolicy([make_controller("pd_cbf"), _Stopper(137), make_controller("pd_cbf")])
    return Lockstep(scenario, policy, [scenario.realize(s) for s in seeds], traj, nthread=1)


def test_stepping_the_loop_by_hand_is_run_bit_for_bit() -> None:
    """begin, then observe / act / advance while running: the same results as run()."""
    scenario = shortened("paper", 0.4)
    whole = _loop(scenario).run()
    loop = _loop(scenario)
    partial = None
    with np.errstate(all="ignore"):
        loop.begin()
        while loop.running:
            loop.advance(loop.act(loop.observe()))
            if loop.k == 100:
                partial = loop.results()  # mid-run: the steps so far
    by_hand = loop.results()
    assert whole[1].failure is not None and whole[1].failure == by_hand[1].failure
    assert 137 <= len(whole[1].log.t) <= 140 and len(whole[0].log.t) == 400
    for a, b in zip(whole, by_hand, strict=True):
        for key in ("t", "q", "qdot", "q_measured", "u", "tau", "h", "safety_active"):
            np.testing.assert_array_equal(getattr(a.log, key), getattr(b.log, key), key)
    assert partial is not None
    for a, p in zip(whole, partial, strict=True):
        assert len(p.log.t) == 100
        np.testing.assert_array_equal(p.log.q, a.log.q[:100])
        np.testing.assert_array_equal(p.log.safety_active, a.log.safety_active[:100])
