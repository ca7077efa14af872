"""Inputs that used to pass silently: knob values, empty names, tiny .mat files, non-finite JSON,
SIGTERM outside a campaign, controller names that are paths."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from controllers.lti.matlab import load_mat
from controllers.registry import SYNTHESIZED_DIR
from testbed.campaign.manifest import json_text
from testbed.cli import main
from testbed.errors import ControllerError

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["--scenario", "paper", "--set", "duration=0.05"]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


@pytest.mark.parametrize("content", [b"", b"MAT", b"\x00" * 3], ids=["empty", "MAT", "zeros"])
def test_a_tiny_mat_file_is_one_line(tmp_path: Path, content: bytes, capsys) -> None:
    path = tmp_path / "K.mat"
    path.write_bytes(content)
    path.with_suffix(".toml").write_text('command_level = "velocity"\n'
                                         'inputs = ["tracking_error"]\n')
    with pytest.raises(ControllerError, match="not a readable MATLAB .mat file"):
        load_mat(path)
    assert main(["run", *SHORT, "--controller", str(path)]) == 2
    assert "not a readable MATLAB .mat file" in _one_line_error(capsys)


@pytest.mark.parametrize("names", ["", " ", ",", "pd,", " ,pd"])
def test_an_empty_controller_list_is_refused(tmp_path: Path, names: str, capsys) -> None:
    out = tmp_path / "X"
    assert main(["run", *SHORT, "--controller", names, "--out", str(out)]) == 2
    assert "--controllers needs one or more names" in _one_line_error(capsys)
    assert not out.exists()


def test_controller_paths_never_write_outside_out(tmp_path: Path, monkeypatch) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    for suffix in (".npz", ".json"):
        (mine / f"K{suffix}").write_bytes((SYNTHESIZED_DIR / f"hinf{suffix}").read_bytes())
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    before = {p for p in tmp_path.rglob("*")}
    for name in ("../mine/K.npz", str(mine / "K.npz")):
        assert main(["run", *SHORT, "--controller", f"pd,{name}", "--out", "o"]) == 0
    made = {p for p in tmp_path.rglob("*")} - before
    assert made and all(p.is_relative_to(work / "o") for p in made), sorted(made)
    assert (work / "o" / "mine_K.npz" / "metrics.json").is_file()


@pytest.mark.parametrize("margin", ["nan", "inf", "-0.01", "abc", "1e3"])
def test_run_margin_is_refused_by_the_knob_rule(margin: str, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["run", *SHORT, "--controller", "dsa_mu", "--margin", margin])
    assert stop.value.code == 2
    assert "--margin: the safety knob must be a finite number" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["run", *SHORT, "--controller", "dsa_mu", "--margin", "0"], "h_act must be"),
    (["run", *SHORT, "--controller", "dsa_mu@0"], "h_act must be"),
    (["montecarlo", "--runs", "2", "--controllers", "pd,dsa_mu@0", *SHORT], "h_act must be"),
    (["montecarlo", "--runs", "2", "--controllers", "dsa_mu@nan", *SHORT], "finite number"),
    (["montecarlo", "--runs", "2", "--controllers", "mu@0.02", *SHORT], "no safety knob"),
    (["frontier", "--runs", "2", "--controllers", "dsa_mu", "--grid", "h_act=0", *SHORT],
     "h_act must be"),
    (["frontier", "--runs", "2", "--controllers", "mu_cbf", "--grid", "mu_cbf=nan", *SHORT],
     "finite number"),
    (["frontier", "--runs", "2", "--controllers", "mu_cbf", "--grid", "d_m=-0.01", *SHORT],
     "finite number"),
    (["frontier", "--runs", "2", "--controllers", "mu", *SHORT], "no safety knob"),
    (["falsify", "--controller", "dsa_mu@0", "--budget", "4", *SHORT], "h_act must be"),
    (["falsify", "--controller", "dsa_mu@-1", "--budget", "4", *SHORT], "finite number"),
], ids=["run-margin-0", "run-dsa_mu@0", "montecarlo-dsa_mu@0", "montecarlo-dsa_mu@nan",
        "montecarlo-mu@0.02", "frontier-h_act=0", "frontier-mu_cbf=nan", "frontier-d_m=-0.01",
        "frontier-mu", "falsify-dsa_mu@0", "falsify-dsa_mu@-1"])
def test_every_command_refuses_a_bad_knob_up_front(tmp_path: Path, argv, words, capsys) -> None:
    out = tmp_path / "out"
    start = time.monotonic()
    assert main([*argv, "--out", str(out)]) == 2
    err = _one_line_error(capsys)
    assert words in err, err
    assert time.monotonic() - start < 30 and not (out / "results").exists()


def test_json_outputs_hold_no_infinity_or_nan(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    assert main(["run", "--scenario", "paper", "--set", "obstacle.position=[1e308,1e308]",
                 "--set", "duration=0.05", "--controller", "pd", "--out", str(out)]) == 0

    def refuse(text: str) -> None:
        raise AssertionError(f"{text} in JSON")

    metrics = json.loads((out / "metrics.json").read_text(), parse_constant=refuse)
    assert metrics["min_clearance_m"] is None
    assert metrics["nonfinite"]["min_clearance_m"] == "Infinity"
    text = json_text({"a": float("nan"), "b": [1.0, -float("inf")], "c": {"d": float("inf")}})
    assert json.loads(text, parse_constant=refuse) == {
        "a": None, "b": [1.0, None], "c": {"d": None},
        "nonfinite": {"a": "NaN", "b[1]": "-Infinity", "c.d": "Infinity"}}


DRIVER = """
import sys, time
from pathlib import Path
from controllers import registry
from controllers.baselines import VelocityPD


class Marked(VelocityPD):
    name = "marked"

    def step(self, obs):
        Path(sys.argv[1]).touch()
        time.sleep(0.01)
        return super().step(obs)


registry.BUILTIN["marked"] = Marked
if __name__ == "__main__":
    from testbed.cli import main

    sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("sig, words", [(signal.SIGTERM, "interrupted (SIGTERM)"),
                                        (signal.SIGINT, "interrupted")])
def test_a_signal_outside_a_campaign_prints_one_line(tmp_path: Path, sig, words) -> None:
    driver, mark = tmp_path / "driver.py", tmp_path / "stepping"
    driver.write_text(DRIVER)
    proc = subprocess.Popen([sys.executable, str(driver), str(mark), "run", "--scenario",
                             "paper", "--controller", "marked"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.monotonic() + 90
        while not mark.exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.02)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err.strip() == words
