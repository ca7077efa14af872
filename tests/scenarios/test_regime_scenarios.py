"""Regime axes of a scenario (actuation.level, actuation.kv_scale, path.period_s), issue 12."""

from __future__ import annotations

import contextlib
import io
import json

import mujoco
import numpy as np
import pytest

from testbed.arm.model import CONTROL_PERIOD_S, SERVOS, NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.cli import main
from testbed.errors import ModelError, ScenarioError
from testbed.runner.plant import make_plant, nominal_arm_model
from testbed.scenarios import SCENARIOS, Scenario, resolve_scenario
from testbed.scenarios.regime import regime_name, regime_of, regime_scenario
from testbed.scenarios.registry import REGIME_GROUP

NEW = SCENARIOS.names(REGIME_GROUP)
KV = np.array([1000.0, 500.0, 150.0])


def test_the_new_scenarios_are_registered_but_not_in_the_study_set() -> None:
    assert set(NEW) == {f"{r}{f}" for r in ("paper_soft", "paper_fast", "paper_torque")
                        for f in ("", "_free")} | {"paper_free"}
    assert not set(NEW) & set(SCENARIOS.names())  # reproduce iterates the study set only


@pytest.mark.parametrize("name", NEW)
def test_new_scenario_is_valid_and_round_trips_through_show_json(name: str) -> None:
    scenario = SCENARIOS.get(name)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["show", "--scenario", name, "--json"]) == 0
    data = json.loads(out.getvalue())
    assert Scenario.from_dict(data) == scenario
    assert data["actuation"]["level"] == scenario.actuation.level
    assert data["actuation"]["kv_scale"] == scenario.actuation.kv_scale
    assert data["path"]["period_s"] == scenario.path.period_s


@pytest.mark.parametrize("name", NEW)
def test_new_scenario_steps_without_a_mujoco_warning(name: str) -> None:
    """One second on the reference at the scenario's own level (servo u = qdot_d, motors 0)."""
    scenario = SCENARIOS.get(name)
    level = scenario.actuation.level
    model = make_plant(scenario, scenario.realize(0), level)
    data = mujoco.MjData(model)
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, 1.0)
    data.qpos[:] = traj.q[0]
    for k in range(len(traj.t) - 1):
        data.ctrl[:] = 0.0
        if level == "velocity":
            data.ctrl[:3] = traj.qdot[k]
        for _ in range(2):
            mujoco.mj_step(model, data)
    assert np.all(data.warning.number == 0)
    assert np.all(np.isfinite(data.qpos))


def test_kv_scale_scales_the_servo_gains_of_the_plant_and_of_the_nominal_model() -> None:
    soft = SCENARIOS.get("paper_soft")
    model = make_plant(soft, soft.realize(0), "velocity")
    gains = np.array([model.actuator(n).gainprm[0] for n in SERVOS])
    bias = np.array([model.actuator(n).biasprm[2] for n in SERVOS])
    np.testing.assert_allclose(gains, 0.03 * KV, rtol=1e-12)
    np.testing.assert_allclose(bias, -0.03 * KV, rtol=1e-12)
    np.testing.assert_allclose(NominalArm(nominal_arm_model(soft)).servo_gain, 0.03 * KV)
    np.testing.assert_array_equal(NominalArm(nominal_arm_model(SCENARIOS.get("paper"))).servo_gain,
                                  KV)


def test_torque_level_plant_refuses_a_velocity_controller() -> None:
    torque = SCENARIOS.get("paper_torque")
    with pytest.raises(ModelError, match="torque level"):
        make_plant(torque, torque.realize(0), "velocity")
    model = make_plant(torque, torque.realize(0), "torque")
    assert model.opt.disableactuator == 1  # group 0 (servos) off


def test_set_and_toml_give_the_registered_regimes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    soft = resolve_scenario("paper", sets=["actuation.kv_scale=0.03"])
    assert soft.actuation == SCENARIOS.get("paper_soft").actuation
    fast = resolve_scenario("paper", sets=["path.period_s=2"])
    assert fast.path == SCENARIOS.get("paper_fast").path
    file = tmp_path / "t.toml"
    file.write_text('base = "paper"\n[actuation]\nlevel = "torque"\n')
    assert regime_name(resolve_scenario(file=file)) == "paper_torque"
    with pytest.raises(ScenarioError, match="kv_scale"):
        resolve_scenario("paper", sets=["actuation.kv_scale=0"])
    with pytest.raises(ScenarioError, match="level"):
        resolve_scenario("paper", sets=["actuation.level=current"])


def test_regime_names() -> None:
    for name in ("nominal", "uncertain", "disturbance", "saturation", "paper", "paper_free"):
        assert regime_name(SCENARIOS.get(name)) == "paper"
    for name in ("paper_soft", "paper_fast", "paper_torque"):
        assert regime_name(SCENARIOS.get(name)) == name
        assert regime_name(SCENARIOS.get(name + "_free")) == name
        assert regime_scenario(name).name == name
    assert regime_name(resolve_scenario("paper", sets=["actuation.kv_scale=0.3"])) == (
        "velocity_kv0.3_lap6s")
    # at the torque level the servos are off: kv is not part of the regime
    torque_soft = resolve_scenario("paper_torque", sets=["actuation.kv_scale=0.1"])
    assert regime_of(torque_soft) == regime_of(SCENARIOS.get("paper_torque"))
    with pytest.raises(ScenarioError, match="unknown regime"):
        regime_scenario("velocity_kv0.3_lap6s")
