"""Anti-windup of the cascade: model recovery (``mu_cbf_aw``) and back-calculation (``mu_cbf_bc``).

Model recovery (:mod:`controllers.safety.antiwindup`): the nominal is fed q - xi, xi+ = xi + dt (u -
u_c), and the filter is handed u_c - D_e xi. Back-calculation: ``LTIController.back_calculate(u)``
corrects the next state by B_e D_e^-1 (u - u_nom) (the derivation is in its docstring).
``CBFFilter(anti_windup=...)`` and ``BatchedCBF`` run both; ``mu_cbf`` (neither) is the paper's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import shortened
from controllers.base import ControllerContext, Observation
from controllers.baselines import VelocityPD
from controllers.lti.executor import LTIController
from controllers.lti.spec import LTISpec
from controllers.registry import make_controller, synthesized
from controllers.safety.cbf.batched import BatchedCBF
from controllers.safety.cbf.filter import DEFAULT_TOLERANCE, CBFFilter
from testbed.arm.kinematics import Barrier
from testbed.arm.reference import JointTrajectory
from testbed.errors import ControllerError
from testbed.runner import run_batch, simulate
from testbed.scenarios.sections import ObstacleSpec

#: The cascades run the stored ``mu``: package data, so a missing file fails every test here.
pytestmark = pytest.mark.shipped("mu.npz")

#: `nominal` cut to 3.5 s: the filter acts on t ~ 1.4-2.5 s, the recovery follows.
NOMINAL_SHORT = shortened("nominal", 3.5)
#: `paper` cut to 2.5 s (as tests/controllers/safety/cbf/test_cbf_batched.py): the obstacle arc is
#inside it.
PAPER_SHORT = shortened("paper", 2.5)
#: Closed-loop bounds of tests/controllers/safety/cbf/test_cbf_batched.py (q, h [rad, m]; qdot
#[rad/s]).
STATE_ATOL, QDOT_ATOL = 1e-8, 1e-6


def _run_recording(name: str, scenario=NOMINAL_SHORT):
    """simulate ``name`` on ``scenario`` (seed 0); also the filter's active flag per step."""
    ctrl = make_controller(name)
    assert isinstance(ctrl, CBFFilter)
    active: list[bool] = []
    inner = ctrl.filter

    def recording(u_nom, q, qdot):
        before = ctrl.stats.active
        u = inner(u_nom, q, qdot)
        active.append(ctrl.stats.active > before)
        return u

    ctrl.filter = recording  # type: ignore[method-assign]
    return simulate(scenario, ctrl, 0), np.array(active), ctrl


def test_registry_builds_the_cascades_with_their_anti_windup_and_keeps_mu_cbf() -> None:
    for name, scheme in (("mu_cbf_aw", "model_recovery"), ("mu_cbf_bc", "back_calculation"),
                         ("mu_cbf", "none")):
        ctrl = make_controller(name)
        assert isinstance(ctrl, CBFFilter) and ctrl.anti_windup == scheme and ctrl.name == name
    with pytest.raises(ControllerError, match="back_calculate"):
        CBFFilter(VelocityPD(), anti_windup="back_calculation")
    with pytest.raises(ControllerError, match="error_feedthrough"):
        CBFFilter(VelocityPD(), anti_windup="model_recovery")
    with pytest.raises(ControllerError, match="anti_windup must be one of"):
        CBFFilter(synthesized("mu"), anti_windup=True)  # type: ignore[arg-type]


def test_tracking_error_recovers_within_half_a_second_only_with_model_recovery() -> None:
    """After the filter's last active step: aw under 1 mm within 0.5 s; bc and mu_cbf are not.

    Measured (`nominal`, seed 0, errors after the first step the filter no longer acts):
    mu_cbf_aw 3.56 mm at release, 0.31 mm at +0.08 s, 0.020 mm at +0.2 s, 0.004 mm at +0.5 s
    (xi decays as exp(-D_e t), D_e's eigenvalues 27-98 1/s). mu_cbf_bc (back-calculation)
    7.6 mm, 1.09 mm at +0.08 s, 2.1 mm at +0.2 s (mu's slow zeros), 1.21 mm at +0.5 s, under
    1 mm from +0.58 s. mu_cbf 29 mm, 52 mm at +0.08 s, 25 mm at +0.5 s, 14.7 mm at +0.75 s.
    """
    errors = {}
    for name in ("mu_cbf_aw", "mu_cbf_bc", "mu_cbf"):
        run, active, _ = _run_recording(name)
        on = np.flatnonzero(active)
        assert 1300 < on[0] < 1600 and 2300 < on[-1] < 2700, (name, on[0], on[-1])
        err = np.linalg.norm(run.log.p_e - run.log.p_ref, axis=1)
        errors[name] = err[on[-1] + 1 :]  # from the first step the filter no longer acts
    aw, bc, plain = errors["mu_cbf_aw"], errors["mu_cbf_bc"], errors["mu_cbf"]
    assert aw[0] > 2e-3  # the hold did leave an error to recover from
    assert aw[500:].max() < 1e-3  # under 1 mm from 0.5 s after release on, for good
    assert bc[500] > 1e-3 and bc[750:].max() < 1e-3  # back-calculation: later (mu's zeros)
    assert plain[:501].min() > 10e-3 and plain[750] > 10e-3  # the cascade is still wound up
    assert aw[750:].max() < 0.01 * plain[750:].max()


