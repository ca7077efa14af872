"""The claims ledger on edited numbers: one parametrized test per rule, verdict and reason.

BASE is the real comparison of the `paper_quick` study (1000 Monte Carlo runs per controller,
seed 0; ``comparison.json`` of the quick reproduction, numbers to 6 significant digits, only
the keys the ledger and ``comparison.md`` read). Each case edits a few of its numbers (a value,
a None, a failure count, a design without analysis) and checks the verdict *and* the reason, so
a reason can only say what the numbers say. No simulation: the whole file runs in well under a
second.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from conftest import mc_row
from testbed.study import fmt
from testbed.study.compare.mc_stats import mc_stats
from testbed.study.ledger import build_ledger, render_markdown

H, NO, NC, TIE = fmt.HOLDS, fmt.DOES_NOT_HOLD, fmt.NOT_COMPARABLE, fmt.TIE
CONTROLLERS = ["ctc", "mpc", "hinf", "mu", "mu_cbf", "dsa_mu", "dsa_mu_literal"]
SINGLE_KEYS = ("rmse_m", "max_error_m", "settling_time_s", "min_h_m", "tv_u", "du_max",
               "degradation_pct")
SINGLE = {
    "ctc": (0.0101685, 0.0220336, 0.121, -0.0445803, 946.556, 1.90164, 0.156483),
    "mpc": (0.0339429, 0.0691021, None, 0.0106636, 76.2521, 0.242341, 0.00230387),
    "hinf": (0.000230604, 0.000487661, 0.0, -0.0302208, 1.17271, 0.000829205, 0.398696),
    "mu": (0.000158404, 0.000365298, 0.0, -0.0301533, 9.72497, 0.0196808, 0.174433),
    "mu_cbf": (0.033092, 0.0686178, None, 0.00861961, 8.68513, 0.0323063, 0.00532818),
    "dsa_mu": (0.0381057, 0.0722438, None, 0.0183146, 2.08242, 0.00586808, 0.00093395),
    "dsa_mu_literal": (0.000586986, 0.00127904, 0.0, -0.0304219, 1.15045, 0.00077446,
                       0.501264),
}
FREE_RMSE = {"ctc": 0.0101526, "mpc": 0.0339421, "hinf": 0.000229688, "mu": 0.000158128,
             "mu_cbf": 0.0330902, "dsa_mu": 0.0381054, "dsa_mu_literal": 0.000584059}
MC_KEYS = ("rmse_mean_m", "rmse_std_m", "rmse_p2_5_m", "rmse_p97_5_m", "min_clearance_min_m",
           "min_clearance_mean_m", "min_h_min_m", "min_h_mean_m", "safety_violations",
           "success_rate", "success_rate_no_collision")
MC = {
    "ctc": (0.0101566, 2.07905e-05, 0.0101181, 0.0101965, 0.0053585, 0.00544547, -0.0446415,
            -0.0445545, 1000, 0.0, 1.0),
    "mpc": (0.0298995, 0.00433276, 0.021492, 0.0376719, 0.042617, 0.0588527, -0.00738297,
            0.00885273, 36, 0.411, 0.447),
    "hinf": (0.000230033, 1.58622e-06, 0.000227241, 0.000232967, 0.0197758, 0.0197809,
             -0.0302242, -0.0302191, 1000, 0.0, 1.0),
    "mu": (0.000158097, 6.66676e-07, 0.000156802, 0.000159403, 0.0198436, 0.0198485,
           -0.0301564, -0.0301515, 1000, 0.0, 1.0),
    "mu_cbf": (0.0292461, 0.00416476, 0.0212018, 0.0367992, 0.0426526, 0.0586667, -0.00734742,
               0.00866669, 37, 0.464, 0.501),
    "dsa_mu": (0.0345946, 0.00298352, 0.028681, 0.0399502, 0.0515005, 0.0636127, 0.00150052,
               0.0136127, 0, 0.047, 0.047),
    "dsa_mu_literal": (0.000584426, 4.85064e-06, 0.000576249, 0.000592986, 0.0195737,
                       0.0195799, -0.0304263, -0.0304201, 1000, 0.0, 1.0),
}
SENSITIVITY = {"mpc": (0.02, 0.411, 0.964, 0.964), "mu_cbf": (0.025, 0.464, 0.963, 0.963),
               "dsa_mu": (0.0, 0.047, 0.995, 1.0)}
ROB_KEYS = ("hinf_norm_Tzw", "mu_upper_peak", "rs_mu_peak", "common_mu_peak",
            "common_rs_mu_peak")
ANALYSED = {
    "hinf": (0.903684, 0.903684, None, 3.83769, 0.0694668),
    "mu": (0.0816472, 0.0853507, 0.0772472, 0.0853507, 0.0772472),
    "dsa_mu": (0.596799, 0.837287, 0.646804, 0.193545, 0.16886),
    "dsa_mu_literal": (4.08593, 4.08777, 0.0777155, 1.52874, 0.0777155),
}
MU_CBF_NOTE = ("not analysed: the CBF-QP filter (a nonlinear projection) is outside the mu "
               "analysis; only its linear part, the mu design, is analysed")
NOT_ANALYSED = {
    "ctc": "not analysed: nonlinear torque-level law (M0(q) feedback linearization), no LTI "
           "loop on the identified outer-loop model",
    "mpc": "not analysed: a constrained QP per step is a nonlinear, time-varying law",
    "mu_cbf": MU_CBF_NOTE,
}
#: Single-run timing: mean, p95, max [ms], calls.
CPU = {"ctc": (0.00908804, 0.009195, 0.087408), "mpc": (0.175978, 0.341873, 1.56107),
       "hinf": (0.00161781, 0.001697, 0.03162), "mu": (0.00174231, 0.001837, 0.02375),
       "mu_cbf": (0.0828511, 0.20366, 0.440338), "dsa_mu": (0.00396343, 0.004668, 0.058762),
       "dsa_mu_literal": (0.00241059, 0.0037563, 0.103214)}
SUCCESS_RULE = ("no failure, no divergence, no collision, min h >= 0, RMSE < 2 x "
                "safety-induced RMSE + settle band (0.003 m)")
MU_CBF_OUT = "mu_cbf not analysed: " + MU_CBF_NOTE.removeprefix("not analysed: ")


def _table_v(name: str) -> dict[str, Any]:
    row: dict[str, Any] = dict(zip(MC_KEYS, MC[name], strict=True))
    sens = SENSITIVITY.get(name, (0.0, 0.0, 0.0, 0.0))
    row.update(runs=1000, completed=1000, failed=0, diverged=0, collisions=0,
               collision_rate=0.0, safety_violation_rate=row["safety_violations"] / 1000,
               success_sensitivity=dict(zip(("1.5", "2", "3", "4"), sens, strict=True)))
    return row


def _robustness(name: str) -> dict[str, Any]:
    if name in NOT_ANALYSED:
        return {"design": name, "robust_stability": None, "note": NOT_ANALYSED[name]}
    row: dict[str, Any] = dict(zip(ROB_KEYS, ANALYSED[name], strict=True))
    row.update(design=name, robust_stability=row["common_rs_mu_peak"] < 1.0,
               note="mu analysis, Delta_p (common model)")
    return row


def _single(name: str) -> dict[str, Any]:
    row: dict[str, Any] = dict(zip(SINGLE_KEYS, SINGLE[name], strict=True))
    row.update(collision=False, safety_violation=row["min_h_m"] < 0, diverged=False,
               failure=None)
    return row


BASE: dict[str, Any] = {
    "scenario": {"name": "paper_quick", "settle_band_m": 0.003, "settle_window_s": [2.0, 2.5],
                 "obstacle": {"angle": 0.785398, "intrusion_m": 0.03, "radius": 0.15,
                              "safety_distance": 0.05, "position": None}},
    "seed": 0, "runs": 1000, "controllers": CONTROLLERS, "timing_seeds": [0],
    "definitions": {"uncertainty_free": "same scenario and seed, uncertainty mode none",
                    "degradation_pct": "100 (RMSE - RMSE_uncertainty_free) / "
                                       "RMSE_uncertainty_free, signed: an RMSE increase is "
                                       "positive",
                    "safety_induced_rmse_m": 0.0131489, "success_threshold_m": 0.0292979,
                    "success_rule": SUCCESS_RULE},
    "single": {n: _single(n) for n in CONTROLLERS},
    "uncertainty_free": {n: {"rmse_m": v} for n, v in FREE_RMSE.items()},
    "robustness": {n: _robustness(n) for n in CONTROLLERS},
    "cpu_single_run": {n: dict(zip(("mean_ms", "p95_ms", "max_ms"), v, strict=True),
                               calls=2500) for n, v in CPU.items()},
    "table_v": {n: _table_v(n) for n in CONTROLLERS},
    "wall_s": {"total_s": 1.0},
}


def _rmse_runs(rmse: float, spread: float = 0.002) -> list[float]:
    """200 per-seed RMSEs [m] with mean ``rmse``: the same seed-to-seed shape for every design."""
    shape = np.sin(np.arange(200) * 1.7)
    return list(rmse + spread * (shape - shape.mean()))


def _matched_row(name: str, knob: str, margin: float | None, rmse: float | None,
                 min_h: tuple[float, ...] = (0.004, 0.002), failures: int = 0
                 ) -> dict[str, Any]:
    """A row of the matched study (``matched_study``): 200 tracking runs on the same seeds.

    ``min_h`` is the per-run min h of the tracking runs [m]; ``failures`` of them are
    replaced by a violating run (min h -1 mm) to set the success rate.
    """
    search = {"runs": 1800, "at_floor": False, "points": [],
              "point": None if margin is None else {
                  "margin_m": margin, "below": True, "decided": True, "blocks": 3, "note": "",
                  "estimate": {"probability": 6e-4, "lower": 4e-4, "upper": 8e-4,
                               "level": 0.95, "runs": 600, "violations": 300,
                               "method": "importance", "shift": [3.0, 1.0],
                               "effective_runs": 60.0, "scale": 1.0}}}
    if margin is None:
        return {"controller": name, "role": "", "knob": knob, "margin_m": None,
                "search": search, "tracking": None, "ratio_to_ideal": None}
    runs = [*min_h, *([0.003] * (200 - len(min_h)))] if len(min_h) < 200 else list(min_h)
    for i in range(failures):
        runs[len(runs) - 1 - i] = -0.001
    tracking = {"runs": 200, "rmse_m": rmse, "rmse_se_m": 1e-4, "window_rmse_m": None,
                "window_rmse_se_m": None, "failed": 0, "violations": failures,
                "min_h_after_window": 0, "rmse_runs": _rmse_runs(rmse), "min_h_runs": runs}
    return {"controller": name, "role": "", "knob": knob, "margin_m": margin,
            "search": search, "tracking": tracking, "ratio_to_ideal": rmse / 0.01291}


#: The matched study on `paper`, mpc_task never matched (numbers of the earlier 200-run table).
MATCHED_ROWS = [
    ("dsa_mu", "h_act", 0.03, 0.02159, 0), ("dsa_mu_task", "h_act", 0.02, 0.01411, 6),
    ("mu_cbf", "d_m", 0.015, 0.02455, 0), ("mu_cbf_aw", "d_m", 0.015, 0.01831, 0),
    ("mpc", "d_m", 0.015, 0.02047, 0), ("mpc_task", "d_m", None, None, 0),
    ("mu_proj", "m", 0.015, 0.01311, 2), ("pd_repulsive", "h_act", 0.03, 0.01273, 2)]
IDEAL_ROW = {"controller": "ideal", "role": "", "knob": "m", "margin_m": 0.0165,
             "exact_probability": 9.96e-4, "search": {"runs": 2800, "point": None},
             "tracking": {"runs": 200, "rmse_m": 0.01291}, "ratio_to_ideal": 1.0}
BASE["matched"] = {
    "scenario": {"name": "paper"}, "safety_window_s": 3.124, "tracking_runs": 200,
    "seeds": {"blocks": [0, 1, 2], "search": 100, "tracking": 0}, "code": {"version": "0.1.0"},
    "settings": {"p_star": 1e-3, "confidence": 0.95, "upper_m": 0.08, "block_runs": 200,
                 "max_blocks": 3, "search_runs": 200, "resolution_m": 5e-4},
    "rows": [IDEAL_ROW, *(_matched_row(n, k, m, e, failures=f)
                          for n, k, m, e, f in MATCHED_ROWS)]}
#: Noise-free obstacle-window commands: TV(u), largest step [rad/s], knob [m].
SMOOTH = {"mu": (0.50, 0.010, None), "mu_cbf": (1.20, 0.080, 0.015),
          "mu_cbf_aw": (0.90, 0.060, 0.015), "dsa_mu": (0.60, 0.012, 0.03),
          "dsa_mu_task": (0.95, 0.020, 0.02)}
BASE["smoothness"] = {"scenario": "paper_quick/noise-free", "seed": 0, "rows": {
    n: {"tv_u_window": tv, "du_max_window": du, "margin_m": m, "min_h_m": 0.003,
        "rmse_m": 0.01} for n, (tv, du, m) in SMOOTH.items()}}
#: Delete the key (an edit's value).
DELETE = object()
#: 4 of DSA-mu's 1000 Monte Carlo runs failed (3 raised, 1 diverged), none violated.
DSA_FAILED = [(("table_v", "dsa_mu", "completed"), 996), (("table_v", "dsa_mu", "failed"), 4),
              (("table_v", "dsa_mu", "diverged"), 1)]
#: mu-CBF with a mu analysis of its own (hypothetical numbers, the paper's Table III).
MU_CBF_ANALYSED = [(("robustness", "mu_cbf"), {
    "design": "mu_cbf", "hinf_norm_Tzw": 0.96, "mu_upper_peak": 0.74, "rs_mu_peak": 0.7,
    "common_mu_peak": 0.74, "common_rs_mu_peak": 0.7, "robust_stability": True, "note": ""})]


def edited(changes: list[tuple[tuple[str, ...], Any]]) -> dict[str, Any]:
    """A deep copy of BASE with each (key path, value) set (DELETE: the key removed)."""
    r = copy.deepcopy(BASE)
    for path, value in changes:
        node = r
        for key in path[:-1]:
            node = node[key]
        if value is DELETE:
            del node[path[-1]]
        else:
            node[path[-1]] = copy.deepcopy(value)
    return r


def entry(changes: list[tuple[tuple[str, ...], Any]], claim: str) -> dict[str, str]:
    """The ledger entry whose claim starts with ``claim``, on BASE edited by ``changes``."""
    return next(e for e in build_ledger(edited(changes)) if e["claim"].startswith(claim))


def check(changes: list, claim: str, verdict: str, reason: str) -> dict[str, str]:
    """Assert the entry's verdict and reason; returns the entry."""
    e = entry(changes, claim)
    assert (e["verdict"], e["reason"]) == (verdict, reason), e
    return e


