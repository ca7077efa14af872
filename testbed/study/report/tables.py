"""The report's tables: the claims ledger, Tables II-V (the paper's beside ours), the scenarios.

A table is plain data: ``id``, ``title``, ``note``, ``headers`` and ``rows`` of strings. Cells
are :func:`testbed.study.fmt.number` of the SI values: lengths in mm or cm, rates in %, times
in s, CPU time in ms (as the headers say).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from testbed.study.falsify.section import falsification_table
from testbed.study.fmt import number as _f
from testbed.study.fmt import robust_stability
from testbed.study.frontier.matched import tables as matched_tables
from testbed.study.paper import (
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
    VALUE_TOLERANCE,
)
from testbed.study.reproduce.reproduction import QUICK_DURATION_S, Reproduction
from testbed.study.reproduce.stages import campaign_minima

Table = dict[str, Any]


def _table(tid: str, title: str, headers: Sequence[str], rows: Sequence[Sequence[Any]],
           note: str = "") -> Table:
    """One table, every cell as text."""
    return {"id": tid, "title": title, "note": note, "headers": list(headers),
            "rows": [[str(c) for c in r] for r in rows]}


def _ledger(rep: Reproduction) -> Table:
    """The claims ledger of the comparison."""
    return _table("ledger", "Claims ledger", ("claim", "source", "paper", "ours", "verdict",
                                              "reason"),
                  [[e["claim"], e["source"], e["paper"], e["ours"], e["verdict"], e["reason"]]
                   for e in rep.comparison["ledger"]],
                  f"Value claims hold within {VALUE_TOLERANCE:.0%} of the paper's number; "
                  "\"at least X\" claims (a reduction by X %) when ours is at least X; "
                  "orderings when the ordering holds; bounds when satisfied.")


def _table_ii(rep: Reproduction) -> Table:
    """Table II: collision, min h [cm], violation of one seeded run per controller."""
    r, s = rep.comparison, rep.comparison["single"]
    rows = []
    for n in rep.controllers:
        p = PAPER_TABLE_II.get(n)
        rows.append([n, _f(s[n]["collision"]), _f(s[n]["min_h_m"], 100),
                     _f(s[n]["safety_violation"]), _f(p[0]) if p else "-",
                     _f(p[1], 100) if p else "-", _f(p[2]) if p else "-"])
    return _table("table2", "Table II: safety, one seeded run",
                  ("controller", "collision", "min h [cm]", "safety violation",
                   "paper: collision", "paper: min h [cm]", "paper: violation"), rows,
                  f"Seed {r['seed']}. Violation: min h < 0; collision: min clearance < 0.")


def _table_iii(rep: Reproduction) -> Table:
    """Table III: ||T_zw||_inf and mu peaks [-] of the synthesized designs."""
    rows = []
    for row in rep.robustness.get("designs", []):
        p3 = PAPER_TABLE_III.get(row["design"])
        rows.append([row["design"], _f(row["hinf_norm_Tzw"]), _f(p3[0]) if p3 else "-",
                     _f(row["mu_upper_peak"]), _f(row["mu_lower_peak"]),
                     _f(p3[1]) if p3 else "-", _f(row.get("rs_mu_peak")),
                     _f(row.get("robust_stability")), p3[2] if p3 else "-",
                     _f(row.get("common_mu_peak")), _f(row.get("common_rs_mu_peak"))])
    p3 = PAPER_TABLE_III.get("mu_cbf")
    if p3:
        rows.append(["mu_cbf", "= mu (linear part)", _f(p3[0]), "-", "-", _f(p3[1]), "-", "-",
                     p3[2], "-", "-"])
    return _table("table3", "Table III: robustness of the synthesized designs",
                  ("design", "||T_zw||_inf", "paper: ||T_zw||", "mu upper peak",
                   "mu lower peak", "paper: mu", "RS mu", "robust stability",
                   "paper: RS", "common mu", "common RS mu"), rows,
                  "Each design on its own certified model; common: the classical-mu model "
                  "for all. The values depend on weights the paper does not give.")


def _table_iv(rep: Reproduction) -> Table:
    """Table IV: RMSE and max error [mm], settling [s], degradation [%], robust stability."""
    r = rep.comparison
    s, free, d = r["single"], r["uncertainty_free"], r["definitions"]
    rows = []
    for n in rep.controllers:
        p4 = PAPER_TABLE_IV.get(n)
        pc = [_f(p4[0], 1e3), _f(p4[1], 1e3), _f(p4[2]), _f(p4[3]), p4[4]] if p4 else ["-"] * 5
        rows.append([n, _f(s[n]["rmse_m"], 1e3), _f(s[n]["max_error_m"], 1e3),
                     _f(s[n]["settling_time_s"]), _f(free[n]["rmse_m"], 1e3),
                     _f(s[n]["degradation_pct"]), robust_stability(r["robustness"][n]), *pc])
    return _table("table4", "Table IV: tracking under uncertainty, one seeded run",
                  ("controller", "RMSE [mm]", "max error [mm]", "settling [s]",
                   "RMSE uncertainty-free [mm]", "degradation [%]", "robust stability",
                   "paper: RMSE [mm]", "paper: max [mm]", "paper: settling [s]",
                   "paper: degradation [%]", "paper: RS"), rows,
                  f"Uncertainty-free: {d['uncertainty_free']}. Degradation: "
                  f"{d['degradation_pct']}.")


def _table_v(rep: Reproduction) -> Table:
    """Table V: Monte Carlo RMSE [mm], clearance and min h [cm], rates [%], CPU [ms]."""
    r = rep.comparison
    tv, cpu, d = r["table_v"], r["cpu_single_run"], r["definitions"]
    rows, labels = [], _labels(rep)
    for n in rep.controllers:
        m, c = tv[n], cpu[n]
        rows.append([labels.get(n, n), f"{_f(m['rmse_mean_m'], 1e3)} +- {_f(m['rmse_std_m'], 1e3)}",
                     f"{_f(m['rmse_p2_5_m'], 1e3)} - {_f(m['rmse_p97_5_m'], 1e3)}",
                     f"{_f(m['min_clearance_min_m'], 100)} / "
                     f"{_f(m['min_clearance_mean_m'], 100)}", _f(m["min_h_min_m"], 100),
                     _f(m["safety_violation_rate"], 100), _f(m["collision_rate"], 100),
                     f"{m['failed']} / {m['diverged']}",
                     f"{c['mean_ms']:.4f} / {c['p95_ms']:.4f}", _f(m["success_rate"], 100)])
    return _table("table5", f"Table V: Monte Carlo, {r['runs']} runs per controller",
                  ("controller", "RMSE mean +- std [mm]", "95 % interval [mm]",
                   "min clearance min / mean [cm]", "min h min [cm]", "violation (h < 0) [%]",
                   "collision [%]", "failed / diverged", "CPU mean / p95 [ms]",
                   "success [%]"), rows,
                  f"Controllers as NAME@knob, the safety knob [m] they ran at. "
                  f"Success: {d['success_rule']}; threshold "
                  f"{_f(d['success_threshold_m'], 1e3)} mm. CPU: per-call controller wall "
                  "time of single runs (machine dependent, not part of numbers.json).")


def _labels(rep: Reproduction) -> dict[str, str]:
    """Each controller's ``NAME@knob`` from its Monte Carlo rows (the name without a knob)."""
    return {str(r["controller"]): str(r.get("label") or r["controller"])
            for r in rep.mc_rows or () if r.get("controller") is not None}


