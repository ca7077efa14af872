"""The summary of one search, ``falsify.md``: what was searched, the worst found, its replay.

Numbers are written by :mod:`testbed.study.fmt` (lengths in mm); the report's section across
controllers is :mod:`testbed.study.falsify.section`.
"""

from __future__ import annotations

from typing import Any

from testbed.study import fmt


def markdown(data: dict[str, Any]) -> str:
    """The summary of one search (:func:`testbed.study.falsify.store.result_dict`'s data)."""
    w, mc, sims = data["worst"], data["monte_carlo"], data["simulations"]
    lines = [f"# Falsification of `{data['controller']}` on `{data['scenario']['name']}`", "",
             f"Objective {data['metric']} ({data['objective']}), {data['optimizer']}, seed "
             f"{data['seed']}, {sims['search']} simulations (+ {sims['extra']}: nominal draw"
             f"{', mu candidate' if data['mu'] else ''}); noise seed {data['noise_seed']} held "
             "fixed.", "",
             f"- worst found: {fmt.number(w['objective'], 1e3, 4)} mm (candidate {w['index']}, "
             f"{w['source']}); replay: `{data['replay_command']}`",
             f"- nominal draw: {fmt.number(data['nominal_objective'], 1e3, 4)} mm"]
    if mc:
        lines.append(f"- Monte Carlo worst of {mc['runs']} runs (campaign seed "
                     f"{mc['campaign_seed']}): {fmt.number(mc['worst_objective'], 1e3, 4)} mm")
    mu = data["mu"]
    if mu:
        lines.append(f"- mu worst Delta of `{mu['design']}` (mu upper {mu['mu_upper_peak']:.3g}, "
                     f"at {mu['omega_rad_s']:.3g} rad/s), mapped to mass scales (relative "
                     f"residual {mu['relative_residual']:.3f}): "
                     f"{fmt.number(mu['objective'], 1e3, 4)} mm; {mu['verdict']['note']}")
    lines += ["", "| dimension | range | worst |", "|---|---|---|"]
    for d in data["dimensions"]:
        lines.append(f"| {d['name']} | [{d['low']:.4g}, {d['high']:.4g}] {d['unit']} | "
                     f"{w['values'][d['name']]:.6g} |")
    return "\n".join(lines) + "\n"