def s(name: str, key: str, value: Any) -> tuple[tuple[str, ...], Any]:
    """An edit of one single-run number."""
    return ("single", name, key), value


def mc(name: str, key: str, value: Any) -> tuple[tuple[str, ...], Any]:
    """An edit of one Monte Carlo statistic."""
    return ("table_v", name, key), value


def rob(name: str, key: str, value: Any) -> tuple[tuple[str, ...], Any]:
    """An edit of one number of a design's mu analysis."""
    return ("robustness", name, key), value


def test_the_real_comparison_gives_every_claim_a_verdict_and_no_fixed_sentence() -> None:
    ledger = build_ledger(BASE)
    assert len(ledger) == 47 and {e["verdict"] for e in ledger} <= {H, NO, NC, TIE}
    text = " ".join(e["reason"] for e in ledger)
    for fixed in ("dominated by the safety detour", "3 cm inside", "3 mm band",
                  "stiff velocity servo", "bound holds", "linear part only", "READING",
                  "missing measurement"):
        assert fixed not in text


def test_a_bug_raises_instead_of_becoming_not_comparable() -> None:
    with pytest.raises(KeyError):
        build_ledger(edited([(("single", "dsa_mu", "rmse_m"), DELETE)]))
    with pytest.raises(TypeError):
        build_ledger(edited([mc("dsa_mu", "rmse_mean_m", "8 mm")]))