class _Servo:
    """The one nominal-model quantity the filter reads: the servo gains kv [N m s/rad]."""

    servo_gain = np.array([1000.0, 500.0, 150.0])


def test_model_recovery_is_the_unconstrained_loop_plus_a_deviation_model() -> None:
    """Step by step: the nominal sees q - xi, the filter gets u_c - D_e xi, xi += dt (u - u_c)."""
    ctrl, plain = make_controller("mu_cbf_aw"), make_controller("mu_cbf")
    assert isinstance(ctrl, CBFFilter) and isinstance(plain, CBFFilter)
    shadow = synthesized("mu")
    gain = shadow.error_feedthrough
    assert np.linalg.eigvals(gain).real.min() > 20.0  # the recovery is fast: xi' = -D_e xi
    ctx = dataclasses.replace(_context(80), nominal=_Servo())  # type: ignore[arg-type]
    for c in (ctrl, plain, shadow):
        c.reset(ctx)
    xi, deviated = np.zeros(3), 0
    for obs in _observations(ctx, seed=4):
        u = ctrl.step(obs)
        u_c = np.array(shadow.step(obs._replace(q=obs.q - xi, state=np.r_[obs.q - xi, obs.qdot])),
                       dtype=float)
        expected = plain.filter(u_c - gain @ xi, obs.q, obs.qdot)
        np.testing.assert_allclose(u, expected, rtol=0, atol=DEFAULT_TOLERANCE)
        deviated += bool(np.linalg.norm(u - u_c) > 1e-6)
        xi = xi + ctx.dt * (u - u_c)
    assert deviated > 5 and np.abs(xi).max() > 1e-4  # the filter acted, xi was exercised


def test_correction_is_zero_when_the_filter_never_acts() -> None:
    """Obstacle far away: the filter passes u_nom through, so mu_cbf_aw runs exactly as mu."""
    far = dataclasses.replace(shortened("nominal", 2.0), obstacle=ObstacleSpec(position=(5.0, 5.0)))
    run, active, ctrl = _run_recording("mu_cbf_aw", far)
    assert not active.any() and ctrl.stats.correction_max == 0.0
    alone = simulate(far, synthesized("mu"), 0)
    np.testing.assert_array_equal(run.log.u, alone.log.u)
    np.testing.assert_array_equal(run.log.q, alone.log.q)


def _context(n: int) -> ControllerContext:
    """A random reference of n steps (the LTI executor reads only q_d and qdot_d of it)."""
    rng = np.random.default_rng(0)
    traj = JointTrajectory(t=np.arange(n) * 1e-3, p=rng.normal(size=(n, 2)),
                           q=rng.normal(size=(n, 3)) * 0.1, qdot=rng.normal(size=(n, 3)),
                           qddot=rng.normal(size=(n, 3)))
    return ControllerContext(dt=1e-3, reference=traj, nominal=None,  # type: ignore[arg-type]
                             barrier=Barrier((1.0, 0.2)), torque_limits=np.ones(3),
                             velocity_limits=np.ones(3))


def _observations(ctx: ControllerContext, seed: int) -> list[Observation]:
    """Random measured states [rad, rad/s] along ``ctx``'s reference."""
    rng, ref = np.random.default_rng(seed), ctx.reference
    out = []
    for k in range(len(ref.t)):
        s = rng.normal(size=6) * 0.1
        out.append(Observation(k, k * 1e-3, s[:3], s[3:], ref.q[k], ref.qdot[k], ref.qddot[k],
                               s))
    return out


