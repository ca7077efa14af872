"""The comparison study: definitions, Monte Carlo determinism, the ledger's verdict rules."""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest

from conftest import mc_row, shortened
from testbed import cli
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.scenarios import SCENARIOS, ObstacleSpec
from testbed.study.compare.mc_stats import mc_stats
from testbed.study.compare.study import (
    degradation_pct,
    monte_carlo,
    run_study,
    safety_induced_rmse,
    study_run,
    success_threshold,
    uncertainty_free,
)
from testbed.study.ledger import build_ledger

VERDICTS = {"holds", "does not hold", "not comparable", "tie"}


def test_uncertainty_free_variant_changes_only_the_plant() -> None:
    paper = SCENARIOS.get("paper")
    free = uncertainty_free(paper)
    assert free.uncertainty.mode == "none"
    assert dataclasses.replace(free, name=paper.name, uncertainty=paper.uncertainty) == paper
    a, b = paper.realize(7), free.realize(7)
    np.testing.assert_array_equal(b.mass_scale, np.ones(3))
    assert not np.allclose(a.mass_scale, 1.0)
    # same seed: same obstacle belief and the same noise stream
    np.testing.assert_array_equal(a.obstacle_belief, b.obstacle_belief)
    np.testing.assert_array_equal(a.noise_rng.standard_normal(5), b.noise_rng.standard_normal(5))


def test_safety_induced_rmse_matches_the_geometry() -> None:
    """Independent check: distance of the reference point p_ref (not q) to the safe set."""
    paper = SCENARIOS.get("paper")
    traj = sample_trajectory(paper.path, CONTROL_PERIOD_S, paper.duration_s)
    n = int(round(paper.duration_s / CONTROL_PERIOD_S))
    dist = np.linalg.norm(traj.p[:n] - np.array(paper.obstacle_centre), axis=1)
    ring = paper.obstacle.radius + paper.obstacle.safety_distance
    expected = np.sqrt(np.mean(np.maximum(0.0, ring - dist) ** 2))
    assert safety_induced_rmse(paper) == pytest.approx(expected, rel=1e-6)
    assert 0.0 < expected < paper.obstacle.intrusion_m
    assert success_threshold(paper) == pytest.approx(2 * expected + paper.settle_band_m)
    far = dataclasses.replace(paper, obstacle=ObstacleSpec(position=(0.0, 1.5)))
    assert safety_induced_rmse(far) == 0.0
    assert success_threshold(far) == far.settle_band_m


def test_degradation_definition() -> None:
    assert degradation_pct(0.011, 0.010) == pytest.approx(10.0)
    assert degradation_pct(0.009, 0.010) == pytest.approx(-10.0)
    assert degradation_pct(None, 0.01) is None and degradation_pct(0.01, 0.0) is None


def test_success_rule_counts_each_failure_mode() -> None:
    rows = [mc_row(0.010), mc_row(0.030), mc_row(0.010, safety_violation=True, min_h_m=-0.01),
            mc_row(0.010, collision=True, safety_violation=True, min_clearance_m=-0.01),
            mc_row(0.010, diverged=True), {**mc_row(0.0), "rmse_m": None, "failure": "X: y"}]
    stats = mc_stats(rows, threshold=0.020, safe_rmse=0.008, band=0.003)
    assert stats["success_rate"] == pytest.approx(1 / 6)
    assert stats["success_rate_no_collision"] == pytest.approx(2 / 6)  # h < 0 allowed
    # a diverged run is a failed run too: out of every metric, in every rate's denominator
    assert stats["failed"] == 2 and stats["diverged"] == 1 and stats["completed"] == 4
    assert stats["safety_violation_rate"] == pytest.approx(2 / 6)
    assert stats["success_sensitivity"]["4"] == pytest.approx(2 / 6)  # 0.035 > 0.030
    assert stats["min_h_min_m"] == -0.01 and stats["min_clearance_min_m"] == -0.01
    failed = mc_stats([{**mc_row(0.0), "rmse_m": None, "min_h_m": None, "min_clearance_m": None,
                        "failure": "X: y"}], 0.02, 0.008, 0.003)
    assert failed["rmse_mean_m"] is None and failed["rmse_std_m"] is None
    assert failed["success_rate"] == 0.0 and failed["failed"] == 1


def test_study_run_is_a_pure_function_of_its_arguments() -> None:
    scenario = shortened("paper", 0.5)
    a, b = study_run(scenario, "pd", 4), study_run(scenario, "pd", 4)
    for key in ("rmse_m", "min_h_m", "tv_u", "du_max", "mass_scale"):
        assert a[key] == b[key]
    assert len(a["cpu_s"]) == 500 and a["du_max"] > 0