SHARE = "the closest safe path alone has RMSE 13.15 mm: "


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "a reduction of at least 35.5 %: no (-18.3 %); " + SHARE
                 + "38 % of dsa_mu's, 45 % of mu_cbf's", id="real"),
    pytest.param([mc("dsa_mu", "rmse_mean_m", 0.0080), mc("mu_cbf", "rmse_mean_m", 0.0124)],
                 H, "a reduction of at least 35.5 %: yes (35.5 %); " + SHARE
                 + "164 % of dsa_mu's, 106 % of mu_cbf's", id="35.5 %"),
    pytest.param([mc("dsa_mu", "rmse_mean_m", 0.98 * 0.0124),
                  mc("mu_cbf", "rmse_mean_m", 0.0124)],
                 NO, "a reduction of at least 35.5 %: no (2.0 %); " + SHARE
                 + "108 % of dsa_mu's, 106 % of mu_cbf's", id="2 %"),
    pytest.param([(("table_v", "mu_cbf"), DELETE)], NC, "no Monte Carlo rows for mu_cbf",
                 id="no MC rows"),
    pytest.param([mc("mu_cbf", "rmse_mean_m", None)], NC,
                 "no Monte Carlo rmse_mean_m for mu_cbf (no completed run)", id="no RMSE"),
    pytest.param([(("controllers",), ["mu", "dsa_mu"])], NC, "mu_cbf not in this study",
                 id="not in study"),
])
def test_rmse_reduction_vs_cbf(changes, verdict, reason) -> None:
    check(changes, "DSA-mu reduces RMSE", verdict, reason)


@pytest.mark.parametrize(("changes", "verdict", "reason", "ours"), [
    pytest.param([], H, "", "min h +0.15 cm; violations 0 of 1000 runs, 0 failed", id="real"),
    pytest.param([mc("dsa_mu", "min_h_min_m", -0.002), mc("dsa_mu", "safety_violations", 3)],
                 NO, "", "min h -0.20 cm; violations 3 of 1000 runs, 0 failed", id="violated"),
    pytest.param(DSA_FAILED, NO, "4 of 1000 runs failed or diverged; their h is not measured",
                 "min h +0.15 cm; violations 0 of 996 runs, 4 failed", id="failed runs"),
    pytest.param([mc("dsa_mu", "runs", 0)], NC, "no Monte Carlo rows for dsa_mu", "-",
                 id="no rows"),
])
def test_positive_margin(changes, verdict, reason, ours) -> None:
    assert check(changes, "DSA-mu keeps a positive", verdict, reason)["ours"] == ours


RING = "reference 3.0 cm inside the safety ring"


@pytest.mark.parametrize(("changes", "claim", "verdict", "reason"), [
    pytest.param([], "Table II classical mu", NO, "sign (violated: ours yes, paper yes): holds;"
                 " value -3.02 cm vs -0.18 cm: does not hold; " + RING, id="real mu"),
    pytest.param([], "Table II DSA-mu", NO, "sign (violated: ours no, paper no): holds; "
                 "value +1.83 cm vs +1.52 cm: does not hold; " + RING, id="real dsa_mu"),
    pytest.param([s("dsa_mu", "min_h_m", 0.0152)], "Table II DSA-mu", H,
                 "sign (violated: ours no, paper no): holds; value +1.52 cm vs +1.52 cm: "
                 "holds; " + RING, id="paper's value"),
    pytest.param([s("dsa_mu", "min_h_m", -0.001)], "Table II DSA-mu", NO,
                 "sign (violated: ours yes, paper no): does not hold; value -0.10 cm vs "
                 "+1.52 cm: does not hold; " + RING, id="sign differs"),
    pytest.param([(("scenario", "obstacle", "intrusion_m"), 0.05)], "Table II classical mu",
                 NO, "sign (violated: ours yes, paper yes): holds; value -3.02 cm vs -0.18 "
                 "cm: does not hold; reference 5.0 cm inside the safety ring", id="5 cm"),
    pytest.param([(("scenario", "obstacle", "position"), [0.9, 0.1])], "Table II DSA-mu", NO,
                 "sign (violated: ours no, paper no): holds; value +1.83 cm vs +1.52 cm: does "
                 "not hold; obstacle placed at [0.9, 0.1] m", id="placed"),
    pytest.param([s("dsa_mu", "failure", "RuntimeError: boom"), s("dsa_mu", "diverged", True)],
                 "Table II DSA-mu", NC, "the single run of dsa_mu failed (RuntimeError: boom)",
                 id="failed run"),
    pytest.param([s("mu", "min_h_m", None)], "Table II classical mu", NC,
                 "no single-run min_h_m for mu", id="None"),
])
def test_table_ii_rows(changes, claim, verdict, reason) -> None:
    check(changes, claim, verdict, reason)