def _paper_table_v() -> Table:
    """The paper's Table V (RMSE in mm, clearance in cm, CPU in ms, success in %)."""
    return _table("table5_paper", "Table V of the paper (other papers' methods and DSA-mu)",
                  ("method", "RMSE [mm]", "min clearance [cm]", "CPU [ms]", "success [%]"),
                  [[k, f"{v[0] * 1e3:.1f}", v[1], v[2], v[3]]
                   for k, v in PAPER_TABLE_V.items()])


def _success_sensitivity(rep: Reproduction) -> Table:
    """Success rate [%] of each controller at the other threshold factors."""
    names, tv = list(rep.controllers), rep.comparison["table_v"]
    factors = list(tv[names[0]]["success_sensitivity"]) if names else []
    return _table("success_sensitivity", "Success rate [%] at other thresholds",
                  ["controller"] + [f"x{k}" for k in factors],
                  [[n] + [_f(tv[n]["success_sensitivity"][k], 100) for k in factors]
                   for n in names],
                  "Threshold: factor x safety-induced RMSE + settle band.")


def _scenarios(rep: Reproduction) -> Table:
    """One seeded run per scenario and controller: errors, min h, clearance [mm], flags."""
    rows = [[sc, m.get("label") or n, _f(m["rmse_m"], 1e3), _f(m["max_error_m"], 1e3),
             _f(m["min_h_m"], 1e3), _f(m["min_clearance_m"], 1e3),
             _f(m.get("safety_violation")), _f(m["collision"]), _f(m["diverged"]),
             _f(m["settling_time_s"]), _f(m["saturation_fraction"], 100)]
            for sc, per in rep.scenarios.items() for n, m in per.items()]
    return _table("scenarios", "Every scenario, one seeded run per controller",
                  ("scenario", "controller", "RMSE [mm]", "max error [mm]", "min h [mm]",
                   "min clearance [mm]", "violation", "collision", "diverged", "settling [s]",
                   "torque saturated [%]"), rows,
                  f"Seed {rep.config.seed}; scenario definitions in docs/formulation.md, "
                  "section 4." + (f" Quick mode: every scenario cut to {QUICK_DURATION_S:g} s."
                                  if rep.config.quick else ""))


