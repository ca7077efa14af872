"""The LTI executor: file round trip, checks on load, and exact execution."""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest

from conftest import shortened
from controllers.base import ControllerContext, Observation
from controllers.baselines import VelocityPD
from controllers.lti.executor import LTIController
from controllers.lti.spec import LTISpec, load_lti
from testbed.arm.kinematics import Barrier
from testbed.arm.reference import JointTrajectory
from testbed.errors import ControllerError
from testbed.runner import simulate


def random_spec(order: int = 6, seed: int = 0) -> LTISpec:
    rng = np.random.default_rng(seed)
    sys = control.drss(order, 3, 6)
    a = np.asarray(sys.A) * 0.9 / max(1e-9, np.max(np.abs(np.linalg.eigvals(sys.A))))
    return LTISpec(
        A=a, B=rng.normal(size=(order, 6)) * 0.1, C=rng.normal(size=(3, order)) * 0.1,
        D=rng.normal(size=(3, 6)) * 0.1, dt=1e-3, name="random", command_level="velocity",
        inputs=("tracking_error", "joint_velocity"),
    )


def _random_run(n: int, seed: int) -> tuple[ControllerContext, list[Observation]]:
    rng = np.random.default_rng(seed)
    traj = JointTrajectory(t=np.arange(n) * 1e-3, p=rng.normal(size=(n, 2)),
                           q=rng.normal(size=(n, 3)), qdot=rng.normal(size=(n, 3)),
                           qddot=rng.normal(size=(n, 3)))
    ctx = ControllerContext(dt=1e-3, reference=traj, nominal=None,  # type: ignore[arg-type]
                            barrier=Barrier((1.0, 0.2)), torque_limits=np.ones(3),
                            velocity_limits=np.ones(3))
    obs = []
    for k in range(n):
        state = rng.normal(size=6)
        obs.append(Observation(k, k * 1e-3, state[:3], state[3:], traj.q[k], traj.qdot[k],
                               traj.qddot[k], state))
    return ctx, obs


@pytest.mark.parametrize(
    "inputs,feedforward",
    [(("tracking_error", "joint_velocity"), None),
     (("reference_velocity", "barrier_h", "tracking_error"), "reference_velocity")],
)
def test_executor_matches_state_space_simulation(inputs, feedforward) -> None:
    """The fused update equals x+ = A x + B y, u = C x + D y (+ ff) with y built by hand."""
    rng = np.random.default_rng(4)
    p = sum(3 if g != "barrier_h" else 1 for g in inputs)
    base = random_spec()
    spec = LTISpec(A=base.A, B=rng.normal(size=(6, p)) * 0.1, C=base.C,
                   D=rng.normal(size=(3, p)) * 0.1, dt=1e-3, name="r", command_level="velocity",
                   inputs=inputs, feedforward=feedforward)
    ctrl = LTIController(spec)
    ctx, obs = _random_run(200, seed=1)
    ctrl.reset(ctx)
    parts = {
        "tracking_error": lambda o: o.q_d - o.q, "joint_velocity": lambda o: o.qdot,
        "reference_velocity": lambda o: o.qdot_d,
        "barrier_h": lambda o: np.atleast_1d(ctx.barrier.h(o.q)),
    }
    y = np.array([np.concatenate([parts[g](o) for g in inputs]) for o in obs])
    u = np.array([ctrl.step(o).copy() for o in obs])
    sys = control.ss(spec.A, spec.B, spec.C, spec.D, 1e-3)
    expected = control.forced_response(sys, U=y.T).outputs.T
    if feedforward:
        expected = expected + np.array([o.qdot_d for o in obs])
    np.testing.assert_allclose(u, expected, atol=1e-12)
    # Reset clears the state: a second pass gives the same commands.
    ctrl.reset(ctx)
    np.testing.assert_allclose(np.array([ctrl.step(o).copy() for o in obs]), u, atol=0)


