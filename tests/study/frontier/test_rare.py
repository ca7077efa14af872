"""Violation probability with its interval: plain Monte Carlo and importance sampling.

Checked against closed forms: scipy's exact binomial interval, the Gaussian density ratio,
E_q[w] = 1, and the belief-aware ideal, whose violation probability has a quadrature form
(``ideal.ideal_probability``), at margins from 4 % down to 1e-6.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from testbed.cli import main
from testbed.errors import TestbedError
from testbed.scenarios import SCENARIOS
from testbed.study.frontier import rare
from testbed.study.frontier.ideal import ideal_probability, ideal_study

PAPER = SCENARIOS.get("paper")
#: The seed sets of the estimates (disjoint from each other and from the campaigns' seeds).
SEARCH_SEEDS = list(range(2_000_000, 2_000_500))
RUN_SEEDS = list(range(1_000_000, 1_001_000))
#: Margins [m] and the probability the fine quadrature gives there (720 rays x 321 radii):
#: 3.88e-2, 4.92e-4, 7.29e-7.
MARGINS = (0.01, 0.0175, 0.025)


@pytest.fixture(scope="module")
def quadrature() -> np.ndarray:
    return ideal_probability(PAPER, MARGINS, directions=180, radii=81)


@pytest.mark.parametrize(("k", "n"), [(0, 1000), (1, 1000), (7, 200), (50, 50), (13, 5000)])
def test_clopper_pearson_is_the_exact_binomial_interval(k: int, n: int) -> None:
    lo, hi = rare.clopper_pearson(k, n, 0.95)
    ref = stats.binomtest(k, n).proportion_ci(0.95, method="exact")
    assert (lo, hi) == pytest.approx((ref.low, ref.high), rel=1e-9, abs=1e-15)
    if k == 0:  # the closed form of zero violations: 1 - (alpha / 2)^(1 / n)
        assert hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-12)


def test_the_proposal_moves_the_belief_draw_and_the_weight_is_its_density_ratio() -> None:
    mu, c, seeds = np.array([1.5, -0.5]), 0.8, list(range(40))
    shifted = rare.proposal(PAPER, mu, c)
    sigma, true = PAPER.obstacle.belief_error_std_m, np.array(PAPER.obstacle_centre)
    z = np.array([PAPER.belief_draw(s) for s in seeds])
    y = np.array([(shifted.realize(s).obstacle_belief - true) / sigma for s in seeds])
    np.testing.assert_allclose(y, c * z + mu, rtol=0, atol=1e-12)
    np.testing.assert_allclose(z, [(PAPER.realize(s).obstacle_belief - true) / sigma
                                   for s in seeds], rtol=0, atol=1e-12)
    target = stats.multivariate_normal(np.zeros(2)).pdf(y)
    q = stats.multivariate_normal(mu, c * c * np.eye(2)).pdf(y)
    np.testing.assert_allclose(rare.weights(seeds, mu, c), target / q, rtol=1e-10)
    # the other random inputs are untouched: same masses, same noise stream
    a, b = PAPER.realize(3), shifted.realize(3)
    assert np.array_equal(a.mass_scale, b.mass_scale)
    assert a.noise_rng.normal() == b.noise_rng.normal()


def test_the_weights_average_to_one_under_the_proposal() -> None:
    w = rare.weights(range(20_000), (1.2, 0.7), 1.1)
    assert abs(w.mean() - 1.0) < 4 * w.std() / np.sqrt(w.size)
    assert w.std() > 0.5  # a real reweighting, not all ones


def test_plain_monte_carlo_agrees_with_the_quadrature_where_it_resolves(
        quadrature: np.ndarray) -> None:
    violated = ideal_study(PAPER, range(4000), [MARGINS[0]]).violated[:, 0]
    plain = rare.plain_estimate(violated, level=0.99)
    assert 0.02 < plain.probability < 0.06 and plain.violations > 100
    assert plain.lower <= quadrature[0] <= plain.upper


@pytest.mark.parametrize("index", range(len(MARGINS)))
def test_importance_sampling_agrees_with_the_quadrature(index: int,
                                                        quadrature: np.ndarray) -> None:
    """From 4 % to 1e-6 with 1000 runs; plain Monte Carlo sees nothing below ~3e-3."""
    est = rare.estimate(PAPER, rare.ideal_evaluator(MARGINS[index]), RUN_SEEDS, SEARCH_SEEDS,
                        level=0.99)
    assert est.method == "importance" and est.violations > 100 and est.effective_runs > 5
    assert est.lower <= quadrature[index] <= est.upper
    assert est.upper - est.lower < 1.5 * quadrature[index]  # an interval that decides


def test_the_quadrature_is_converged() -> None:
    coarse = ideal_probability(PAPER, [0.015], directions=60, radii=41)
    fine = ideal_probability(PAPER, [0.015], directions=120, radii=81)
    assert coarse[0] == pytest.approx(fine[0], rel=0.03)
    assert fine[0] == pytest.approx(2.668e-3, rel=0.01)  # 720 rays x 321 radii


def test_the_estimate_is_deterministic_under_its_seeds() -> None:
    runs = [rare.estimate(PAPER, rare.ideal_evaluator(0.015), RUN_SEEDS[:300],
                          SEARCH_SEEDS[:300]) for _ in range(2)]
    assert runs[0] == runs[1]


def test_bad_requests_are_refused() -> None:
    no_belief = dataclasses.replace(
        PAPER, obstacle=dataclasses.replace(PAPER.obstacle, belief_error_std_m=0.0))
    with pytest.raises(TestbedError, match="no obstacle belief error"):
        rare.proposal(no_belief, (1.0, 0.0))
    with pytest.raises(TestbedError, match="2 finite numbers"):
        rare.weights([0, 1], (np.nan, 0.0))
    with pytest.raises(TestbedError, match="scale is a finite number > 0"):
        rare.weights([0, 1], (0.0, 0.0), 0.0)
    with pytest.raises(TestbedError, match="confidence level"):
        rare.clopper_pearson(0, 10, 1.0)
    with pytest.raises(TestbedError, match="one violation flag per seed"):
        rare.importance_estimate([True], [0, 1], (0.0, 0.0))
    with pytest.raises(TestbedError, match="cross-entropy"):  # a region the ideal never enters
        rare.cross_entropy_shift(PAPER, lambda s, seeds: np.ones(len(seeds)), SEARCH_SEEDS[:50],
                                 max_iter=2)


def test_the_violation_command_writes_a_record_that_names_what_it_rests_on(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["violation", "--scenario", "paper", "--set", "duration=2.5", "--controller",
            "pd_repulsive@0.01", "--runs", "40", "--search-runs", "40", "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "pd_repulsive@0.01 on paper+custom: P(min h < 0) = " in out and "importance" in out
    record = json.loads((tmp_path / "violation.json").read_text())
    est = record["estimate"]
    assert est["method"] == "importance" and est["runs"] == 40 and est["level"] == 0.95
    assert 0 < est["lower"] <= est["probability"] <= est["upper"] <= 1
    assert record["seeds"] == {"campaign_seed": 0, "runs": 40, "search_campaign_seed": 1,
                               "search_runs": 40}
    assert record["code"]["source_sha256"] and record["search"][-1]["level_m"] == 0.0
    with pytest.raises(SystemExit):
        main([*args[:-2], "--level", "1.5"])
    assert main(["violation", "--controller", "nope"]) == 2


@pytest.mark.slow
def test_importance_sampling_of_a_design_agrees_with_plain_monte_carlo() -> None:
    """``mu_cbf_aw@0.01`` on `paper` cut to 3 s: about 3.5 %, where 3000 plain runs resolve it.

    Measured: plain 3.53 % [2.90, 4.26] (3000 runs, 107 s), importance 3.78 % [3.04, 4.53]
    (600 runs + 600 for the search, 53 s).
    """
    scenario = dataclasses.replace(PAPER, duration_s=3.0, settle_window_s=(0.0, 3.0))
    evaluate = rare.controller_evaluator("mu_cbf_aw@0.01", nthread=2)
    plain = rare.plain_estimate(rare.as_min_h(evaluate(scenario, range(3000))) < 0)
    est = rare.estimate(scenario, evaluate, RUN_SEEDS[:600], SEARCH_SEEDS[:300])
    assert 0.01 < plain.probability < 0.06 and est.effective_runs > 20
    assert est.lower <= plain.upper and plain.lower <= est.upper  # the intervals overlap


def test_the_ideal_is_matched_at_a_stated_level() -> None:
    """P(violation) <= 1e-3 from 16.4 mm on (the quadrature: 2.67e-3 at 15, 4.9e-4 at 17.5 mm)."""
    from testbed.study.frontier.ideal import ideal_margin_at_level

    m = ideal_margin_at_level(PAPER, 1e-3, resolution_m=2.5e-4, upper_m=0.025, directions=60,
                              radii=61)
    assert 0.015 < m < 0.0175
    p_at, p_below = ideal_probability(PAPER, [m, m - 2.5e-4], directions=60, radii=61)
    assert p_at <= 1e-3 < p_below
