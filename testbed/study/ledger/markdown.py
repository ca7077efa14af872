"""``comparison.md``: Tables II, IV and V with the paper's numbers beside ours, and the ledger.

Lengths are written in mm (RMSE, errors) or cm (min h, clearance), rates in %, times in s and
ms; every cell is :func:`testbed.study.fmt.number` of the SI value in ``r``.
"""

from __future__ import annotations

from testbed.study.fmt import mm, robust_stability
from testbed.study.fmt import number as _f
from testbed.study.frontier.matched.tables import answer, decisive_table
from testbed.study.ledger.judge import Comparison
from testbed.study.paper import PAPER_TABLE_II, PAPER_TABLE_IV, PAPER_TABLE_V, VALUE_TOLERANCE


def _header(r: Comparison) -> list[str]:
    """Title, seeds, runs and the success rule (thresholds in mm)."""
    sc, d = r["scenario"], r["definitions"]
    return [f"# Comparison study: scenario `{sc['name']}`", "",
            f"Single runs: seed {r['seed']}. Monte Carlo: {r['runs']} runs per controller "
            f"(campaign seed {r['seed']}). Uncertainty-free variant: {d['uncertainty_free']}. "
            f"Success: {d['success_rule']}; safety-induced RMSE {mm(d['safety_induced_rmse_m'])},"
            f" threshold {mm(d['success_threshold_m'])}.", ""]


def _table_ii(r: Comparison) -> list[str]:
    """Table II: collision, min h [cm], violation of each single run, the paper's beside."""
    s = r["single"]
    lines = ["## Table II: safety (single run)", "",
             "| controller | collision | min h [cm] | safety violation | paper: collision "
             "| paper: min h [cm] | paper: violation |", "|---|---|---|---|---|---|---|"]
    for n in r["controllers"]:
        p = PAPER_TABLE_II.get(n)
        lines.append(f"| {n} | {_f(s[n]['collision'])} | {_f(s[n]['min_h_m'], 100)} "
                     f"| {_f(s[n]['safety_violation'])} | {_f(p[0]) if p else '-'} "
                     f"| {_f(p[1], 100) if p else '-'} | {_f(p[2]) if p else '-'} |")
    return lines


