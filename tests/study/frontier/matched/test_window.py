"""The safety window: a run cut after the obstacle's pass decides min h as the whole run does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.registry import make_controller
from testbed.runner.batched import batch_metrics
from testbed.scenarios import SCENARIOS
from testbed.study.frontier.matched.window import (
    outside_window,
    reference_clearance,
    safety_window,
    windowed,
)

PAPER = SCENARIOS.get("paper")


def test_the_paper_window_closes_after_the_pass_and_the_reference_stays_clear() -> None:
    end = safety_window(PAPER)
    assert end == pytest.approx(3.124, abs=1e-9)  # leaves 5 cm at 2.824 s, + 0.3 s
    t, clearance = reference_clearance(PAPER)
    assert clearance[t > end].min() > 0.07  # 7.7 cm: no tracking error here comes close
    cut = windowed(PAPER)
    assert cut.duration_s == end and cut.settle_window_s == (0.0, end)


def test_a_reference_near_the_obstacle_at_the_end_keeps_the_whole_run() -> None:
    near_end = dataclasses.replace(PAPER, obstacle=dataclasses.replace(PAPER.obstacle,
                                                                       angle=0.6))
    assert safety_window(near_end) == near_end.duration_s
    assert windowed(near_end) is near_end


def test_cut_runs_give_the_whole_runs_min_h_bit_for_bit() -> None:
    """dsa_mu_task at a small knob (some runs violate): 12 seeds, cut and whole."""
    seeds = list(range(12))
    design = make_controller("dsa_mu_task@0.012")
    whole = batch_metrics(PAPER, design, seeds, nthread=2)
    cut = batch_metrics(windowed(PAPER), design, seeds, nthread=2)
    assert outside_window(PAPER, [r["min_h_t_s"] for r in whole]) == 0
    np.testing.assert_array_equal([r["min_h_m"] for r in cut], [r["min_h_m"] for r in whole])
    assert min(r["min_h_m"] for r in whole) < 0.004  # a knob where the margin is thin
