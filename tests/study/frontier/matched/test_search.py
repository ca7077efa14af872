"""The sequential knob search: against a closed form, and on the ideal against its quadrature.

A synthetic design with a known violation probability (a half-plane of the belief draw:
min h = m - a - b (z . u), so P(m) = Phi(-(m - a) / b) exactly) checks the search's logic
without simulation; the belief-aware ideal (min h in closed form) checks it against the exact
quadrature on two independent seed sets.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from testbed.scenarios import SCENARIOS, Scenario
from testbed.study.frontier.ideal import campaign_seeds, ideal_margin_at_level
from testbed.study.frontier.matched.points import IdealRuns, PointRuns
from testbed.study.frontier.matched.records import SearchSettings
from testbed.study.frontier.matched.search import search_knob
from testbed.study.frontier.matched.window import windowed
from testbed.study.frontier.rare import _draws

PAPER = SCENARIOS.get("paper")
#: The synthetic design: violation when z . U > (m - A) / B.
A, B, U = 0.005, 0.004, np.array([0.6, 0.8])


class HalfPlane(PointRuns):
    """min h = m - A - B (y . U) for the (proposal's) belief draw y of each seed."""

    def __init__(self) -> None:
        super().__init__(Path("."), "half-plane")
        self.calls: list[tuple[float, int]] = []

    def min_h(self, scenario: Scenario, margin_m: float, runs: int, campaign_seed: int
              ) -> tuple[list[int], np.ndarray]:
        seeds = campaign_seeds(scenario, runs, campaign_seed)
        sigma = PAPER.obstacle.belief_error_std_m
        offset = np.asarray(scenario.obstacle.belief_offset_m) / sigma
        c = scenario.obstacle.belief_error_std_m / sigma
        y = c * _draws(seeds) + offset
        self.runs += runs
        self.calls.append((margin_m, campaign_seed))
        return seeds, margin_m - A - B * (y @ U)


def exact(m: float) -> float:
    return float(stats.norm.sf((m - A) / B))


def smallest_at_level(p_star: float, res: float) -> float:
    k = math.ceil(round((A + B * stats.norm.isf(p_star)) / res, 9))
    return round(k * res, 10)


@pytest.mark.parametrize("start", [0.005, 0.0175, 0.04])
def test_the_search_finds_the_smallest_knob_at_the_level_from_either_side(start: float) -> None:
    settings = SearchSettings(resolution_m=5e-4, block_runs=200, search_runs=200)
    result = search_knob(HalfPlane(), PAPER, start, settings)
    want = smallest_at_level(settings.p_star, settings.resolution_m)  # 17.5 mm
    assert result.margin_m is not None
    assert abs(result.margin_m - want) <= settings.resolution_m + 1e-12
    assert exact(result.margin_m) <= 1.6 * settings.p_star  # within the estimator's error
    assert result.point is not None and result.point.blocks == settings.max_blocks
    assert result.point.below  # the matched value is one judged at or below p*, on every block
    assert all(p.blocks == settings.max_blocks for p in result.points if p.below and p.decided)
    e = result.point.estimate
    assert e.lower <= exact(result.margin_m) <= e.upper
    for p in result.points:  # every verdict that the interval decided is right
        if p.decided:
            assert p.below == (exact(p.margin_m) <= settings.p_star), p


def test_a_start_at_the_matched_value_is_confirmed_by_two_values() -> None:
    settings = SearchSettings(resolution_m=5e-4, block_runs=200, search_runs=200)
    first = search_knob(HalfPlane(), PAPER, 0.005, settings)
    assert first.margin_m is not None and len(first.points) > 2
    again = search_knob(HalfPlane(), PAPER, first.margin_m, settings)
    assert again.margin_m == first.margin_m
    tried = sorted(p.margin_m for p in again.points)
    assert tried == pytest.approx([first.margin_m - settings.resolution_m, first.margin_m])


def test_a_clearly_violating_value_stops_after_one_block() -> None:
    runner = HalfPlane()
    result = search_knob(runner, PAPER, 0.005, SearchSettings())
    first = result.points[0]
    assert first.margin_m == 0.005 and not first.below and first.decided and first.blocks == 1


def test_the_floor_and_an_unreachable_level_are_named() -> None:
    floor = search_knob(HalfPlane(), PAPER, 0.03, SearchSettings(lower_m=0.025))
    assert floor.at_floor and floor.margin_m == 0.025
    none = search_knob(HalfPlane(), PAPER, 0.005, SearchSettings(upper_m=0.012))
    assert none.margin_m is None and none.point is None and not none.at_floor


def test_bad_settings_are_refused() -> None:
    from testbed.errors import TestbedError

    with pytest.raises(TestbedError, match="p\\* must be in"):
        SearchSettings(p_star=0.0)
    with pytest.raises(TestbedError, match="resolution"):
        SearchSettings(resolution_m=0.01, step_m=0.005)
    with pytest.raises(TestbedError, match="block_runs must be an integer"):
        SearchSettings(block_runs=0)
    with pytest.raises(TestbedError, match=r"max_blocks must be an integer in \[1, 100\]"):
        SearchSettings(max_blocks=10**9)


def test_two_seed_sets_give_the_same_knob_on_the_closed_form() -> None:
    found = [search_knob(HalfPlane(), PAPER, 0.01, SearchSettings(seed=seed)).margin_m
             for seed in (0, 7, 21)]
    assert None not in found and max(found) - min(found) <= 5e-4 + 1e-12, found


@pytest.mark.slow
def test_two_seed_sets_match_the_ideal_where_its_quadrature_does() -> None:
    """Independent seed sets agree, and both sit on the exact answer (about 70 s)."""
    settings = {"block_runs": 150, "search_runs": 150, "resolution_m": 5e-4}
    exact_margin = ideal_margin_at_level(windowed(PAPER), 1e-3, resolution_m=5e-4)  # 16.5 mm
    found = [search_knob(IdealRuns(), windowed(PAPER), 0.02,
                         SearchSettings(seed=seed, **settings)) for seed in (0, 7)]
    margins = [f.margin_m for f in found]
    assert None not in margins
    assert abs(margins[0] - margins[1]) <= 2 * 5e-4 + 1e-12, margins
    for m in margins:
        assert abs(m - exact_margin) <= 5e-4 + 1e-12, (margins, exact_margin)
