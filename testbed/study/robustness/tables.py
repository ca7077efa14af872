"""``robustness.md``: Table III beside the paper's, and the safety-margin prediction.

Numbers are written by :mod:`testbed.study.fmt` (three significant digits); a value the
analysis could not give (no uncertainty in the design model) is ``n/a``.
"""

from __future__ import annotations

from typing import Any

from testbed.design.analysis import PAPER_TABLE_III
from testbed.design.certificates import from_dict, markdown_table
from testbed.study import fmt

#: A cell the analysis has no value for (robust stability of a design without uncertainty).
NOT_ANALYSED = "n/a"

_INTRO = [
    "# Robustness of the synthesized designs (Table III, Fig. 8)",
    "",
    "Each design on the model it was certified on (`controllers/synthesized/NAME.plant.npz`);",
    "`common` columns: the design's tracking part on the classical-mu model (Delta_p plus",
    "tracking performance), the same model for all. mu_cbf has no row of its own: its linear",
    "part is `mu`, and the CBF-QP filter is nonlinear, outside what mu analysis covers.",
    "",
    "| design | norm T_zw (ours) | norm T_zw (paper) | mu upper | mu lower | mu (paper) "
    "| RS mu | robust stability | common mu | common RS mu |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


_CERTIFICATES = [
    "## What each certificate covers",
    "",
    "`mu upper` above is the LTI certificate: frequency-dependent D scales, valid against",
    "frozen (LTI) blocks only. The safety activation (theta switching 0/1, the normal n turning",
    "along the arc) and the Jacobian error vary in time, so the certificate that covers them is",
    "the scaled small-gain bound with constant D on those blocks (bold) and frequency-dependent",
    "D on the parametric ones (`testbed/design/certificates.py`). Below 1: certified against",
    "that time variation; at or above 1 the sufficient test fails (not a proof of instability).",
    "",
]


def _cell(value: float | bool | None) -> str:
    """A table cell: :func:`testbed.study.fmt.number`, or ``n/a`` where there is no value."""
    return NOT_ANALYSED if value is None else fmt.number(value)


def _table_iii_row(r: dict[str, Any]) -> str:
    """One design's line of Table III, the paper's values beside ours (``-``: none)."""
    paper = PAPER_TABLE_III.get(r["design"])
    return (f"| {r['design']} | {_cell(r['hinf_norm_Tzw'])} "
            f"| {_cell(paper[0]) if paper else '-'} "
            f"| {_cell(r['mu_upper_peak'])} | {_cell(r['mu_lower_peak'])} "
            f"| {_cell(paper[1]) if paper else '-'} | {_cell(r['rs_mu_peak'])} "
            f"| {_cell(r['robust_stability'])} | {_cell(r['common_mu_peak'])} "
            f"| {_cell(r['common_rs_mu_peak'])} |")


def _prediction_lines(preds: list[dict[str, Any]], arc_s: float) -> list[str]:
    """The safety-margin section: predicted min h [cm] at DC and arc frequency, measured."""
    lines = [
        "## Safety margin: prediction against MuJoCo",
        "",
        "min h ~= alpha h_act - (1 - alpha) depth, depth = 3 cm; alpha at DC and at the",
        f"obstacle-arc frequency pi / {arc_s:.2f} s. Measured: `paper`, seed 0.",
        "",
        "| design | h_act [cm] | alpha DC | predicted min h DC [cm] | alpha arc "
        "| predicted min h arc [cm] | measured min h [cm] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in preds:
        p = r["safety_prediction"]
        measured = fmt.number(r["measured_min_h_m"], 100) if "measured_min_h_m" in r else "-"
        lines.append(
            f"| {r['design']} | {100 * p['activation_m']:.1f} | {p['alpha_dc']:.3f} "
            f"| {100 * p['predicted_min_h_dc_m']:.2f} | {p['alpha_arc']:.3f} "
            f"| {100 * p['predicted_min_h_arc_m']:.2f} | {measured} |")
    return lines


def markdown(rows: list[dict[str, Any]], arc_s: float) -> str:
    """The text of ``robustness.md``.

    Parameters
    ----------
    rows : list of dict
        One per design (``designs`` of :func:`testbed.design.analysis.robustness`), SI units.
    arc_s : float
        Time the reference spends inside the barrier [s] (sets the arc frequency).

    """
    lines = [*_INTRO, *(_table_iii_row(r) for r in rows),
             "", "Paper, cascaded mu-CBF: norm 0.96, mu 0.74, robust stability yes.", ""]
    certs = [from_dict(r["certificate"]) for r in rows if r.get("certificate")]
    if certs:
        lines += [*_CERTIFICATES, markdown_table(certs), ""]
    preds = [r for r in rows if "safety_prediction" in r]
    if preds:
        lines += _prediction_lines(preds, arc_s)
    return "\n".join(lines) + "\n"
