"""A table of bad inputs: each gets a clear error naming what was expected."""

from __future__ import annotations

import json
import re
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
    assert re.search(match, err), err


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


def _copy_controller(tmp_path: Path, name: str = "mu") -> tuple[Path, Path]:
    import shutil

    from controllers.registry import SYNTHESIZED_DIR

    npz, side = tmp_path / f"{name}.npz", tmp_path / f"{name}.json"
    shutil.copy(SYNTHESIZED_DIR / f"{name}.npz", npz)
    shutil.copy(SYNTHESIZED_DIR / f"{name}.json", side)
    return npz, side


@pytest.mark.parametrize(
    "damage,match",
    [
        (lambda npz, side: npz.write_bytes(b""), "not a readable .npz"),
        (lambda npz, side: npz.write_bytes(npz.read_bytes()[:400]), "not a readable .npz"),
        (lambda npz, side: side.write_bytes(b"\xff\xfe{\"a\": 1}"), "not UTF-8"),
        (lambda npz, side: side.write_text(side.read_text().replace('"dt": 0.001',
                                                                      '"dt": "fast"')),
         "dt must be a positive number"),
        (lambda npz, side: side.write_text("{"), "not valid JSON"),
    ],
)
def test_damaged_controller_files_get_one_line(tmp_path: Path, capsys, damage, match) -> None:
    npz, side = _copy_controller(tmp_path)
    damage(npz, side)
    assert main(["run", "--scenario", "nominal", "--set", "duration=0.1", "--controller",
                 str(npz)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and match in err, err


@pytest.mark.parametrize(
    "content,match",
    [
        (b"\xff\xfebase = 1", "not UTF-8"),
        (b"base = [", "not valid TOML"),
    ],
)
def test_bad_toml_scenario_files(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    with pytest.raises(ScenarioError, match=match):
        load_scenario_file(path)


def test_json_scenario_missing_sections_is_refused_unless_it_names_a_base(tmp_path) -> None:
    whole = SCENARIOS.get("paper").to_dict()
    partial = {k: v for k, v in whole.items() if k not in ("disturbance", "uncertainty")}
    path = tmp_path / "partial.json"
    path.write_text(json.dumps(partial))
    with pytest.raises(ScenarioError, match="lacks uncertainty, disturbance"):
        load_scenario_file(path)
    inner = dict(whole, obstacle={k: v for k, v in whole["obstacle"].items() if k != "radius"})
    path.write_text(json.dumps(inner))
    with pytest.raises(ScenarioError, match="obstacle.radius"):
        load_scenario_file(path)
    path.write_text(json.dumps({"base": "paper", "duration_s": 3.0, "settle_window_s": [0, 3]}))
    based = load_scenario_file(path)
    assert based.disturbance == SCENARIOS.get("paper").disturbance and based.duration_s == 3.0
    path.write_text(json.dumps(whole))
    assert load_scenario_file(path) == SCENARIOS.get("paper")


@pytest.mark.parametrize("argv", [
    ["run", "--scenario", "nominal", "--set", "duration=0.0005", "--controller", "pd"],
    ["reproduce", "--workers", "0", "--out", "x"],
    ["compare", "--scenario", "nominal", "--workers", "0"],
    ["montecarlo", "--scenario", "nominal", "--controllers", "pd", "--runs", "2",
     "--workers", "0", "--out", "x"],
])
def test_durations_below_one_step_and_zero_workers_are_refused(argv, capsys) -> None:
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse refuses the value itself
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and ("control period" in err or "positive integer" in err), err


def test_a_failed_video_keeps_the_metrics(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    status = main(["run", "--scenario", "nominal", "--set", "duration=0.2", "--controller", "pd",
                   "--out", str(out), "--video", "/proc/no/such/dir/run.mp4"])
    assert status == 1
    assert "video not written" in capsys.readouterr().err
    assert json.loads((out / "metrics.json").read_text())["controller"] == "pd"
