"""Custom scenarios: ``--set`` overrides, TOML scenario files, ``show --json``."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from testbed import cli
from testbed.cli import campaign as campaign_cli
from testbed.errors import ScenarioError
from testbed.scenarios import SCENARIOS, ObstacleSpec, Scenario
from testbed.scenarios.overrides import (
    CUSTOM_SUFFIX,
    apply_overrides,
    parse_assignment,
    parse_value,
    valid_keys,
)
from testbed.scenarios.resolve import load_scenario_file, resolve_scenario

PAPER = SCENARIOS.get("paper")


def test_every_short_key_changes_what_it_says() -> None:
    s = resolve_scenario("paper", None, [
        "mass_scale=[1.2, 0.8, 1.1]", "inertia_scale=[0.9, 0.9, 0.9]",
        "obstacle.position=[1.05, 0.2]", "obstacle.position_error=0.01",
        "disturbance.scale=2", "torque_limit=[30, 20, 10]", "noise.q=1e-4",
        "noise.qdot=0.01", "duration=6",
    ])
    assert s.uncertainty.mode == "fixed"
    assert s.uncertainty.mass_scale == (1.2, 0.8, 1.1)
    assert s.uncertainty.inertia_scale == (0.9, 0.9, 0.9)
    assert s.obstacle_centre == (1.05, 0.2)
    assert s.obstacle.belief_error_std_m == 0.01
    assert s.disturbance.amplitude == (10.0, 8.0, 6.0) and s.disturbance.enabled
    assert s.actuation.torque_limits == (30.0, 20.0, 10.0)
    assert (s.noise.q_std, s.noise.qdot_std) == (1e-4, 0.01)
    assert s.duration_s == 6.0 and s.settle_window_s == (5.0, 6.0)
    assert s.name == "paper" + CUSTOM_SUFFIX
    # what the plant and the controller get: the fixed scales and the explicit centre
    real = s.realize(3)
    np.testing.assert_allclose(real.mass_scale, [1.2, 0.8, 1.1])
    np.testing.assert_allclose(real.obstacle_true, [1.05, 0.2])


def test_field_keys_and_order_independence() -> None:
    a = resolve_scenario("nominal", None, ["disturbance.enabled=true", "disturbance.scale=0.5",
                                  "obstacle.intrusion_m=0.02", "name=mine"])
    b = resolve_scenario("nominal", None, ["name=mine", "obstacle.intrusion_m=0.02",
                                  "disturbance.scale=0.5", "disturbance.enabled=true"])
    assert a == b and a.name == "mine"
    assert a.disturbance.enabled and a.disturbance.amplitude == (2.5, 2.0, 1.5)
    assert a.obstacle.intrusion_m == 0.02


def test_duration_clips_the_settle_window() -> None:
    assert resolve_scenario("paper", None, ["duration=3"]).settle_window_s == (0.0, 3.0)
    assert resolve_scenario("paper", None, ["duration=6.5"]).settle_window_s == (5.0, 6.5)
    assert resolve_scenario("paper", None, ["duration=10"]).settle_window_s == (5.0, 7.0)
    with pytest.raises(ScenarioError, match="settle_window_s"):
        resolve_scenario("paper", None, ["duration=3", "settle_window_s=[5, 7]"])


def test_no_overrides_is_the_base_itself() -> None:
    assert resolve_scenario("paper") == PAPER
    assert apply_overrides(PAPER, {}) is PAPER


@pytest.mark.parametrize("text, value", [
    ("1.5", 1.5), ("[1, 2, 3]", [1, 2, 3]), ("true", True), ('"x"', "x"), ("fixed", "fixed"),
])
def test_values_parse_as_toml(text: str, value) -> None:
    assert parse_value(text) == value


def test_unknown_key_lists_the_valid_ones() -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario key 'mass'.*valid keys: "
                       r"mass_scale, inertia_scale, obstacle.position"):
        parse_assignment("mass=1")
    with pytest.raises(ScenarioError, match="unknown scenario key"):
        apply_overrides(PAPER, {"obstacle.colour": "red"})
    assert "noise.q" in valid_keys() and "obstacle.intrusion_m" in valid_keys()


@pytest.mark.parametrize("item, match", [
    ("mass_scale=[1, 2]", "mass_scale must be 3 numbers"),
    ("mass_scale=heavy", "mass_scale must be 3 numbers"),
    ("mass_scale=[1, 0, 1]", "mass_scale must be > 0"),
    ("inertia_scale=[1, true, 1]", "inertia_scale must be 3 numbers"),
    ("obstacle.position=[1.0]", "obstacle.position must be 2 numbers"),
    ("obstacle.position=[1.0, nan]", "obstacle.position must be finite"),
    ("obstacle.position_error=-0.01", "obstacle.position_error must be >= 0"),
    ("disturbance.scale=-1", "disturbance.scale must be >= 0"),
    ("torque_limit=[60, 40]", "torque_limit must be 3 numbers"),
    ("torque_limit=[60, 40, 0]", "torque_limit must be > 0"),
    ("noise.q=-1e-5", "noise.q must be >= 0"),
    ("duration=0", "duration must be > 0"),
    ("duration=1000", "duration_s must be a number in"),
    ("disturbance.enabled=maybe", "disturbance.enabled must be true or false"),
    ("uncertainty.mode=bogus", "uncertainty.mode must be one of"),
    ("noise", "--set needs KEY=VALUE"),
    ("=3", "--set needs KEY=VALUE"),
])
def test_bad_values_are_refused_with_the_key(item: str, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        resolve_scenario("paper", None, [item])


def test_disturbance_scale_on_a_disabled_disturbance_is_an_error() -> None:
    with pytest.raises(ScenarioError, match="disturbance.enabled=true"):
        resolve_scenario("nominal", None, ["disturbance.scale=2"])


def test_obstacle_position_field_is_validated() -> None:
    assert ObstacleSpec(position=(1.0, 0.3)).centre(PAPER.path) == (1.0, 0.3)
    assert ObstacleSpec().centre(PAPER.path) == PAPER.obstacle_centre  # default: angle placement
    for bad in [(1.0,), (1.0, float("inf")), "ab"]:
        with pytest.raises(ScenarioError, match="obstacle.position"):
            ObstacleSpec(position=bad)  # type: ignore[arg-type]
    data = PAPER.to_dict()
    data["obstacle"]["position"] = [1.0, 0.3]
    placed = Scenario.from_dict(data)
    assert placed.obstacle_centre == (1.0, 0.3)
    assert Scenario.from_dict(json.loads(json.dumps(placed.to_dict()))) == placed


def test_toml_file_with_tables_and_flat_keys(tmp_path) -> None:
    path = tmp_path / "my.toml"
    path.write_text('base = "paper"\nname = "heavy"\nmass_scale = [1.2, 1.2, 1.2]\n'
                    'torque_limit = [30, 20, 10]\nduration = 4\n\n[obstacle]\n'
                    'position = [1.05, 0.2]\nposition_error = 0.01\n\n[noise]\nq = 1e-4\n')
    s = load_scenario_file(path)
    assert s.name == "heavy" and s.uncertainty.mass_scale == (1.2, 1.2, 1.2)
    assert s.obstacle_centre == (1.05, 0.2) and s.obstacle.belief_error_std_m == 0.01
    assert s.noise.q_std == 1e-4 and s.noise.qdot_std == PAPER.noise.qdot_std
    assert s.duration_s == 4.0 and s.settle_window_s == (0.0, 4.0)
    # --set on top of the file, and --scenario agreeing with its base
    t = resolve_scenario("paper", path, ["noise.q=0"])
    assert t.noise.q_std == 0.0 and t.name == "heavy" + CUSTOM_SUFFIX


def test_toml_file_errors(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("mass_scale = [1.2, 1.2\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario_file(bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[obstacle]\ncolour = 'red'\n")
    with pytest.raises(ScenarioError, match=r"unknown.toml: unknown scenario key "
                       r"'obstacle.colour'"):
        load_scenario_file(unknown)
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario_file(tmp_path / "missing.toml")
    based = tmp_path / "based.toml"
    based.write_text('base = "paper"\n')
    with pytest.raises(ScenarioError, match="base = 'paper' but --scenario is 'nominal'"):
        resolve_scenario("nominal", based)
    assert load_scenario_file(based).name == "paper"  # no keys: the base unchanged
    with pytest.raises(ScenarioError, match="--scenario NAME or --scenario-file"):
        resolve_scenario(None)


def test_show_json_prints_the_resolved_scenario(capsys) -> None:
    status = cli.main(["show", "--scenario", "paper", "--set", "obstacle.position=[1.0, 0.3]",
                       "--json"])
    assert status == 0
    shown = Scenario.from_dict(json.loads(capsys.readouterr().out))
    assert shown == resolve_scenario("paper", None, ["obstacle.position=[1.0, 0.3]"])


def test_cli_reports_bad_keys_in_one_line(capsys) -> None:
    assert cli.main(["show", "--scenario", "paper", "--set", "masses=1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown scenario key 'masses'") and err.count("\n") == 1


def test_run_takes_set_and_scenario_file(tmp_path, capsys) -> None:
    path = tmp_path / "short.toml"
    path.write_text('base = "nominal"\nduration = 0.2\n')
    assert cli.main(["run", "--scenario-file", str(path), "--set", "noise.q=1e-5",
                     "--controller", "pd"]) == 0
    assert "scenario nominal+custom" in capsys.readouterr().out


def test_montecarlo_spec_takes_the_overrides(tmp_path) -> None:
    parser = argparse.ArgumentParser()
    campaign_cli.add_command(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["montecarlo", "--out", str(tmp_path / "mc"), "--runs", "2",
                              "--controllers", "pd", "--scenario", "paper",
                              "--set", "torque_limit=[30, 20, 10]", "--set", "duration=2"])
    spec = campaign_cli._spec(args)
    assert spec.scenario.actuation.torque_limits == (30.0, 20.0, 10.0)
    assert spec.scenario.duration_s == 2.0 and spec.scenario.name == "paper+custom"
    args = parser.parse_args(["montecarlo", "--out", str(tmp_path / "mc"), "--resume",
                              "--set", "duration=2"])
    (tmp_path / "mc").mkdir()
    from testbed.campaign.store import write_manifest
    from testbed.errors import CampaignError

    write_manifest(tmp_path / "mc", spec)
    with pytest.raises(CampaignError, match="--set needs --scenario"):
        campaign_cli._spec(args)