@pytest.mark.parametrize(("changes", "verdict"), [
    pytest.param([], H, id="real"),
    pytest.param([s("mu", "min_h_m", 0.001)], NO, id="mu satisfies"),
    pytest.param([s("mu_cbf", "min_h_m", -0.001)], NO, id="mu-CBF violates"),
])
def test_table_ii_verdicts(changes, verdict) -> None:
    check(changes, "classical mu violates", verdict, "single run, seed 0")


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], H, "", id="real"),
    pytest.param([s("mu_cbf", "min_h_m", 0.02)], NO, "", id="mu-CBF above DSA-mu"),
    pytest.param([s("mu_cbf", "min_h_m", None)], NC, "no single-run min_h_m for mu_cbf",
                 id="None"),
])
def test_min_h_ordering(changes, verdict, reason) -> None:
    check(changes, "min h ordering", verdict, reason)


def _peaks(mu: float, dsa: float) -> list:
    return [rob("mu", "mu_upper_peak", mu), rob("dsa_mu", "mu_upper_peak", dsa)]


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "mu 0.085 vs 0.91: does not hold; dsa_mu 0.837 vs 0.67: does not "
                 "hold; drop -881.0 % vs 26 %: does not hold; ordering mu > dsa_mu: does not "
                 "hold", id="real"),
    pytest.param(_peaks(0.91, 0.67), H, "mu 0.910 vs 0.91: holds; dsa_mu 0.670 vs 0.67: "
                 "holds; drop 26.4 % vs 26 %: holds; ordering mu > dsa_mu: holds",
                 id="paper's values"),
    pytest.param(_peaks(0.02, 0.01), NO, "mu 0.020 vs 0.91: does not hold; dsa_mu 0.010 vs "
                 "0.67: does not hold; drop 50.0 % vs 26 %: does not hold; ordering mu > "
                 "dsa_mu: holds", id="ordering alone"),
    pytest.param(_peaks(0.80, 0.70), NO, "mu 0.800 vs 0.91: holds; dsa_mu 0.700 vs 0.67: "
                 "holds; drop 12.5 % vs 26 %: does not hold; ordering mu > dsa_mu: holds",
                 id="drop too small"),
    pytest.param(_peaks(0.75, 0.78), NO, "mu 0.750 vs 0.91: holds; dsa_mu 0.780 vs 0.67: "
                 "holds; drop -4.0 % vs 26 %: does not hold; ordering mu > dsa_mu: does not "
                 "hold", id="values without the ordering"),
    pytest.param([rob("dsa_mu", "robust_stability", None),
                  rob("dsa_mu", "note", "not analysed: no stored analysis model")], NC,
                 "dsa_mu not analysed: no stored analysis model", id="not analysed"),
])
def test_mu_peak_drop(changes, verdict, reason) -> None:
    check(changes, "peak mu drops", verdict, reason)


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "mu 0.085 vs 0.82: does not hold; " + MU_CBF_OUT + ": not comparable; "
                 "dsa_mu 0.837 vs 0.63: does not hold; ordering mu > dsa_mu: does not hold",
                 id="real"),
    pytest.param([rob("mu", "mu_upper_peak", 0.82), rob("dsa_mu", "mu_upper_peak", 0.63)], NC,
                 "mu 0.820 vs 0.82: holds; " + MU_CBF_OUT + ": not comparable; dsa_mu 0.630 "
                 "vs 0.63: holds; ordering mu > dsa_mu: holds", id="mu-CBF not analysed"),
    pytest.param([rob("mu", "mu_upper_peak", 0.82), rob("dsa_mu", "mu_upper_peak", 0.63),
                  *MU_CBF_ANALYSED], H, "mu 0.820 vs 0.82: holds; mu_cbf 0.740 vs 0.74: holds;"
                 " dsa_mu 0.630 vs 0.63: holds; ordering mu > mu_cbf > dsa_mu: holds",
                 id="all analysed"),
])
def test_table_iii_mu_peaks(changes, verdict, reason) -> None:
    check(changes, "Table III mu peaks", verdict, reason)


@pytest.mark.parametrize(("changes", "verdict", "reason", "ours"), [
    pytest.param([], NC, MU_CBF_OUT, "not analysed", id="real"),
    pytest.param(MU_CBF_ANALYSED, H, "mu 0.740 vs 0.74: holds; ||T_zw|| 0.960 vs 0.96: holds",
                 "mu 0.740, ||T_zw|| 0.960", id="analysed"),
    pytest.param([(("controllers",), ["mu", "dsa_mu"])], NC, "mu_cbf not in this study", "-",
                 id="not in study"),
])
def test_mu_cbf_own_analysis(changes, verdict, reason, ours) -> None:
    assert check(changes, "Table III: mu-CBF has", verdict, reason)["ours"] == ours


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "mu 0.082 vs 1.19: does not hold; dsa_mu 0.597 vs 0.74: holds; "
                 "ordering mu > dsa_mu: does not hold", id="real"),
    pytest.param([rob("mu", "hinf_norm_Tzw", 1.19), rob("dsa_mu", "hinf_norm_Tzw", 0.74)], H,
                 "mu 1.190 vs 1.19: holds; dsa_mu 0.740 vs 0.74: holds; ordering mu > dsa_mu: "
                 "holds", id="paper's values"),
    pytest.param([rob("mu", "hinf_norm_Tzw", 0.02), rob("dsa_mu", "hinf_norm_Tzw", 0.01)], NO,
                 "mu 0.020 vs 1.19: does not hold; dsa_mu 0.010 vs 0.74: does not hold; "
                 "ordering mu > dsa_mu: holds", id="ordering alone"),
])
def test_hinf_norm_ordering(changes, verdict, reason) -> None:
    check(changes, "||T_zw||_inf", verdict, reason)


#: The robust-stability line names its certificate: LTI mu covers frozen blocks only.
RS = "RS mu peak (common model; LTI mu: frozen blocks only)"


@pytest.mark.parametrize(("changes", "verdict", "reason", "ours"), [
    pytest.param([], NC, "mu RS mu 0.077 < 1: holds; " + MU_CBF_OUT + ": not comparable; "
                 "dsa_mu RS mu 0.169 < 1: holds",
                 RS + ": mu 0.077, mu_cbf not analysed, dsa_mu 0.169",
                 id="mu-CBF not analysed"),
    pytest.param(MU_CBF_ANALYSED, H, "mu RS mu 0.077 < 1: holds; mu_cbf RS mu 0.700 < 1: "
                 "holds; dsa_mu RS mu 0.169 < 1: holds",
                 RS + ": mu 0.077, mu_cbf 0.700, dsa_mu 0.169",
                 id="all analysed"),
    pytest.param([rob("dsa_mu", "common_rs_mu_peak", 1.2),
                  rob("dsa_mu", "robust_stability", False)], NO,
                 "mu RS mu 0.077 < 1: holds; " + MU_CBF_OUT + ": not comparable; dsa_mu RS mu "
                 "1.200 < 1: does not hold",
                 RS + ": mu 0.077, mu_cbf not analysed, dsa_mu 1.200",
                 id="DSA-mu not robust"),
])
def test_robust_stability(changes, verdict, reason, ours) -> None:
    """The line names its certificate's kind: LTI mu covers frozen blocks only."""
    assert check(changes, "robust stability", verdict, reason)["ours"] == ours


