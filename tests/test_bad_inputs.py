"""A table of bad inputs: each gets a clear error naming what was expected."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from testbed.cli import main
from testbed.errors import ScenarioError
from testbed.scenarios import SCENARIOS, Scenario, load_scenario_file


@pytest.mark.parametrize(
    "data,match",
    [
        ({"name": "x", "duration_s": -1}, "duration_s"),
        ({"name": "x", "wibble": 1}, r"unknown field\(s\) \['wibble'\]"),
        ({"name": "x", "uncertainty": {"mode": "bogus"}}, "uncertainty.mode"),
        ({"name": "x", "uncertainty": {"spread": 1.5}}, "spread"),
        ({"name": "x", "actuation": {"torque_limits": [1, 2]}}, "3 finite numbers"),
        ({"name": "x", "actuation": {"torque_limits": [1, -2, 3]}}, "positive"),
        ({"name": "x", "noise": {"q_std": -1}}, "noise"),
        ({"name": "x", "obstacle": {"radius": 0}}, "radius"),
        ({"name": "x", "path": {"radius": 0.5}}, "reachable workspace|radius"),
        ({"name": "x", "settle_window_s": [5, 99]}, "settle_window_s"),
        ({"name": ""}, "name"),
        ({"name": "x", "disturbance": {"start_s": 4, "end_s": 3}}, "start_s"),
    ],
)
def test_malformed_scenarios(data, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        scenario = Scenario.from_dict(data)
        # Geometry errors (unreachable path) surface when the reference is built.
        from testbed.arm.reference import sample_trajectory

        sample_trajectory(scenario.path, 1e-3, scenario.duration_s)


def test_scenario_round_trips_through_json(tmp_path: Path) -> None:
    scenario = SCENARIOS.get("paper")
    path = tmp_path / "s.json"
    path.write_text(json.dumps(scenario.to_dict()))
    assert load_scenario_file(path) == scenario


def test_unknown_scenario_lists_valid_names() -> None:
    with pytest.raises(ScenarioError, match="valid: nominal, uncertain"):
        SCENARIOS.get("nope")


def test_negative_seed() -> None:
    with pytest.raises(ScenarioError, match="seed"):
        SCENARIOS.get("paper").realize(-3)


@pytest.mark.parametrize(
    "argv,match",
    [
        (["run", "--scenario", "nope", "--controller", "pd"], "unknown scenario 'nope'; valid"),
        (["run", "--scenario", "paper", "--controller", "zz"], "unknown controller 'zz'; valid"),
        (["run", "--scenario", "missing.json", "--controller", "pd"], "does not exist"),
        (["run", "--scenario", "paper", "--controller", "missing.npz"], "does not exist"),
    ],
)
def test_cli_errors_are_one_line(argv, match: str, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err
    assert pytest.importorskip("re").search(match, err), err


def test_cli_bad_json_file(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["run", "--scenario", str(bad), "--controller", "pd"]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_cli_process_exits_nonzero_without_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "testbed", "run", "--scenario", "nope", "--controller", "pd"],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "unknown scenario" in proc.stderr


def test_cli_run_writes_metrics(tmp_path: Path, capsys) -> None:
    scenario = tmp_path / "short.json"
    data = SCENARIOS.get("nominal").to_dict() | {"duration_s": 0.5, "settle_window_s": [0, 0.5]}
    scenario.write_text(json.dumps(data))
    assert main(["run", "--scenario", str(scenario), "--controller", "pd", "--out",
                 str(tmp_path / "o")]) == 0
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    from testbed.runner.metrics import REQUIRED_KEYS

    assert set(REQUIRED_KEYS) <= set(metrics)
    assert "RMSE [mm]" in capsys.readouterr().out
