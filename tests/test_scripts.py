"""The user scripts in scripts/: each run as a subprocess, its outputs checked against the library.

Every check ties a script's output to an independent computation: the custom scenario's metrics
to a direct ``simulate`` of a scenario built here with ``dataclasses.replace``, the sweep's rows
to direct runs at the same corners, the inspected mu peak to the peak recorded at synthesis.
Runs are cut to 2.5 s, past the obstacle pass at ~2.1 s, so min h is the one of the full run.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from conftest import paper_corner
from controllers.lti.spec import load_lti
from controllers.registry import SYNTHESIZED_DIR, make_controller
from testbed.design.stored import load_analysis
from testbed.media.render import read_mp4
from testbed.runner import simulate
from testbed.scenarios import SCENARIOS, Scenario, Uncertainty

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
DURATION = 2.5
#: Metrics that are wall-clock timings, not physics: they differ between any two runs.
TIMINGS = ("cpu_ms_mean", "cpu_ms_p95", "cpu_ms_max")


def run_script(name: str, *args: str) -> str:
    """Run ``scripts/NAME.py ARGS`` in a fresh interpreter; return its stdout."""
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / f"{name}.py"), *args], capture_output=True, text=True,
        timeout=120, env={**os.environ, "MUJOCO_GL": "egl"}, check=False,
    )
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def load_script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"script_{name}", SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def same(a: Any, b: Any) -> bool:
    """Equal, NaN equal to NaN (JSON round trip of metrics)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


def test_custom_scenario_metrics_and_video_match_a_direct_run(tmp_path: Path) -> None:
    out = run_script("custom_scenario", "--out", str(tmp_path), "--duration", str(DURATION))
    # The script's overrides mean what they say: paper with every link at the +20 % corner.
    heavy = Uncertainty(mode="fixed", mass_scale=(1.2, 1.2, 1.2), inertia_scale=(1.2, 1.2, 1.2))
    expected = dataclasses.replace(SCENARIOS.get("paper"), name="paper_heavy", uncertainty=heavy,
                                   duration_s=DURATION, settle_window_s=(0.0, DURATION))
    written = Scenario.from_dict(json.loads((tmp_path / "scenario.json").read_text()))
    assert written == expected

    # Recording the video left the run alone: same metrics as a run without a recorder.
    direct = simulate(expected, make_controller("dsa_mu"), 0)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    reference = json.loads(json.dumps(direct.metrics))
    assert metrics.keys() == reference.keys()
    # code_version names the sources each process imported (one checkout in CI: equal)
    for key in reference.keys() - {*TIMINGS, "code_version"}:
        assert same(metrics[key], reference[key]), key
    assert metrics["code_version"].startswith("0.1.0+")
    assert metrics["mass_scale"] == metrics["inertia_scale"] == [1.2, 1.2, 1.2]
    # The certified design stays outside the safety ring at the heavy corner.
    assert not metrics["diverged"] and metrics["min_h_m"] >= 0 and not metrics["safety_violation"]
    assert f"{1e3 * metrics['rmse_m']:.4g}" in out and f"{1e3 * metrics['min_h_m']:.4g}" in out

    # Frame rule: N control steps at stride round(1 / (30 fps * 1 ms)) = 33 give ceil(N / 33).
    video = read_mp4(tmp_path / "run.mp4").frames
    assert video.shape == (math.ceil(len(direct.log.t) / 33), 480, 640, 3)