def test_back_calculation_is_the_step_with_the_error_that_gives_the_applied_command() -> None:
    """x+ after back_calculate(u_a) = x+ of a step fed e* = e + D_e^-1 (u_a - u_nom)."""
    spec = synthesized("mu").spec
    ctx = _context(60)
    obs = _observations(ctx, seed=1)
    rng = np.random.default_rng(2)
    fixed, shadow = LTIController(spec), LTIController(spec)
    fixed.reset(ctx)
    shadow.reset(ctx)
    for o in obs:
        u_nom = fixed.step(o).copy()
        u_a = u_nom + rng.normal(size=3) * 0.05
        fixed.back_calculate(u_a)
        # e = q_d - q, so e* is the error at q* = q - D_e^-1 (u_a - u_nom).
        q_star = o.q - np.linalg.solve(spec.D, u_a - u_nom)
        u_star = shadow.step(o._replace(state=np.r_[q_star, o.qdot]))
        np.testing.assert_allclose(u_star, u_a, rtol=0, atol=1e-9)  # e* does give u_a
        np.testing.assert_allclose(fixed.next_state, shadow.next_state, rtol=0, atol=1e-9)
    before = fixed.next_state.copy()
    u_nom = fixed.step(obs[0]).copy()
    x_plain = fixed.next_state.copy()
    fixed.back_calculate(u_nom)  # u_a = u_nom: exactly no correction
    np.testing.assert_array_equal(fixed.next_state, x_plain)
    assert np.any(x_plain != before)


def test_back_calculation_needs_an_invertible_error_channel() -> None:
    def spec(d: np.ndarray, inputs: tuple[str, ...]) -> LTISpec:
        return LTISpec(A=np.zeros((1, 1)), B=np.zeros((1, 3)), C=np.zeros((3, 1)), D=d,
                       dt=1e-3, name="x", command_level="velocity", inputs=inputs)

    with pytest.raises(ControllerError, match="tracking_error"):
        _ = LTIController(spec(np.eye(3), ("joint_velocity",))).back_calculation_gain
    with pytest.raises(ControllerError, match="singular"):
        _ = LTIController(spec(np.diag([1.0, 1.0, 0.0]), ("tracking_error",))
                          ).back_calculation_gain


def test_batched_back_calculation_equals_the_single_one_run_by_run() -> None:
    spec = synthesized("mu").spec
    ctx = _context(40)
    runs = [_observations(ctx, seed) for seed in range(5)]
    policy = LTIController(spec).batched(len(runs))
    policy.reset([ctx] * len(runs))
    singles = [LTIController(spec) for _ in runs]
    for one in singles:
        one.reset(ctx)
    rng = np.random.default_rng(3)
    for k in range(40):
        meas = np.array([obs[k].state for obs in runs])
        u_nom = np.array(policy.step(k, meas), dtype=float)
        u_a = u_nom + rng.normal(size=u_nom.shape) * 0.05
        policy.back_calculate(u_a)  # type: ignore[attr-defined]
        for i, (one, obs) in enumerate(zip(singles, runs, strict=True)):
            np.testing.assert_allclose(one.step(obs[k]), u_nom[i], rtol=0, atol=1e-12)
            one.back_calculate(u_a[i])
    assert np.abs(u_a - u_nom).max() > 0.01  # the corrections were not trivial


@pytest.mark.parametrize("controller", ["mu_cbf_aw", "mu_cbf_bc"])
def test_anti_windup_batched_equals_single_runs_on_paper(controller: str) -> None:
    """run_batch in lockstep equals simulate run by run (tolerances of test_cbf_batched)."""
    seeds = (0, 1, 2)
    template = make_controller(controller)
    assert isinstance(template, CBFFilter)
    policy = template.batched(len(seeds))
    assert isinstance(policy, BatchedCBF) and policy.anti_windup == template.anti_windup
    batched = run_batch(PAPER_SHORT, make_controller(controller), seeds, nthread=1)
    for b, seed in zip(batched, seeds, strict=True):
        filt = make_controller(controller)
        assert isinstance(filt, CBFFilter)
        s = simulate(PAPER_SHORT, filt, seed)
        assert b.seed == seed and b.failure == s.failure and not s.diverged
        assert filt.stats.active > 500 and filt.stats.disagreements == 0  # the filter acted
        np.testing.assert_allclose(b.log.u, s.log.u, rtol=0, atol=DEFAULT_TOLERANCE)
        for name in ("q", "qdot", "h", "p_e"):
            atol = QDOT_ATOL if name == "qdot" else STATE_ATOL
            np.testing.assert_allclose(getattr(b.log, name), getattr(s.log, name), rtol=0,
                                       atol=atol, err_msg=name)
        for key in ("min_h_m", "rmse_m", "max_error_m"):
            assert b.metrics[key] == pytest.approx(s.metrics[key], abs=STATE_ATOL), key
    plain = simulate(PAPER_SHORT, make_controller("mu_cbf"), seeds[0])
    assert np.abs(plain.log.u - batched[0].log.u).max() > 0.01  # the correction did act