def test_table_iv_shows_not_analysed_for_mu_cbf() -> None:
    assert fmt.robust_stability(BASE["robustness"]["mu_cbf"]) == MU_CBF_NOTE
    assert fmt.robust_stability(BASE["robustness"]["mu"]) == "yes, RS mu 0.077"
    row = next(line for line in render_markdown(BASE | {"ledger": build_ledger(BASE)})
               .splitlines() if line.startswith("| mu_cbf | 33.1 "))
    assert f"| {MU_CBF_NOTE} |" in row and "yes" not in row


@pytest.mark.parametrize(("changes", "claim", "verdict", "reason"), [
    pytest.param([], "DSA-mu has the lowest RMSE", NO,
                 "value 38.11 mm vs paper 8.00 mm: does not hold", id="RMSE real"),
    pytest.param([s("dsa_mu", "rmse_m", 0.0001)], "DSA-mu has the lowest RMSE", H,
                 "value 0.10 mm vs paper 8.00 mm: does not hold", id="RMSE lowest"),
    pytest.param([s("dsa_mu", "rmse_m", 0.0081), *(s(n, "rmse_m", 0.02) for n in CONTROLLERS
                                                   if n != "dsa_mu")],
                 "DSA-mu has the lowest RMSE", H,
                 "value 8.10 mm vs paper 8.00 mm: holds", id="RMSE paper"),
    pytest.param([s("hinf", "rmse_m", None)], "DSA-mu has the lowest RMSE", NC,
                 "no single-run rmse_m for hinf", id="RMSE None"),
    pytest.param([], "DSA-mu has the smallest max error", NO,
                 "value 72.24 mm vs paper 18.00 mm: does not hold", id="max error real"),
    pytest.param([], "DSA-mu has the shortest settling", NO,
                 "DSA-mu's error is outside the 3.0 mm band at the end of the window 2-2.5 s",
                 id="settling real"),
    pytest.param([s("dsa_mu", "settling_time_s", 0.0), (("scenario", "settle_band_m"), 0.010)],
                 "DSA-mu has the shortest settling", NC, "a tie: these runs never left the "
                 "10.0 mm band in the window 2-2.5 s", id="settling tie, 10 mm"),
    pytest.param([s("dsa_mu", "settling_time_s", 0.0), (("scenario", "settle_window_s"),
                                                        [5.0, 6.0])],
                 "DSA-mu has the shortest settling", NC, "a tie: these runs never left the "
                 "3.0 mm band in the window 5-6 s", id="settling tie, window"),
    pytest.param([s("dsa_mu", "settling_time_s", 0.5), s("mu_cbf", "settling_time_s", 0.5)],
                 "DSA-mu has the shortest settling", NO, "value 0.5 s vs paper 0.61 s: holds",
                 id="settling tie, not the shortest"),
    pytest.param([*(s(n, "settling_time_s", None) for n in CONTROLLERS),
                  s("dsa_mu", "settling_time_s", 0.6)], "DSA-mu has the shortest settling", H,
                 "value 0.6 s vs paper 0.61 s: holds", id="settling shortest"),
])
def test_lowest_of_all(changes, claim, verdict, reason) -> None:
    check(changes, claim, verdict, reason)


def _degradations(**values: float | None) -> list:
    return [s(n, "degradation_pct", v) for n, v in values.items()]


SPREAD = {"ctc": 52.3, "mpc": 38.6, "hinf": 31.4, "mu": 24.8, "mu_cbf": 18.9,
          "dsa_mu_literal": 30.0}


@pytest.mark.parametrize(("changes", "verdict", "reason", "ours"), [
    pytest.param([], NC, "a tie: 7 degradations between +0.00 % and +0.50 %; value +0.00 % vs "
                 "paper +8.9 %: does not hold", "DSA-mu +0.00 %; within 1 point of the lowest: "
                 "ctc, dsa_mu, dsa_mu_literal, hinf, mpc, mu, mu_cbf", id="real tie"),
    pytest.param(_degradations(**SPREAD, dsa_mu=8.9), H,
                 "value +8.90 % vs paper +8.9 %: holds", "DSA-mu +8.90 %; lowest: dsa_mu "
                 "+8.90 %", id="paper's spread"),
    pytest.param(_degradations(**SPREAD, dsa_mu=8.9) + _degradations(mu=-30.0), NO,
                 "value +8.90 % vs paper +8.9 %: holds", "DSA-mu +8.90 %; lowest: mu -30.00 %",
                 id="signed: a negative degradation is lower"),
    pytest.param(_degradations(ctc=None), NC, "no single-run degradation_pct for ctc", "-",
                 id="None is named, not 0"),
])
def test_lowest_degradation(changes, verdict, reason, ours) -> None:
    assert check(changes, "DSA-mu has the lowest performance", verdict, reason)["ours"] == ours


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "largest RMSE dsa_mu: does not hold; largest degradation "
                 "dsa_mu_literal: does not hold", id="real"),
    pytest.param([s("ctc", "rmse_m", 0.062), *_degradations(ctc=52.3)], H,
                 "largest RMSE ctc: holds; largest degradation ctc: holds", id="paper's CTC"),
    pytest.param([s("ctc", "rmse_m", 0.062), *_degradations(ctc=5.0, mu=-60.0)], H,
                 "largest RMSE ctc: holds; largest degradation ctc: holds",
                 id="signed: -60 % is not larger than +5 %"),
    pytest.param([s("ctc", "rmse_m", 0.062), *_degradations(ctc=None)], NC,
                 "no single-run degradation_pct for ctc", id="None is named, not 0"),
    pytest.param([s("ctc", "rmse_m", 0.062), *_degradations(mpc=None)], NC,
                 "no single-run degradation_pct for mpc", id="another's None"),
])
def test_ctc_worst(changes, verdict, reason) -> None:
    check(changes, "CTC has the largest", verdict, reason)


PAPER_RMSE = {"ctc": 0.062, "mpc": 0.043, "hinf": 0.034, "mu": 0.021, "mu_cbf": 0.0123,
              "dsa_mu": 0.008}


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "", id="real"),
    pytest.param([s(n, "rmse_m", v) for n, v in PAPER_RMSE.items()], H, "", id="paper's order"),
    pytest.param([s("mpc", "rmse_m", None)], NC, "no single-run rmse_m for mpc", id="None"),
])
def test_rmse_ordering(changes, verdict, reason) -> None:
    check(changes, "RMSE ordering", verdict, reason)


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "min h: mu -3.02 cm, mu-CBF +0.86 cm", id="real"),
    pytest.param([s("mu", "rmse_m", 0.021), s("mu_cbf", "rmse_m", 0.0123),
                  s("mu", "min_h_m", 0.001)], H, "min h: mu +0.10 cm, mu-CBF +0.86 cm",
                 id="paper's RMSEs"),
])
def test_cbf_improves_mu(changes, verdict, reason) -> None:
    check(changes, "the CBF filter improves", verdict, reason)