def test_mass_corner_sweep_rows_match_direct_runs(tmp_path: Path) -> None:
    run_script("mass_corner_sweep", "--out", str(tmp_path), "--controllers", "dsa_mu,mu",
               "--corners", "uniform", "--duration", str(DURATION))
    with open(tmp_path / "corners.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    table = json.loads((tmp_path / "corners.json").read_text())
    assert table["settings"]["duration_s"] == DURATION and len(table["rows"]) == len(rows) == 6
    assert [(r["corner"], r["controller"]) for r in table["rows"]] == [
        (c, n) for c in ("nominal", "0.8/0.8/0.8", "1.2/1.2/1.2") for n in ("dsa_mu", "mu")]
    for csv_row, json_row in zip(rows, table["rows"], strict=True):
        assert float(csv_row["rmse_m"]) == json_row["rmse_m"]  # repr round trip: exact
        assert float(csv_row["min_h_m"]) == json_row["min_h_m"]
    by_key = {(r["corner"], r["controller"]): r for r in table["rows"]}

    # Rows equal direct runs of the same corners, built independently (tests/conftest.py).
    for corner, label, name in (((1.0, 1.0, 1.0), "nominal", "dsa_mu"),
                                ((1.0, 1.0, 1.0), "nominal", "mu"),
                                ((1.2, 1.2, 1.2), "1.2/1.2/1.2", "mu")):
        direct = simulate(paper_corner(corner, duration_s=DURATION), make_controller(name), 0)
        row = by_key[(label, name)]
        assert (row["link1"], row["link2"], row["link3"]) == corner
        for key in ("rmse_m", "max_error_m", "min_h_m", "min_clearance_m", "safety_violation",
                    "collision", "diverged"):
            assert same(row[key], direct.metrics[key]), (label, name, key)

    # The paper's claim at the corners: dsa_mu keeps h >= 0, mu (no safety input) does not.
    for label in ("nominal", "0.8/0.8/0.8", "1.2/1.2/1.2"):
        assert by_key[(label, "dsa_mu")]["min_h_m"] >= 0
        assert by_key[(label, "mu")]["min_h_m"] < 0 and by_key[(label, "mu")]["safety_violation"]
    # The plant really changed between corners (the rows are not copies of nominal).
    assert len({by_key[(c, "mu")]["rmse_m"] for c in ("nominal", "0.8/0.8/0.8",
                                                       "1.2/1.2/1.2")}) == 3
    width, height = png_size(tmp_path / "corners.png")
    assert width > 300 and height > 300


def test_mass_corner_sweep_corner_sets() -> None:
    corners = load_script("mass_corner_sweep").corners
    every = corners("all")
    assert every[0] == (1.0, 1.0, 1.0) and len(set(every)) == 9
    assert all(set(c) <= {0.8, 1.2} for c in every[1:])  # the 2^3 vertices of the +-20 % box
    assert corners("uniform") == [(1.0, 1.0, 1.0), (0.8, 0.8, 0.8), (1.2, 1.2, 1.2)]


@pytest.mark.parametrize(("name", "certified"), [("dsa_mu", True), ("dsa_mu_literal", False)])
def test_inspected_mu_peak_equals_the_recorded_one(tmp_path: Path, name: str,
                                                   certified: bool) -> None:
    out = run_script("inspect_controller", name, "--out", str(tmp_path), "--plot")
    report = json.loads((tmp_path / f"{name}_mu.json").read_text())
    spec = load_lti(SYNTHESIZED_DIR / f"{name}.npz")
    meta = spec.metadata["synthesis"]
    assert (report["order"], report["dt"], report["inputs"]) == (spec.order, spec.dt,
                                                                 list(spec.inputs))
    assert report["spectral_radius"] == pytest.approx(spec.spectral_radius, rel=1e-12)
    assert report["spectral_radius"] < 1.0  # a stable discrete controller
    assert report["recorded_mu_peak"] == meta["mu_peak"]
    # A fresh F_l(P, K) and mussv on the stored grid reproduce the synthesis' peak.
    assert report["mu_upper_peak"] == pytest.approx(meta["mu_peak"], rel=1e-6)
    assert report["certified"] is certified and (report["mu_upper_peak"] < 1.0) is certified
    assert report["lft_mismatch"] < 1e-9 and report["tustin_mismatch"] < 1e-6
    omega = np.asarray(report["omega"])
    np.testing.assert_array_equal(omega, load_analysis(SYNTHESIZED_DIR, name)["omega"])
    upper, lower = np.asarray(report["mu_upper"]), np.asarray(report["mu_lower"])
    assert upper.shape == lower.shape == omega.shape
    assert np.all(lower <= upper * (1 + 1e-9))  # a certified lower bound never exceeds the upper
    assert report["mu_lower_peak"] == pytest.approx(meta["mu_lower_peak"], rel=1e-6)
    assert f"{report['mu_upper_peak']:.10f}" in out
    assert png_size(tmp_path / f"{name}_mu.png")[0] > 300