def test_static_lti_reproduces_pd_in_closed_loop() -> None:
    kp = 20.0
    spec = LTISpec(A=np.zeros((0, 0)), B=np.zeros((0, 3)), C=np.zeros((3, 0)),
                   D=kp * np.eye(3), dt=1e-3, name="pd_lti", command_level="velocity",
                   inputs=("tracking_error",), feedforward="reference_velocity")
    scenario = shortened("paper", 1.0)
    a = simulate(scenario, LTIController(spec), seed=2)
    b = simulate(scenario, VelocityPD(kp), seed=2)
    np.testing.assert_allclose(a.log.q, b.log.q, atol=1e-12)


def test_save_load_round_trip(tmp_path: Path) -> None:
    spec = random_spec()
    npz, side = spec.save(tmp_path / "ctrl_w0.5_h0.03")
    assert npz.name == "ctrl_w0.5_h0.03.npz" and side.name == "ctrl_w0.5_h0.03.json"
    loaded = load_lti(npz)
    for key in "ABCD":
        np.testing.assert_array_equal(getattr(loaded, key), getattr(spec, key))
        assert not getattr(loaded, key).flags.writeable
    meta = json.loads(side.read_text())
    assert meta["schema_version"] == 1 and len(meta["input_names"]) == 6


def _write(tmp_path: Path, spec: LTISpec, **overrides) -> Path:
    npz, side = spec.save(tmp_path / "c")
    arrays = dict(np.load(npz))
    meta = json.loads(side.read_text())
    for key, value in overrides.items():
        if key in arrays:
            arrays[key] = value
        else:
            meta[key] = value
    np.savez(npz, **arrays)
    side.write_text(json.dumps(meta))
    return npz


@pytest.mark.parametrize(
    "overrides,match",
    [
        ({"B": np.zeros((6, 5))}, r"B must have shape \(6, 6\)"),
        ({"A": np.full((6, 6), np.nan)}, "NaN"),
        ({"A": 1.5 * np.eye(6)}, "unstable"),
        ({"schema_version": 99}, "schema_version"),
        ({"dt": 0.002}, "disagrees"),
        ({"inputs": ["tracking_error", "telepathy"]}, "unknown measurement"),
        ({"command_level": "position"}, "command_level"),
    ],
)
def test_bad_controller_files_are_refused(tmp_path: Path, overrides, match: str) -> None:
    path = _write(tmp_path, random_spec(), **overrides)
    with pytest.raises(ControllerError, match=match):
        load_lti(path)


def test_pickled_npz_is_refused(tmp_path: Path) -> None:
    spec = random_spec()
    npz, _ = spec.save(tmp_path / "p")
    arrays = dict(np.load(npz))
    arrays["A"] = np.array([{"evil": 1}], dtype=object)
    np.savez(npz, **arrays)
    with pytest.raises(ControllerError, match="not a readable"):
        load_lti(npz)


def test_missing_controller_file(tmp_path: Path) -> None:
    with pytest.raises(ControllerError, match="does not exist"):
        load_lti(tmp_path / "nothing.npz")


def test_dt_mismatch_at_reset() -> None:
    spec = random_spec()
    spec = LTISpec(A=spec.A, B=spec.B, C=spec.C, D=spec.D, dt=2e-3, name="slow",
                   command_level="velocity", inputs=spec.inputs)
    with pytest.raises(ControllerError, match="designed for dt"):
        simulate(shortened("nominal", 0.1), LTIController(spec), seed=0)


def test_copies_are_fresh_working_controllers() -> None:
    import copy
    import pickle

    spec = random_spec()
    ctx, obs = _random_run(50, seed=3)
    original = LTIController(spec)
    original.reset(ctx)
    expected = [original.step(o).copy() for o in obs]
    for clone in (copy.deepcopy(LTIController(spec)), pickle.loads(pickle.dumps(original))):
        clone.reset(ctx)
        np.testing.assert_array_equal([clone.step(o).copy() for o in obs], expected)
