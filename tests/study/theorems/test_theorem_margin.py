"""Theorem 1's practical margin: the symbols read off the stored designs, w_max, the verdict."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed.errors import TestbedError
from testbed.scenarios import SCENARIOS
from testbed.study import fmt
from testbed.study.theorems.exogenous import l2, through_inverse
from testbed.study.theorems.margin import practical_margin, theorem1_margin
from testbed.study.theorems.reading import DEFICIENCY, LITERAL, read_design
from testbed.study.theorems.verdict import exceedance_summary, margin_verdict


@pytest.mark.shipped("dsa_mu.json", "dsa_mu_task.json", "dsa_mu_literal.json",
                     "paper_torque/dsa_mu.json")
def test_the_symbols_are_the_designs_own() -> None:
    lit = read_design("dsa_mu_literal")
    assert lit.form == LITERAL and lit.gamma_h_per_s == 5.0  # alpha = literal_cbf_rate
    assert lit.eps_s == pytest.approx(5.0 / 500.0) and not lit.certified  # mu 4.09
    dsa = read_design("dsa_mu")
    assert dsa.form == DEFICIENCY and dsa.gamma_h_per_s == dsa.leak_per_s == 5.0
    assert dsa.eps_s == pytest.approx(5.0 * 5.0 / 500.0) and dsa.certified
    assert dsa.activation_m == pytest.approx(0.03)
    task = read_design("dsa_mu_task")
    assert task.eps_s == pytest.approx(2.5**2 / 700.0) and task.demand_corner == 0.0
    assert read_design("paper/dsa_mu") == dataclasses.replace(dsa, design="paper/dsa_mu")
    torque = read_design("paper_torque/dsa_mu")
    assert torque.level == "torque" and torque.acceleration_transform is not None
    assert torque.disturbance_corner == 100.0 and torque.velocity_noise_weight == 0.01
    with pytest.raises(TestbedError, match="no dynamic safety state"):
        read_design("mu")
    with pytest.raises(TestbedError, match="no stored design"):
        read_design("paper/no_such_design")


def test_practical_margin_is_the_papers_formula() -> None:
    assert practical_margin(0.01, 2.0, 5.0) == pytest.approx(0.01 * 2.0 / math.sqrt(10.0))
    assert practical_margin(0.01, 2.0, 5.0, gain=0.5) == pytest.approx(0.01 / math.sqrt(10.0))
    for bad in ((0.01, 2.0, 0.0), (-1.0, 2.0, 5.0), (0.01, float("nan"), 5.0)):
        with pytest.raises(TestbedError):
            practical_margin(*bad)


def test_w_max_through_the_inverse_weights() -> None:
    dt = 1e-3
    v = np.ones(1000)  # 1 s of a unit demand
    assert l2(through_inverse(v, 0.02, 0.0, dt), dt) == pytest.approx(50.0)  # flat W = 0.02
    # W = c s / (s + a): sigma = (v + a int v) / c, for v = 1: (1 + a t) / c
    sigma = through_inverse(v, 0.03, 0.5, dt)
    t = np.arange(1, 1001) * dt
    assert np.allclose(sigma, (1 + 0.5 * t) / 0.03)
    assert l2(np.full((400, 2), 3.0), dt) == pytest.approx(math.sqrt(2 * 9 * 0.4))


@pytest.mark.shipped("dsa_mu.json", "dsa_mu_task.json", "dsa_mu.plant.npz")
def test_margins_of_the_stored_designs() -> None:
    paper = SCENARIOS.get("paper")
    task = theorem1_margin("dsa_mu_task", paper)
    n = task.norms
    assert n.demand == pytest.approx(2.04, abs=0.02)  # the arc's deficiency over 0.02 m
    assert n.disturbance == pytest.approx(0.42, abs=0.01)
    assert n.position_noise < 0.01 and n.safety_noise < 0.06
    assert n.w_max == pytest.approx(2.08, abs=0.02)
    assert task.margin_m == pytest.approx(8.3e-3, abs=0.1e-3) and task.premise
    assert n.belief_equivalent > 25 * n.w_max  # the belief error is far outside the ball
    dsa = theorem1_margin("dsa_mu", paper)
    assert dsa.margin_m == pytest.approx(45.5e-3, abs=0.5e-3)
    # A larger knob raises the demand, so the margin
    assert theorem1_margin("dsa_mu_task", paper, activation_m=0.03).margin_m > task.margin_m
    assert theorem1_margin("dsa_mu_task", paper, disturbance_scale=1.2).norms.disturbance \
        == pytest.approx(1.2 * n.disturbance)
    quiet = dataclasses.replace(paper, disturbance=dataclasses.replace(paper.disturbance,
                                                                        enabled=False))
    assert theorem1_margin("dsa_mu_task", quiet).norms.disturbance == 0.0


def test_exceedance_summary_counts_failed_runs() -> None:
    h = [0.01] * 998 + [-0.02, None]
    s = exceedance_summary(h, margin_m=0.005, level=1e-3)
    assert (s["runs"], s["exceedances"]) == (1000, 2)
    assert s["worst_m"] == -math.inf and s["quantile_m"] == -math.inf
    assert s["lower"] < 2e-3 < s["upper"]


def test_verdict_rules() -> None:
    ok_mc = exceedance_summary([0.01] * 5000, 0.008, level=1e-3)
    assert ok_mc["upper"] < 1e-3
    v = margin_verdict(0.008, monte_carlo=ok_mc, falsified_inside_m=0.012)
    assert v.verdict == fmt.HOLDS and v.by_m is None
    v = margin_verdict(0.008, monte_carlo=ok_mc, falsified_inside_m=-0.011)
    assert v.verdict == fmt.DOES_NOT_HOLD and v.by_m == pytest.approx(0.003)
    assert "worst inside the box -11.00 mm" in v.reason
    # a rare-event estimate of P(min h < 0) bounds P(min h < -margin) from above
    est = {"probability": 2.6e-4, "upper": 3.3e-4, "method": "importance", "runs": 600}
    few = exceedance_summary([0.01] * 1000, 0.008)
    assert margin_verdict(0.008, monte_carlo=few, falsified_inside_m=0.0).verdict \
        == fmt.NOT_COMPARABLE  # 0 of 1000: upper 3.7e-3, not below 1e-3
    assert margin_verdict(0.008, monte_carlo=few, estimate=est,
                          falsified_inside_m=0.0).verdict == fmt.HOLDS
    bad = exceedance_summary([-0.02] * 30 + [0.01] * 970, 0.008)
    v = margin_verdict(0.008, monte_carlo=bad, falsified_inside_m=0.01)
    assert v.verdict == fmt.DOES_NOT_HOLD and v.by_m == pytest.approx(0.012)
    v = margin_verdict(0.008, monte_carlo=ok_mc)
    assert v.verdict == fmt.NOT_COMPARABLE and "no falsification inside the box" in v.reason
    v = margin_verdict(0.5, monte_carlo=ok_mc, falsified_inside_m=0.0, premise=False)
    assert v.verdict == fmt.HOLDS and "premise fails" in v.reason