@pytest.mark.parametrize(("changes", "verdict", "reason", "ours"), [
    pytest.param([], NO, "the closest safe path alone has RMSE 13.15 mm: 38 % of dsa_mu's",
                 "34.59 mm +- 2.98 mm over 1000 runs, 0 failed", id="real"),
    pytest.param([mc("dsa_mu", "rmse_mean_m", 0.0085), *DSA_FAILED], H,
                 "the closest safe path alone has RMSE 13.15 mm: 155 % of dsa_mu's",
                 "8.50 mm +- 2.98 mm over 996 runs, 4 failed", id="8.5 mm, failed runs"),
])
def test_table_v_rmse(changes, verdict, reason, ours) -> None:
    assert check(changes, "Table V: DSA-mu RMSE", verdict, reason)["ours"] == ours


@pytest.mark.parametrize(("changes", "verdict", "reason", "ours"), [
    pytest.param([], NO, "a reduction of at least 35.2 %: no (-18.3 %); safety-aware baselines in "
                 "this study: mpc, mu_cbf",
                 "-18.3 % vs mu_cbf (29.25 mm over 1000 runs, 0 failed); lowest RMSE of all: "
                 "mu 0.16 mm, h < 0 in 1000 of 1000 runs", id="real"),
    pytest.param([mc("dsa_mu", "rmse_mean_m", 0.0189)], H,
                 "a reduction of at least 35.2 %: yes (35.4 %); safety-aware baselines in this "
                 "study: mpc, mu_cbf",
                 "35.4 % vs mu_cbf (29.25 mm over 1000 runs, 0 failed); lowest RMSE of all: "
                 "mu 0.16 mm, h < 0 in 1000 of 1000 runs", id="35 %"),
    pytest.param([(("controllers",), ["mu", "dsa_mu"])], NC,
                 "no safety-aware baseline (mpc, mu_cbf, pd_cbf) in this study", "-",
                 id="no baseline"),
])
def test_rmse_vs_best_baseline(changes, verdict, reason, ours) -> None:
    assert check(changes, "35.2 % lower RMSE", verdict, reason)["ours"] == ours


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "clearance = h + d_s, d_s = 5.0 cm here", id="real"),
    pytest.param([mc("dsa_mu", "min_clearance_min_m", 0.075),
                  (("scenario", "obstacle", "safety_distance"), 0.08)], H,
                 "clearance = h + d_s, d_s = 8.0 cm here", id="8 cm ring"),
    pytest.param([mc("dsa_mu", "min_clearance_min_m", None)], NC,
                 "no Monte Carlo min_clearance_min_m for dsa_mu (no completed run)", id="None"),
])
def test_min_clearance(changes, verdict, reason) -> None:
    check(changes, "min clearance", verdict, reason)


CALLS = "per-call controller wall time over 2500 calls, single runs on seeds [0]"


@pytest.mark.parametrize(("changes", "verdict"), [
    pytest.param([], H, id="real"),
    pytest.param([(("cpu_single_run", "dsa_mu", "mean_ms"), 0.9)], NO, id="0.9 ms"),
])
def test_cpu_time(changes, verdict) -> None:
    check(changes, "CPU time 0.68 ms", verdict, CALLS)


@pytest.mark.parametrize(("changes", "verdict", "reason"), [
    pytest.param([], NO, "", id="real"),
    pytest.param([(("cpu_single_run", "dsa_mu", "mean_ms"), 0.001)], H, "", id="fastest"),
    pytest.param([(("cpu_single_run", "hinf"), DELETE)], NC, "no single-run timing for hinf",
                 id="no timing"),
])
def test_shortest_cpu_time(changes, verdict, reason) -> None:
    check(changes, "DSA-mu has the shortest computation", verdict, reason)


@pytest.mark.parametrize(("changes", "verdict", "reason", "ours"), [
    pytest.param([], NO, "value 4.7 % vs 98.9 %: does not hold; highest (mu_cbf): does not "
                 "hold; success: " + SUCCESS_RULE,
                 "4.7 % of 1000 runs, 0 failed (threshold 29.30 mm); highest: mu_cbf 46.4 %",
                 id="real"),
    pytest.param([mc("dsa_mu", "success_rate", 0.99)], H, "value 99.0 % vs 98.9 %: holds; "
                 "highest (dsa_mu): holds; success: " + SUCCESS_RULE,
                 "99.0 % of 1000 runs, 0 failed (threshold 29.30 mm); highest: dsa_mu 99.0 %",
                 id="99 %"),
    pytest.param([mc("dsa_mu", "success_rate", 0.50), *DSA_FAILED], NO, "value 50.0 % vs "
                 "98.9 %: does not hold; highest (dsa_mu): holds; success: " + SUCCESS_RULE,
                 "50.0 % of 1000 runs, 4 failed (threshold 29.30 mm); highest: dsa_mu 50.0 %",
                 id="failed runs"),
    pytest.param([mc("mpc", "success_rate", None)], NC,
                 "no Monte Carlo success_rate for mpc (no completed run)", "-", id="None"),
])
def test_success_rate(changes, verdict, reason, ours) -> None:
    assert check(changes, "success rate 98.9 %", verdict, reason)["ours"] == ours


def sm(name: str, key: str, value: Any) -> tuple[tuple[str, ...], Any]:
    """An edit of one noise-free smoothness number."""
    return ("smoothness", "rows", name, key), value


@pytest.mark.parametrize(("changes", "claim", "verdict", "reason"), [
    pytest.param([], "DSA-mu commands are smoother than mu-CBF's (no chattering) [dsa_mu vs", H,
                 "dsa_mu at knob 30.00 mm, mu_cbf at knob 15.00 mm", id="smoother real"),
    pytest.param([], "DSA-mu commands are smoother than mu-CBF's (no chattering) [dsa_mu_task",
                 NO, "dsa_mu_task at knob 20.00 mm, mu_cbf_aw at knob 15.00 mm",
                 id="strongest pair: larger TV"),
    pytest.param([sm("dsa_mu", "du_max_window", 0.09)], "DSA-mu commands are smoother than "
                 "mu-CBF's (no chattering) [dsa_mu vs", NO,
                 "dsa_mu at knob 30.00 mm, mu_cbf at knob 15.00 mm", id="larger step"),
    pytest.param([], "the cascaded CBF-QP filter adds steep corrections / chatter [mu_cbf]", H,
                 "TV(u) x2.40 (bound > 1.1), max step x8.00 (bound > 2); mu_cbf at knob "
                 "15.00 mm", id="chatter real"),
    pytest.param([sm("mu_cbf_aw", "tv_u_window", 0.52), sm("mu_cbf_aw", "du_max_window", 0.015)],
                 "the cascaded CBF-QP filter adds steep corrections / chatter [mu_cbf_aw]", NO,
                 "TV(u) x1.04 (bound > 1.1), max step x1.50 (bound > 2); mu_cbf_aw at knob "
                 "15.00 mm", id="no chatter"),
    pytest.param([sm("mu_cbf", "tv_u_window", None)], "the cascaded CBF-QP filter adds steep "
                 "corrections / chatter [mu_cbf]", NC,
                 "the noise-free run of mu_cbf has no obstacle window", id="no window"),
    pytest.param([(("smoothness",), DELETE)], "the cascaded CBF-QP filter adds steep "
                 "corrections / chatter [mu_cbf]", NC, "mu, mu_cbf not in this study",
                 id="no smoothness runs"),
])
def test_command_smoothness(changes, claim, verdict, reason) -> None:
    check(changes, claim, verdict, reason)


