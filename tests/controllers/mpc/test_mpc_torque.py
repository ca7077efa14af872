"""``mpc_torque``: the MPC on the identified acceleration model at the torque level (issue 12).

What is pinned is physics measured on seed 0 (numbers in docs/baselines.md, ``mpc_torque``):
tracking against ``ctc``, the clearance at the mass corners, that the plant's true masses never
reach the controller, the regime gate and the model file's checks.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import control as ct
import numpy as np
import pytest

from controllers import registry
from controllers.base import Controller, ControllerContext, Observation
from controllers.batched import LoopedPolicy, batched_policy
from controllers.knobs import knob_name, margin_of
from controllers.mpc.controller import MPC
from controllers.mpc.store import ACCELERATION_MODEL_FILE, load_prediction_model
from controllers.mpc.torque import TorqueMPC
from controllers.regime_store import design_regime
from controllers.registry import make_controller
from testbed.arm.model import NominalArm
from testbed.cli import main
from testbed.errors import ControllerError
from testbed.runner import run_batch, simulate
from testbed.runner.regime import check_regimes
from testbed.scenarios import SCENARIOS, Scenario, Uncertainty, resolve_scenario

MODEL = registry.SYNTHESIZED_DIR / registry.TORQUE_MPC_REGIME / ACCELERATION_MODEL_FILE
#: The tests that run the stored model need it (the missing-file test does not); it is package
#: data, so a missing one fails them, naming it.
needs_model = pytest.mark.shipped(f"{registry.TORQUE_MPC_REGIME}/{ACCELERATION_MODEL_FILE}")
CORNERS = [(0.8, 0.8, 0.8), (1.2, 1.2, 1.2), (0.8, 1.2, 0.8), (1.2, 0.8, 1.2), (1.2, 1.2, 0.8)]


def _torque(name: str, duration_s: float) -> Scenario:
    return resolve_scenario(name, sets=[f"duration={duration_s:g}"])


def _fixed(scenario: Scenario, corner: tuple[float, float, float]) -> Scenario:
    return dataclasses.replace(scenario, uncertainty=Uncertainty(
        mode="fixed", mass_scale=corner, inertia_scale=corner))


@needs_model
def test_it_is_registered_for_its_regime_with_the_mpc_knob() -> None:
    controller = make_controller("mpc_torque")
    assert isinstance(controller, TorqueMPC) and controller.command_level == "torque"
    assert design_regime(controller) == "paper_torque"
    assert knob_name(controller) == "d_m"
    assert margin_of(controller) == margin_of(make_controller("mpc")) == 0.01
    moved = make_controller("mpc_torque@0.02")
    assert isinstance(moved, TorqueMPC) and margin_of(moved) == 0.02
    assert design_regime(moved) == "paper_torque"


@needs_model
def test_the_model_file_is_the_one_the_torque_synthesis_writes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """One name for the file: ``synthesize_torque`` writes the a -> q model where ``mpc_torque``
    reads it (``controllers.mpc.store.ACCELERATION_MODEL_FILE``).

    The synthesis is run with its identification replaced by the stored model and its designs
    by a stub: the file it writes must have that name, hold that model (the input transform T
    undone), and be what ``make_controller("mpc_torque")`` loads from a folder holding only it.
    """
    import inspect
    from types import SimpleNamespace

    from testbed.design.torque import synthesis

    assert "ACCELERATION_MODEL_FILE =" not in inspect.getsource(synthesis)  # no second name
    stored = load_prediction_model(MODEL)
    transform = np.diag([2.0, 3.0, 5.0])
    plant_d = ct.ss(stored.A, stored.B @ transform, stored.C, stored.D, stored.dt)
    monkeypatch.setattr(synthesis, "prepare_torque", lambda scenario: (
        SimpleNamespace(plant_discrete=plant_d), transform, None))
    monkeypatch.setattr(synthesis, "run_design", lambda *a, **k: {"failed": "not run here"})
    monkeypatch.setattr(synthesis, "cover_summary", lambda *a, **k: {})
    out = tmp_path / registry.TORQUE_MPC_REGIME
    synthesis.synthesize_torque(SCENARIOS.get("paper_torque"), directory=out, verbose=False)
    assert sorted(p.name for p in out.iterdir()) == sorted([ACCELERATION_MODEL_FILE,
                                                            "regime.json"])
    written = load_prediction_model(out / ACCELERATION_MODEL_FILE)
    for key in "ABCD":
        np.testing.assert_allclose(getattr(written, key), getattr(stored, key), rtol=1e-12,
                                   atol=1e-15)
    monkeypatch.setattr(registry, "SYNTHESIZED_DIR", tmp_path)  # nothing else to read there
    assert isinstance(make_controller("mpc_torque"), TorqueMPC)


@needs_model
def test_it_tracks_the_free_path_as_well_as_ctc() -> None:
    """paper_torque_free, seed 0: RMSE of the order of ctc's, and below it.

    Measured: 3 s (no disturbance yet) 0.051 mm against ctc's 0.149 mm; 7 s (the Sec. V
    disturbance, 3-5 s) 2.01 mm against 7.57 mm. The MPC's unconstrained law on the model is
    the stiffer (kp ~ 3.3e3 1/s^2, kd ~ 80 1/s against ctc's 900 and 60); Coulomb friction,
    not in the model, and no integral action keep it from zero.
    """
    for duration, low in ((3.0, 0.2), (7.0, 0.1)):
        scenario = _torque("paper_torque_free", duration)
        ctc = simulate(scenario, make_controller("ctc"), 0).metrics["rmse_m"]
        mpc = make_controller("mpc_torque")
        assert isinstance(mpc, TorqueMPC)
        metrics = simulate(scenario, mpc, 0).metrics
        assert not metrics["diverged"]
        assert low * ctc < metrics["rmse_m"] < ctc, (duration, metrics["rmse_m"], ctc)
        assert mpc.stats["shift_fallback"] == 0


@needs_model
def test_it_keeps_the_margin_at_the_mass_corners() -> None:
    """paper_torque, seed 0, 3 s (the obstacle arc): min h >= 0 at the corners, ~ d_m kept.

    Measured over 7 s: min h 9.93-9.97 mm at every corner (ctc_hocbf: 8.4-10.7 mm), RMSE
    20.2 mm. The rows keep the *believed* h >= d_m; seed 0's belief is off by less than d_m.
    """
    base = _torque("paper_torque", 3.0)
    for corner in CORNERS:
        metrics = simulate(_fixed(base, corner), make_controller("mpc_torque"), 0).metrics
        assert not metrics["diverged"], corner
        assert 0.009 < metrics["min_h_m"] < 0.011, (corner, metrics["min_h_m"])
    wide = simulate(base, make_controller("mpc_torque@0.02"), 0).metrics["min_h_m"]
    assert 0.019 < wide < 0.021, wide  # the knob moves the clearance it keeps


@needs_model
def test_the_true_masses_never_reach_it() -> None:
    """Same state, perturbed plant: the same first command; the plants part afterwards."""
    scenario = _torque("paper_torque", 0.02)
    logs = [simulate(_fixed(scenario, corner), make_controller("mpc_torque"), 0).log
            for corner in ((1.0, 1.0, 1.0), (1.2, 0.8, 1.2))]
    np.testing.assert_array_equal(logs[0].q[0], logs[1].q[0])
    np.testing.assert_array_equal(logs[0].u[0], logs[1].u[0])  # tau [N m] at k = 0
    assert np.max(np.abs(logs[0].qdot[-1] - logs[1].qdot[-1])) > 0  # the plants differ


class _Recorder(Controller):
    """Steps ``inner`` and keeps what it saw and returned last (test probe)."""

    command_level = "torque"

    def __init__(self, inner: TorqueMPC) -> None:
        self.inner, self.seen = inner, np.zeros(6)
        self.command = np.zeros(3)

    def reset(self, context: ControllerContext) -> None:  # noqa: D102
        self.inner.reset(context)

    def step(self, obs: Observation) -> np.ndarray:  # noqa: D102
        self.seen = obs.state.copy()
        self.command = np.array(self.inner.step(obs))
        return self.command


@needs_model
def test_it_outputs_the_nominal_inverse_dynamics_of_its_plan() -> None:
    """tau = M0(q) a_0 + c0(q, qdot) at the measured state, within rho tau_max."""
    scenario = _torque("paper_torque", 2.2)
    controller = make_controller("mpc_torque")
    assert isinstance(controller, TorqueMPC)
    probe = _Recorder(controller)
    log = simulate(scenario, probe, 0).log
    mass, bias = NominalArm().dynamics(probe.seen[:3], probe.seen[3:])
    np.testing.assert_allclose(probe.command, mass @ controller.last["plan"][:3] + bias,
                               rtol=1e-12, atol=1e-12)
    limits = 0.9 * np.asarray(scenario.actuation.torque_limits)
    assert np.all(np.abs(log.u) <= limits + 1e-6)
    assert controller.stats["unconstrained"] < controller.stats["steps"]  # the rows did bind


@needs_model
def test_it_is_refused_outside_its_regime() -> None:
    controller = make_controller("mpc_torque")
    assert check_regimes(SCENARIOS.get("paper_torque"), {"mpc_torque": controller}) == []
    assert check_regimes(SCENARIOS.get("paper_torque_free"), {"mpc_torque": controller}) == []
    for other in ("paper", "paper_soft"):  # velocity level: designed for another regime
        with pytest.raises(ControllerError, match="designed for regime 'paper_torque'"):
            check_regimes(SCENARIOS.get(other), {"mpc_torque": controller})
    with pytest.raises(ControllerError, match="torque level"):  # and mpc the other way round
        check_regimes(SCENARIOS.get("paper_torque"), {"mpc": make_controller("mpc")},
                      force=True)


@needs_model
def test_the_command_line_refuses_it_at_the_velocity_level(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--scenario", "paper", "--controller", "mpc_torque",
                 "--set", "duration=0.1"]) == 2
    assert "designed for regime 'paper_torque'" in capsys.readouterr().err


def test_a_missing_or_damaged_model_is_a_controller_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(registry, "SYNTHESIZED_DIR", tmp_path)
    with pytest.raises(ControllerError, match="synthesize --regime paper_torque"):
        make_controller("mpc_torque")
    path = tmp_path / "paper_torque" / ACCELERATION_MODEL_FILE
    path.parent.mkdir()
    path.write_bytes(b"not an npz")
    with pytest.raises(ControllerError, match="not a readable"):
        make_controller("mpc_torque")
    np.savez(path, A=np.eye(4), B=np.zeros((4, 3)), C=np.zeros((3, 4)), D=np.zeros((3, 3)),
             dt=1e-3)
    with pytest.raises(ControllerError, match="expected A"):
        make_controller("mpc_torque")


@needs_model
def test_bad_settings_are_refused() -> None:
    model = load_prediction_model(MODEL)
    with pytest.raises(ControllerError, match="accel_limit"):
        TorqueMPC(model, accel_limit=0.0)
    with pytest.raises(ControllerError, match="Nc"):
        TorqueMPC(model, horizon=3, control_horizon=5)
    with pytest.raises(ControllerError, match="before reset"):
        TorqueMPC(model).step(None)  # type: ignore[arg-type]


@needs_model
def test_a_batch_loops_exact_copies_and_equals_the_single_runs() -> None:
    """Not MPC's vectorized form (it would step the velocity design): looped copies.

    Equal to ~10x the solver's reproducibility: two single runs of one seed already differ
    (ProxQP's iterates move with its memory alignment, tests/controllers/mpc/test_mpc_batched.py);
    measured on
    2.5 s of paper_torque, seeds 0 and 1: single vs single up to 1.1e-4 N m, batch vs single
    1.1e-4 N m (the solver stops at eps_abs 1e-7 on a cost of scale ~0.1).
    """
    controller = make_controller("mpc_torque")
    assert "batched" in type(controller).__dict__ and isinstance(controller, MPC)
    assert isinstance(batched_policy(controller, 2), LoopedPolicy)
    scenario = _torque("paper_torque", 2.1)
    batch = run_batch(scenario, controller, [0, 1])
    for seed, result in zip((0, 1), batch, strict=True):
        single = simulate(scenario, make_controller("mpc_torque"), seed)
        np.testing.assert_allclose(result.log.u, single.log.u, rtol=0, atol=1e-3)
        assert result.metrics["min_h_m"] == pytest.approx(single.metrics["min_h_m"], abs=1e-7)
