"""The belief-aware limit on `paper` over the campaign's 1000 belief draws (frontier.ideal).

Reference numbers (an independent check, campaign seeds of ``CampaignSpec(paper, ..., 1000,
seed=0).seeds()``): margin 0 -> mean RMSE 7.95 mm, 60.4 % of runs with min h_true < 0;
1 cm -> 11.4 mm, 3.7 %; 1.5 cm -> 13.2 mm, 0.4 %; 1.75 cm -> 14.1 mm, 0 %. The study is
deterministic, so the tolerance only covers the rounding of those numbers: RMSE within
0.05 mm, rate within 0.05 percentage points (half a run in a thousand: the count is exact).
"""

from __future__ import annotations

import numpy as np
import pytest

from testbed.arm.projection import disc_barrier, project_outside_disc
from testbed.arm.reference import sample_trajectory
from testbed.scenarios import SCENARIOS
from testbed.study.frontier.ideal import DEFAULT_MARGINS_M, IdealStudy, campaign_seeds, ideal_study

#: (margin [m], mean ideal RMSE [m], violation rate) from the independent check.
REFERENCE = [(0.0, 7.95e-3, 0.604), (0.01, 11.4e-3, 0.037), (0.015, 13.2e-3, 0.004),
             (0.0175, 14.1e-3, 0.0)]
RMSE_TOL_M, RATE_TOL = 0.05e-3, 0.0005


@pytest.fixture(scope="module")
def study() -> IdealStudy:
    scenario = SCENARIOS.get("paper")
    return ideal_study(scenario, campaign_seeds(scenario, 1000))


def test_reference_numbers_over_the_campaign_seeds(study: IdealStudy) -> None:
    result = study
    assert result.rmse_m.shape == (1000, len(DEFAULT_MARGINS_M))
    for margin, rmse, rate in REFERENCE:
        i = int(np.flatnonzero(np.isclose(result.margins_m, margin))[0])
        assert np.mean(result.rmse_m[:, i]) == pytest.approx(rmse, abs=RMSE_TOL_M)
        assert result.violation_rate[i] == pytest.approx(rate, abs=RATE_TOL)
    assert result.smallest_safe_margin() == pytest.approx(0.0175)
    q = result.min_h_quantile(0.001)
    assert np.all(np.diff(q) > 0)  # more margin, more clearance in the worst 0.1 %
    assert q[np.isclose(result.margins_m, 0.0175)][0] > 0


def test_window_rmse_exceeds_the_run_rmse(study: IdealStudy) -> None:
    result = study
    assert np.all(result.window_rmse_m > result.rmse_m)  # all the error is in the window
    assert np.array_equal(result.violated, result.min_h_m < 0)
    rows = result.table()
    assert rows[0]["violation_rate"] == pytest.approx(0.604, abs=RATE_TOL)
    assert [r["margin_m"] for r in rows] == pytest.approx(list(DEFAULT_MARGINS_M))


def test_a_few_seeds_agree_with_the_explicit_projection(study: IdealStudy) -> None:
    result = study
    scenario = SCENARIOS.get("paper")
    p = sample_trajectory(scenario.path, 0.001, scenario.duration_s).p
    ring = scenario.obstacle.radius + scenario.obstacle.safety_distance
    for j in (0, 17, 999):
        real = scenario.realize(int(result.seeds[j]))
        for i in (0, 20, 35):
            proj = project_outside_disc(p, real.obstacle_belief, ring, result.margins_m[i])
            rmse = np.sqrt(np.mean(np.sum((proj - p) ** 2, axis=1)))
            assert result.rmse_m[j, i] == pytest.approx(rmse, rel=1e-9)
            min_h = disc_barrier(proj, real.obstacle_true, ring).min()
            assert result.min_h_m[j, i] == pytest.approx(min_h, abs=1e-12)