def _mz(name: str, value: Any) -> tuple[tuple[str, ...], Any]:
    """Replace controller ``name``'s matched-safety row."""
    index = [row[0] for row in MATCHED_ROWS].index(name) + 1  # after the ideal's
    return ("matched", "rows", index), value


IDEAL = "the belief-aware ideal at P <= 0.001: 12.91 mm at margin 16.50 mm (exact P 9.96e-04)"
RED = "DSA-mu reduces RMSE vs cascaded mu-CBF by 35.5 % ["


@pytest.mark.parametrize(("changes", "claim", "verdict", "reason", "ours"), [
    pytest.param([], RED + "dsa_mu_task", H,
                 "a reduction of at least 35.5 %: yes (42.5 %); " + IDEAL,
                 "42.5 % (dsa_mu_task 14.11 mm at h_act = 20.00 mm vs mu_cbf 24.55 mm at d_m = "
                 "15.00 mm; each at P(violation) <= 0.001)", id="strongest vs paper cascade"),
    pytest.param([], RED + "dsa_mu_task, the strongest DSA-mu, vs mu_cbf_aw", NO,
                 "a reduction of at least 35.5 %: no (22.9 %); " + IDEAL,
                 "22.9 % (dsa_mu_task 14.11 mm at h_act = 20.00 mm vs mu_cbf_aw 18.31 mm at d_m = "
                 "15.00 mm; each at P(violation) <= 0.001)", id="strongest vs strongest"),
    pytest.param([], RED + "dsa_mu, the paper's DSA-mu (our reading), vs mu_cbf_aw", NO,
                 "a reduction of at least 35.5 %: no (-17.9 %); " + IDEAL,
                 "-17.9 % (dsa_mu 21.59 mm at h_act = 30.00 mm vs mu_cbf_aw 18.31 mm at d_m = "
                 "15.00 mm; each at P(violation) <= 0.001)", id="paper reading loses"),
    pytest.param([_mz("mu_cbf_aw", _matched_row("mu_cbf_aw", "d_m", None, None))],
                 RED + "dsa_mu_task, the strongest DSA-mu, vs mu_cbf_aw", NC,
                 "mu_cbf_aw: no knob value up to 80.00 mm reached P(violation) <= 0.001", "-",
                 id="cascade never safe"),
    pytest.param([(("matched",), DELETE)], RED + "dsa_mu_task", NC,
                 "dsa_mu_task, mu_cbf not in this study", "-", id="no study"),
])
def test_rmse_reduction_at_matched_safety(changes, claim, verdict, reason, ours) -> None:
    assert check(changes, claim, verdict, reason)["ours"] == ours


@pytest.mark.parametrize(("changes", "claim", "verdict", "reason", "ours"), [
    pytest.param([], "DSA-mu has the lowest RMSE of all controllers [dsa_mu_task", NO,
                 "each at P(violation) <= 0.001; paired by seed at 95%; " + IDEAL,
                 "dsa_mu_task 14.11 mm, rank 3 of 7; lowest: pd_repulsive 12.73 mm, mu_proj "
                 "13.11 mm, dsa_mu_task 14.11 mm", id="third"),
    pytest.param([_mz("pd_repulsive", _matched_row("pd_repulsive", "h_act", 0.03, 0.016)),
                  _mz("mu_proj", _matched_row("mu_proj", "m", 0.015, 0.015))],
                 "DSA-mu has the lowest RMSE of all controllers [dsa_mu_task", H,
                 "each at P(violation) <= 0.001; paired by seed at 95%; " + IDEAL,
                 "dsa_mu_task 14.11 mm, rank 1 of 7; lowest: dsa_mu_task 14.11 mm, mu_proj "
                 "15.00 mm, pd_repulsive 16.00 mm", id="first"),
    pytest.param([], "Table V: DSA-mu RMSE 0.0080 m [dsa_mu_task", NO, IDEAL,
                 "dsa_mu_task 14.11 mm at h_act = 20.00 mm (each at P(violation) <= 0.001)",
                 id="table v value"),
    pytest.param([], "35.2 % lower RMSE than the best baseline [dsa_mu_task", NO,
                 "a reduction of at least 35.2 %: no (22.9 %); baselines matched: mpc, mu_cbf, "
                 "mu_cbf_aw",
                 "22.9 % vs mu_cbf_aw 18.31 mm at d_m = 15.00 mm (each at P(violation) <= "
                 "0.001)", id="best baseline"),
    pytest.param([], "min clearance 8.0 cm [dsa_mu_task", NO,
                 "clearance = h + d_s, d_s = 5.0 cm here",
                 "min +4.90 cm over 200 runs at h_act = 20.00 mm", id="clearance"),
    pytest.param([], "success rate 98.9 %, the highest [dsa_mu_task", TIE,
                 "value 97.0 % vs 98.9 %: holds; highest (dsa_mu; exact intervals at 95%): "
                 "tie; success: completed with min h >= 0, each at P(violation) <= 0.001 (the "
                 "1.5x-the-ideal RMSE rule is dropped: it does not separate designs at "
                 "matched P)", "97.0 % of 200 runs; highest: dsa_mu 100.0 %", id="success"),
    pytest.param([], "a static repulsive law (pd_repulsive) tracks better", H,
                 "paired by seed at 95%: lower; " + IDEAL,
                 "pd_repulsive 12.73 mm at h_act = 30.00 mm vs dsa_mu 21.59 mm at h_act = 30.00 mm "
                 "(each at P(violation) <= 0.001)", id="static law"),
])
def test_claims_at_matched_safety(changes, claim, verdict, reason, ours) -> None:
    assert check(changes, claim, verdict, reason)["ours"] == ours


def _with_failures(failures: dict[str, int]) -> list:
    return [_mz(n, _matched_row(n, k, m, e, failures=failures.get(n, f)))
            for n, k, m, e, f in MATCHED_ROWS if m is not None]


def test_a_five_way_tie_at_the_top_is_a_tie_not_a_win() -> None:
    """Every design at 100 % of 200 runs: "the highest" is undecided (it held with >=)."""
    top = {n: 0 for n, *_ in MATCHED_ROWS}
    e = entry(_with_failures(top), "success rate 98.9 %, the highest [dsa_mu_task")
    assert e["verdict"] == TIE and "exact intervals at 95%): tie" in e["reason"]