def _matched(rep: Reproduction) -> Table | None:
    """Each design at its matched knob of P(violation) <= p*, beside the belief-aware ideal."""
    data = rep.matched
    if not data:
        return None
    rows = []
    for row in data["rows"]:
        cells = matched_tables.cells(row)
        rows.append([cells[k].strip("`") for k in matched_tables.KEYS])
    s = data["settings"]
    return _table("matched", f"Matched safety: each design at its smallest knob with "
                  f"P(violation) <= {s['p_star']:g}", ("design", "what it is", "knob",
                  "matched [mm]", f"P(violation) [{100 * s['confidence']:g} % interval]",
                  "decided", "runs (search)", "RMSE [mm]", "window RMSE [mm]",
                  "ratio to ideal"), rows, matched_tables.answer(data)
                  + " Method, seeds and code: matched/matched.md.")


def _regime_map(rep: Reproduction) -> Table | None:
    """Per claim (Table IV's degradation and robust stability), per regime: the verdict."""
    entries = rep.regime_map.get("entries") if rep.regime_map else None
    if not entries:
        return None
    regimes = list(dict.fromkeys(e["regime"] for e in entries))
    claims = list(dict.fromkeys(e["claim"] for e in entries))
    cell = {(e["claim"], e["regime"]): e for e in entries}
    rows = []
    for c in claims:
        first = next(e for e in entries if e["claim"] == c)
        rows.append([c, first["paper"]] + [
            f"{cell[(c, g)]['verdict']}: {cell[(c, g)]['ours']}" if (c, g) in cell else "-"
            for g in regimes])
    return _table("regime_map", "Regime map: Table IV's robustness claims in each regime",
                  ["claim", "paper", *regimes], rows,
                  f"From the stored regime sweep {rep.regime_map['source']} (`python -m testbed "
                  "sweep --regimes ...`, docs/regimes.md), not re-run by this reproduction. "
                  "Degradation: the worst +-20 % mass/inertia corner against nominal masses, "
                  "obstacle-free twins of each regime.")


def all_tables(rep: Reproduction) -> list[Table]:
    """The claims ledger, Tables II-V (paper beside measured) and the scenario table.

    Parameters
    ----------
    rep : Reproduction
        Its ``comparison`` (ledger included), ``robustness`` and ``scenarios``.

    Returns
    -------
    list of dict
        Tables ``matched`` (when the reproduction ran the matched study), ``ledger``, ``table2``,
        ``table3``, ``table4``, ``regime_map`` (when a stored sweep is found), ``table5``,
        ``falsification`` (when it ran), ``table5_paper``,
        ``success_sensitivity``, ``scenarios``, in that order.

    """
    matched = _matched(rep)
    worst = ([falsification_table(rep.falsification, campaign_minima(rep))]
             if rep.falsification else [])
    regimes = _regime_map(rep)
    return [*([matched] if matched else []), _ledger(rep), _table_ii(rep), _table_iii(rep),
            _table_iv(rep), *([regimes] if regimes else []), _table_v(rep), *worst,
            _paper_table_v(), _success_sensitivity(rep), _scenarios(rep)]
