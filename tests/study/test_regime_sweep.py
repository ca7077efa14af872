"""The degradation sweep and the regime map (issue 12, slice 4)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from testbed.cli import main
from testbed.scenarios import SCENARIOS
from testbed.study.fmt import DOES_NOT_HOLD, HOLDS, NOT_COMPARABLE
from testbed.study.ledger.regimes import regime_map, render_regime_map
from testbed.study.regimes.files import sweep_table, write_sweep
from testbed.study.regimes.sweep import axis_points, corners, run_sweep


def _short(name: str, duration: float = 0.6):  # type: ignore[no-untyped-def]
    return dataclasses.replace(SCENARIOS.get(name), duration_s=duration,
                               settle_window_s=(0.0, duration))


def test_the_corners_are_the_eight_of_plus_minus_spread() -> None:
    c = corners(0.2)
    assert len(set(c)) == 8 and {v for k in c for v in k} == {0.8, 1.2}


def test_sweep_rows_follow_the_degradation_definition(tmp_path: Path) -> None:
    points = axis_points(_short("paper_free"), "actuation.kv_scale", [1.0, 0.1])
    result = run_sweep(points, ["pd", "ctc"], interior=1)
    assert [p["regime"] for p in result["points"]] == ["paper", "velocity_kv0.1_lap6s"]
    for row in result["rows"]:
        rc, r0 = np.array(row["rmse_corners_m"]), row["rmse_nominal_m"]
        d = 100 * (rc - r0) / r0
        assert row["worst_corner_pct"] == pytest.approx(d.max())
        assert row["worst_corner"] == list(corners(0.2)[int(np.argmax(d))])
        di = 100 * (np.array(row["rmse_interior_m"]) - r0) / r0
        assert row["mean_pct"] == pytest.approx(np.mean(np.concatenate([d, di])))
        assert not row["foreign"] and row["design_regime"] == "-"
    pd = {r["point"]: r for r in result["rows"] if r["controller"] == "pd"}
    assert pd["actuation.kv_scale=0.1"]["rmse_nominal_m"] > pd["actuation.kv_scale=1.0"][
        "rmse_nominal_m"]  # a softer servo tracks worse
    paths = write_sweep(result, tmp_path)
    assert all(p.is_file() for p in paths) and len(paths) == 5
    assert "paper Table IV" in (tmp_path / "sweep.md").read_text()


def test_a_velocity_controller_is_skipped_at_the_torque_level() -> None:
    result = run_sweep(axis_points(_short("paper_torque_free", 0.2), "path.period_s", [6.0]),
                       ["pd"], interior=0)
    assert result["rows"] == [] and "torque level" in result["skipped"][0]["reason"]


def _row(regime: str, name: str, mean: float, foreign: bool = False) -> dict:
    return {"point": regime, "point_regime": regime, "controller": name, "foreign": foreign,
            "diverged": 0, "mean_pct": mean / 2, "worst_corner_pct": mean,
            "rmse_nominal_m": 1e-3}


def test_regime_map_judges_each_regime_on_its_own_designs() -> None:
    order = {"ctc": 52.0, "mpc": 38.0, "hinf": 31.0, "mu": 25.0, "mu_cbf": 19.0, "dsa_mu": 9.0}
    rows = [_row("soft", n, v) for n, v in order.items()]
    rows += [_row("stiff", n, 0.1) for n in order]  # every design within a tenth of a point
    rows += [_row("fast", n, v, foreign=n == "dsa_mu") for n, v in order.items()]
    rows += [_row("rev", n, 60 - v) for n, v in order.items()]
    entries = regime_map({"rows": rows}, ["soft", "stiff", "fast", "rev"],
                         {"soft": {"mu": 0.73, "dsa_mu": 0.9}, "stiff": {"mu": 0.08}})
    verdict = {(e["claim"].split(" ")[0], e["regime"]): e["verdict"] for e in entries
               if "least" in e["claim"] or "robust" in e["claim"] or "ordering" in e["claim"]}
    assert verdict[("DSA-mu", "soft")] == HOLDS
    assert verdict[("DSA-mu", "stiff")] == NOT_COMPARABLE  # a tie
    assert verdict[("DSA-mu", "fast")] == NOT_COMPARABLE  # its dsa_mu is not its own
    assert verdict[("degradation", "soft")] == HOLDS
    assert verdict[("degradation", "stiff")] == NOT_COMPARABLE  # a tie
    assert verdict[("degradation", "rev")] == DOES_NOT_HOLD
    assert verdict[("robust", "soft")] == HOLDS
    assert verdict[("robust", "stiff")] == NOT_COMPARABLE  # no dsa_mu certificate
    values = {e["regime"]: e["verdict"] for e in entries if e["claim"].startswith("mu degrades")}
    assert values == {"soft": HOLDS, "stiff": DOES_NOT_HOLD, "fast": HOLDS, "rev": DOES_NOT_HOLD}
    text = render_regime_map(entries)
    assert text.splitlines()[0] == "| claim | the paper | soft | stiff | fast | rev |"
    assert "dsa_mu not in this study" in text
    lone = regime_map({"rows": [_row("one", "ctc", 5.0)]}, ["one"])
    assert {e["verdict"] for e in lone if "most" in e["claim"]} == {NOT_COMPARABLE}


def test_sweep_command_writes_its_table_and_figures(tmp_path: Path) -> None:
    status = main(["sweep", "--scenario", "paper_free", "--set", "duration=0.3", "--axis",
                   "actuation.kv_scale=1,0.3", "--controllers", "pd", "--runs", "1", "--out",
                   str(tmp_path)])
    assert status == 0
    result = json.loads((tmp_path / "sweep.json").read_text())
    assert [p["label"] for p in result["points"]] == ["actuation.kv_scale=1",
                                                      "actuation.kv_scale=0.3"]
    assert (tmp_path / "sweep_worst_corner_pct.png").is_file()
    assert sweep_table(result).startswith("| controller |")