def test_the_highest_success_rate_holds_only_outside_the_others_intervals() -> None:
    others = {n: 40 for n, *_ in MATCHED_ROWS}
    clear = entry(_with_failures({**others, "dsa_mu_task": 2}),
                  "success rate 98.9 %, the highest [dsa_mu_task")
    assert clear["verdict"] == H
    beaten = entry(_with_failures({**others, "dsa_mu_task": 40, "mu_proj": 0}),
                   "success rate 98.9 %, the highest [dsa_mu_task")
    assert beaten["verdict"] == NO


def test_an_rmse_inside_the_paired_noise_is_a_tie() -> None:
    """pd_repulsive 0.05 mm above dsa_mu_task, per-seed spread 2 mm: a tie, not a loss."""
    near = [_mz("pd_repulsive", _matched_row("pd_repulsive", "h_act", 0.03, 0.01416)),
            _mz("mu_proj", _matched_row("mu_proj", "m", 0.015, 0.016))]
    e = entry([*near, (("matched", "rows", 8, "tracking", "rmse_runs"),
                       list(np.array(_rmse_runs(0.01416)) + 0.002 * np.cos(np.arange(200))))],
              "DSA-mu has the lowest RMSE of all controllers [dsa_mu_task")
    assert e["verdict"] == TIE and "tied with pd_repulsive" in e["reason"]


def test_a_reduction_beyond_the_claim_holds() -> None:
    """46.2 % against the claimed 35.5 %: a result that beats an "at least" claim holds."""
    faster = _mz("mu_cbf", _matched_row("mu_cbf", "d_m", 0.015, 0.01411 / (1 - 0.462)))
    e = entry([faster], RED + "dsa_mu_task, the strongest DSA-mu, vs mu_cbf,")
    assert e["verdict"] == H and e["ours"].startswith("46.2 %")


def test_failed_runs_stay_in_the_rate_denominators() -> None:
    """4 of 10 runs fail (2 raised, 2 diverged, one of them after an h < 0): rates over 10."""
    raised = {k: None for k in ("rmse_m", "min_clearance_m", "min_h_m", "collision",
                                "safety_violation", "tv_u", "cpu_ms_mean")}
    rows = [mc_row(0.01) for _ in range(5)] + [
        mc_row(0.01, safety_violation=True, min_h_m=-0.01),
        *({**mc_row(None), **raised, "failure": "X: y"} for _ in range(2)),
        mc_row(0.5, diverged=True, failure="diverged", safety_violation=True, min_h_m=-0.2),
        mc_row(0.5, diverged=True, failure="diverged")]
    st = mc_stats(rows, threshold=0.02, safe_rmse=0.008, band=0.003)
    assert (st["runs"], st["completed"], st["failed"], st["diverged"]) == (10, 6, 4, 2)
    assert st["safety_violations"] == 1 and st["safety_violation_rate"] == pytest.approx(0.1)
    assert st["collisions"] == 0 and st["collision_rate"] == 0.0
    assert st["success_rate"] == pytest.approx(0.5)
    assert st["min_h_min_m"] == -0.01 and st["rmse_mean_m"] == pytest.approx(0.01)
    empty = mc_stats([], 0.02, 0.008, 0.003)
    assert empty["runs"] == 0 and empty["success_rate"] is None
    assert empty["safety_violation_rate"] is None and not np.isnan(empty["completed"])


# Every rule where a reason and its verdict could disagree: the "at least" claims (default
# knobs and matched safety), the value claims and the claims of parts.
AT_LEAST = [  # (ours [%], verdict): below, inside the old tolerance, at it, above it
    (20.0, NO), (30.0, NO), (35.44, NO), (35.46, H), (35.5, H), (46.2, H)]


def _says(reason: str, claimed: str) -> str:
    """What the reason says of ``at least CLAIMED %``: "yes" or "no"."""
    part = reason.split(f"at least {claimed} %: ")[1]
    return part.split(" ")[0]


@pytest.mark.parametrize(("red", "verdict"), AT_LEAST)
def test_an_at_least_rule_and_its_reason_never_disagree(red: float, verdict: str) -> None:
    got, reason = fmt.at_least(red, 35.5)
    assert got == verdict and _says(reason, "35.5") == ("yes" if verdict == H else "no")
    assert f"({float(f'{red:.1f}'):.1f} %)" in reason  # the number judged is the number shown


@pytest.mark.parametrize(("red", "verdict"), AT_LEAST)
def test_the_reduction_claims_at_default_knobs_say_what_they_judge(red: float,
                                                                   verdict: str) -> None:
    """DSA-mu's Monte Carlo RMSE set so it is ``red`` % below mu_cbf's (and the baselines')."""
    dsa = 0.0124 * (1 - red / 100)
    e = entry([mc("dsa_mu", "rmse_mean_m", dsa), mc("mu_cbf", "rmse_mean_m", 0.0124)],
              "DSA-mu reduces RMSE")
    assert e["verdict"] == verdict and _says(e["reason"], "35.5") == (
        "yes" if verdict == H else "no")
    best = entry([mc("dsa_mu", "rmse_mean_m", 0.02925 * (1 - red / 100))], "35.2 % lower RMSE")
    want = H if float(f"{red:.1f}") >= 35.2 else NO
    assert best["verdict"] == want and _says(best["reason"], "35.2") == (
        "yes" if want == H else "no")


@pytest.mark.parametrize(("red", "verdict"), AT_LEAST)
def test_the_reduction_claims_at_matched_safety_say_what_they_judge(red: float,
                                                                    verdict: str) -> None:
    cascade = _mz("mu_cbf", _matched_row("mu_cbf", "d_m", 0.015, 0.01411 / (1 - red / 100)))
    e = entry([cascade], RED + "dsa_mu_task, the strongest DSA-mu, vs mu_cbf,")
    assert e["verdict"] == verdict and _says(e["reason"], "35.5") == (
        "yes" if verdict == H else "no")


@pytest.mark.parametrize(("ours", "verdict"), [(8.9, H), (10.6, H), (10.8, NO), (7.0, H),
                                               (7.1, H), (-8.9, NO)])
def test_a_value_rule_and_its_reason_never_disagree(ours: float, verdict: str) -> None:
    """Within 20 % of 8.9: [7.12, 10.68]; the reason states the rule and its answer."""
    got, reason = fmt.value_within(ours, 8.9, "%")
    expect = H if abs(ours - 8.9) <= 0.2 * 8.9 else NO
    assert got == expect and reason.startswith(
        f"within 20 % of 8.9 %: {'yes' if expect == H else 'no'}")
    assert fmt.value_holds(ours, 8.9) == got


@pytest.mark.parametrize("parts", [[H, H], [H, NO], [NC, H], [TIE, H], [NO, NC, TIE]])
def test_a_claim_of_parts_names_each_part_with_the_verdict_it_got(parts: list[str]) -> None:
    from testbed.study.ledger.judge import all_of

    verdict, reason = all_of([(f"part {i}", v) for i, v in enumerate(parts)])
    assert reason == "; ".join(f"part {i}: {v}" for i, v in enumerate(parts))
    first = next(v for v in (NO, NC, TIE, H) if v in parts)
    assert verdict == first