def _strip_timing(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.startswith("cpu_ms")} for r in rows]


def test_twenty_run_monte_carlo_is_reproducible(tmp_path) -> None:
    """Batched lockstep (dsa_mu) and the process pool (mu_cbf) paths, 20 runs of 1.2 s."""
    scenario = shortened("paper", 1.2)
    names = ("dsa_mu", "mu_cbf")
    first = monte_carlo(scenario, names, 20, tmp_path / "a", seed=11, workers=2)
    again = monte_carlo(scenario, names, 20, tmp_path / "b", seed=11, workers=2)
    other = monte_carlo(scenario, names, 20, tmp_path / "c", seed=12, workers=2)
    assert len(first) == 40 and all(r["failure"] is None for r in first)
    assert _strip_timing(first) == _strip_timing(again)
    assert [r["seed"] for r in first] != [r["seed"] for r in other]
    for name in names:
        ra = [r["rmse_m"] for r in first if r["controller"] == name]
        rc = [r["rmse_m"] for r in other if r["controller"] == name]
        assert len(set(ra)) == 20 and ra != rc  # every realization differs, and per seed


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    """The study end to end on a 3 s `paper`, three controllers, 3 Monte Carlo runs."""
    out = tmp_path_factory.mktemp("study")
    scenario = dataclasses.replace(shortened("paper", 3.0), name="paper3")
    return out, run_study(scenario, ("mu", "mu_cbf", "dsa_mu"), out, runs=3, seed=0,
                          timing_seeds=(0, 1), workers=2)


def test_study_writes_tables_and_ledger(small_study) -> None:
    out, result = small_study
    stored = json.loads((out / "comparison.json").read_text())
    assert stored["ledger"] == result["ledger"] and stored["runs"] == 3
    md = (out / "comparison.md").read_text()
    for title in ("Table II", "Table IV", "Table V", "Claims ledger"):
        assert title in md
    assert {e["verdict"] for e in result["ledger"]} <= VERDICTS
    claims = [e["claim"] for e in result["ledger"]]
    assert any("35.5 %" in c for c in claims) and any("0.68 ms" in c for c in claims)
    # missing controllers are stated, not guessed
    ctc = [e for e in result["ledger"] if e["claim"].startswith("CTC has")][0]
    assert ctc["verdict"] == "not comparable" and "ctc not in this study" in ctc["reason"]
    # the single runs are the runner's numbers
    assert result["single"]["mu"]["min_h_m"] < 0 <= result["single"]["dsa_mu"]["min_h_m"]
    # mu-CBF has no mu analysis of its own and does not borrow mu's
    assert result["robustness"]["mu_cbf"]["robust_stability"] is None
    assert result["robustness"]["mu_cbf"]["note"].startswith("not analysed")
    assert result["table_v"]["mu"]["safety_violation_rate"] == 1.0


def test_ledger_verdicts_follow_the_numbers(small_study) -> None:
    """The rules, on edited numbers: a 35.5 % reduction holds, a 2 % one does not."""
    _, result = small_study
    r = copy.deepcopy(result)

    def verdict(claim_start: str) -> str:
        return next(e for e in build_ledger(r) if e["claim"].startswith(claim_start))["verdict"]

    r["table_v"]["dsa_mu"]["rmse_mean_m"] = 0.0080
    r["table_v"]["mu_cbf"]["rmse_mean_m"] = 0.0124
    r["single"]["dsa_mu"]["rmse_m"], r["single"]["mu_cbf"]["rmse_m"] = 0.0080, 0.0124
    assert verdict("DSA-mu reduces RMSE") == "holds"
    r["table_v"]["dsa_mu"]["rmse_mean_m"] = 0.98 * 0.0124
    assert verdict("DSA-mu reduces RMSE") == "does not hold"
    r["cpu_single_run"]["dsa_mu"]["mean_ms"] = 0.9
    assert verdict("CPU time 0.68 ms") == "does not hold"
    r["single"]["dsa_mu"]["min_h_m"] = 0.0152
    assert verdict("Table II DSA-mu") == "holds"
    r["single"]["dsa_mu"]["min_h_m"] = -0.001
    assert verdict("Table II DSA-mu") == "does not hold"


def test_compare_command_refuses_unknown_controllers(tmp_path, capsys) -> None:
    status = cli.main(["compare", "--scenario", "paper", "--controllers", "mu,nope",
                       "--out", str(tmp_path), "--runs", "1"])
    assert status == 2 and "unknown controller 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "comparison.json").exists()
