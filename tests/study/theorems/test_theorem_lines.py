"""The ledger lines of the theorems, from a record built by hand."""

from __future__ import annotations

import math

import numpy as np

from testbed.study import fmt
from testbed.study.ledger.judge import Entry
from testbed.study.ledger.theorems import CLAIMS, theorem_lines
from testbed.study.theorems.chattering import chattering
from testbed.study.theorems.record import (
    falsifier_worst,
    rows_min_h,
    theorems_record,
)
from testbed.study.theorems.verdict import exceedance_summary

KEYS = ["claim", "source", "paper", "ours", "verdict", "reason"]


def _margin(design: str, margin: float, falsified: float | None, runs: int = 5000,
            premise: bool = True) -> dict:
    m = {"margin_m": margin, "eps_s": 0.0089, "w_max": 2.08, "gamma_h_per_s": 2.5,
         "mu_peak": 0.941, "premise": premise}
    return {"design": design, "regime": "paper", "margin": m,
            "monte_carlo": exceedance_summary([0.01] * runs, margin), "estimate": None,
            "falsified_inside_m": falsified, "falsified_outside_m": -0.0045, "level": 1e-3}


def _record() -> dict:
    t = np.arange(1500) * 1e-3
    smooth = chattering(np.column_stack([0.1 * np.sin(t)] * 3)).as_dict()
    square = chattering(np.column_stack([0.05 * np.sign(np.sin(600 * t + 0.1))] * 3)).as_dict()
    chat = {"scenario": "paper/noise-free", "seed": 0,
            "rows": {"dsa_mu": {"margin_m": None, "measure": smooth},
                     "mu_cbf": {"margin_m": 0.0175, "measure": square},
                     "mu": {"margin_m": None, "measure": None}}}
    track = [{"design": "dsa_mu",
              "bound": {"joint_bound_rad": [2e-3, 3e-3, 5e-3], "end_effector_bound_m": 4.7e-3},
              "measured": {"joint_rad": [7e-4, 1e-3, 3e-3], "end_effector_m": 5.6e-4,
                           "scenario": "paper/quiet"}},
             {"design": "mu",
              "bound": {"joint_bound_rad": [1e-4, 1e-4, 1e-4], "end_effector_bound_m": 1e-4},
              "measured": {"joint_rad": [2e-4, 0.0, 0.0], "end_effector_m": 5e-5,
                           "scenario": "paper/quiet"}}]
    margins = [_margin("dsa_mu_task", 0.0083, 0.0139), _margin("dsa_mu", 0.0455, -0.05),
               _margin("dsa_mu_literal", 0.54, None, premise=False)]
    return theorems_record(margins, chat, track)



def _by_claim(lines: list[Entry], text: str) -> Entry:
    return next(e for e in lines if text in e["claim"])


def test_lines_have_the_ledgers_shape_and_verdicts() -> None:
    lines = theorem_lines(_record())
    assert len(lines) == 3 + 3 + 2 and all(list(e) == KEYS for e in lines)
    assert all(e["verdict"] in fmt.VERDICTS for e in lines)
    task = _by_claim(lines, "margin holds in physics [dsa_mu_task, paper]")
    assert task["verdict"] == fmt.HOLDS and "8.30 mm" in task["ours"]
    dsa = _by_claim(lines, "[dsa_mu, paper]")
    assert dsa["verdict"] == fmt.DOES_NOT_HOLD and "by 4.50 mm" in dsa["ours"]
    lit = _by_claim(lines, "[dsa_mu_literal, paper]")
    assert lit["verdict"] == fmt.NOT_COMPARABLE and "premise fails" in lit["reason"]
    assert _by_claim(lines, "chattering-free [dsa_mu]")["verdict"] == fmt.HOLDS
    cbf = _by_claim(lines, "chattering-free [mu_cbf]")
    assert cbf["verdict"] == fmt.DOES_NOT_HOLD and cbf["paper"] == "chatter risk (Fig. 9)"
    assert "knob 17.50 mm" in cbf["reason"]
    assert _by_claim(lines, "chattering-free [mu]")["verdict"] == fmt.NOT_COMPARABLE
    assert _by_claim(lines, "L_inf bound [dsa_mu]")["verdict"] == fmt.HOLDS
    assert _by_claim(lines, "L_inf bound [mu]")["verdict"] == fmt.DOES_NOT_HOLD


def test_a_comparison_without_the_record_is_not_comparable() -> None:
    for claims in CLAIMS:
        (only,) = claims({"controllers": ["dsa_mu"]})
        assert only["verdict"] == fmt.NOT_COMPARABLE and "no " in only["reason"]


def test_readers_of_stored_results() -> None:
    rows = [{"controller": "a", "min_h_m": 0.01}, {"controller": "a", "min_h_m": None,
                                                   "diverged": True},
            {"controller": "b", "min_h_m": -0.02}, {"controller": "a", "min_h_m": 0.02,
                                                    "failure": "ValueError: x"}]
    assert rows_min_h(rows, "a") == [0.01, None, None]
    dims = [{"name": "mass_scale[0]", "searched": True}]
    belief = dims + [{"name": "belief_error_m[0]", "searched": True}]
    results = [{"controller": "a", "objective": "min_h", "worst": {"objective": -0.004},
                "dimensions": belief},
               {"controller": "a", "objective": "min_h", "worst": {"objective": 0.013},
                "dimensions": dims},
               {"controller": "a", "objective": "rmse", "worst": {"objective": -1.0},
                "dimensions": dims}]
    worst = falsifier_worst(results, "a")
    assert worst == {"inside_m": 0.013, "outside_m": -0.004}
    assert falsifier_worst(results, "b") == {"inside_m": None, "outside_m": None}
    assert math.isinf(exceedance_summary([None], 0.01)["worst_m"])