def _table_iv(r: Comparison) -> list[str]:
    """Table IV: RMSE and max error [mm], settling [s], degradation [%], robust stability."""
    s, free, sc = r["single"], r["uncertainty_free"], r["scenario"]
    lines = ["## Table IV: tracking under uncertainty (single run)", "",
             "| controller | RMSE [mm] | max error [mm] | settling [s] "
             "| RMSE uncertainty-free [mm] | degradation [%] | robust stability "
             "| paper: RMSE [mm] | paper: max [mm] | paper: settling [s] "
             "| paper: degradation [%] | paper: RS |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in r["controllers"]:
        p4 = PAPER_TABLE_IV.get(n)
        pc = [_f(p4[0], 1e3), _f(p4[1], 1e3), _f(p4[2]), _f(p4[3]), p4[4]] if p4 else ["-"] * 5
        lines.append(f"| {n} | {_f(s[n]['rmse_m'], 1e3)} | {_f(s[n]['max_error_m'], 1e3)} "
                     f"| {_f(s[n]['settling_time_s'])} | {_f(free[n]['rmse_m'], 1e3)} "
                     f"| {_f(s[n]['degradation_pct'])} | {robust_stability(r['robustness'][n])} | "
                     + " | ".join(pc) + " |")
    return lines + ["", f"Settling: band {_f(sc['settle_band_m'], 1e3)} mm in the window "
                    f"{sc['settle_window_s']} s (0: never left the band; -: not settled)."]


def _table_v(r: Comparison) -> list[str]:
    """Table V: Monte Carlo RMSE [mm], clearance and min h [cm], rates [%], CPU [ms]."""
    names, tv, cpu = r["controllers"], r["table_v"], r["cpu_single_run"]
    lines = [f"## Table V: Monte Carlo, {r['runs']} runs", "",
             "| controller | RMSE mean +- std [mm] | 95 % interval [mm] | min clearance: min / "
             "mean [cm] | min h: min [cm] | violation (h < 0) [%] | collision [%] | CPU "
             "single-run mean / p95 / max [ms] | success [%] | success, no-collision rule [%] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for n in names:
        m, c = tv[n], cpu[n]
        lines.append(
            f"| {n} | {_f(m['rmse_mean_m'], 1e3)} +- {_f(m['rmse_std_m'], 1e3)} "
            f"| {_f(m['rmse_p2_5_m'], 1e3)} - {_f(m['rmse_p97_5_m'], 1e3)} "
            f"| {_f(m['min_clearance_min_m'], 100)} / {_f(m['min_clearance_mean_m'], 100)} "
            f"| {_f(m['min_h_min_m'], 100)} | {_f(m['safety_violation_rate'], 100)} "
            f"| {_f(m['collision_rate'], 100)} | {c['mean_ms']:.4f} / {c['p95_ms']:.4f} / "
            f"{c['max_ms']:.3f} | {_f(m['success_rate'], 100)} "
            f"| {_f(m['success_rate_no_collision'], 100)} |")
    return lines + ["", "CPU: per-call controller wall time from `simulate` on seeds "
                    f"{r['timing_seeds']} (the campaign's lockstep rows hold a per-run share of "
                    "a batched step, not comparable). 95 % interval: 2.5 and 97.5 percentiles. "
                    "Rates are over all runs, failed ones included; RMSE, clearance and min h "
                    "over the completed runs. Failed runs (diverged among them): "
                    + ", ".join(f"{n} {tv[n]['failed']} ({tv[n]['diverged']})"
                                for n in names) + "."]


def _paper_table_v(r: Comparison) -> list[str]:
    """The paper's Table V (RMSE in mm) and our success rate [%] at other thresholds."""
    names, tv = r["controllers"], r["table_v"]
    factors = tv[names[0]]["success_sensitivity"]
    lines = ["Paper's Table V (other papers' methods, and DSA-mu):", "",
             "| method | RMSE [mm] | min clearance [cm] | CPU [ms] | success [%] |",
             "|---|---|---|---|---|"]
    lines += [f"| {k} | {v[0] * 1e3:.1f} | {v[1]} | {v[2]} | {v[3]} |"
              for k, v in PAPER_TABLE_V.items()]
    lines += ["", "Success rate [%] at other thresholds (factor x safety-induced RMSE + band):",
              "", "| controller | " + " | ".join(f"x{k}" for k in factors) + " |",
              "|---|" + "---|" * len(factors)]
    return lines + [f"| {n} | " + " | ".join(_f(v, 100) for v in
                                             tv[n]["success_sensitivity"].values()) + " |"
                    for n in names]


def _matched(r: Comparison) -> list[str]:
    """The matched-safety table the ``[at matched safety]`` claims read (if the study has it)."""
    data = r.get("matched")
    if data is None:
        return ["## Matched safety", "", "Not in this comparison (run `matched`, or "
                "`compare --matched DIR`): the claims at matched safety are not comparable.", ""]
    return [f"## Matched safety at P(violation) <= {data['settings']['p_star']:g}", "",
            answer(data), "", decisive_table(data), ""]


def _ledger(r: Comparison) -> list[str]:
    """The claims ledger, verdicts in bold."""
    return ["## Claims ledger", "",
            f"Verdicts: value claims hold within {VALUE_TOLERANCE:.0%}; \"at least X\" claims (a "
            "reduction by X %) when ours is at least X; orderings hold when the "
            "ordering holds; bounds when satisfied; a claim of several parts when every part "
            "holds (the reason gives each part's verdict).", "",
            "| claim | source | paper | ours | verdict | reason |", "|---|---|---|---|---|---|",
            *(f"| {e['claim']} | {e['source']} | {e['paper']} | {e['ours']} "
              f"| **{e['verdict']}** | {e['reason']} |" for e in r["ledger"])]


def render_markdown(r: Comparison) -> str:
    """``comparison.md`` of a comparison dict that holds its ``ledger``.

    Parameters
    ----------
    r : Comparison
        The dict of :func:`testbed.study.compare.study.run_study`, ``ledger`` included.

    Returns
    -------
    str
        The Markdown text: Tables II, IV, V, the paper's Table V, the success sensitivity, the
        ledger and the wall time of each stage [s].

    """
    lines = [*_header(r), *_table_ii(r), "", *_table_iv(r), "", *_table_v(r), "",
             *_paper_table_v(r), "", *_matched(r), *_ledger(r)]
    wall = r["wall_s"]
    lines += ["", "Wall time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in wall.items()), ""]
    return "\n".join(lines)
