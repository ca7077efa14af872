"""The files of a report directory, and the titles of its figures."""

from __future__ import annotations

from pathlib import Path

from testbed.study.reproduce.reproduction import COMPARISON, FIGURES, MATCHED, ROBUSTNESS

#: The repository (``pyproject.toml``, ``docs/formulation.md``).
ROOT = Path(__file__).resolve().parents[3]
#: The report's context, its deterministic numbers and the stages / versions / machine.
CONTEXT, NUMBERS, MANIFEST = "report.json", "numbers.json", "reproduce.json"
#: Files copied by :func:`~testbed.study.report.export.export_reference` (besides the PNGs).
EXPORTED = (CONTEXT, NUMBERS, MANIFEST, "formulation.md", f"{COMPARISON}/comparison.md",
            f"{COMPARISON}/comparison.json", f"{ROBUSTNESS}/robustness.md",
            f"{ROBUSTNESS}/robustness.json", f"{FIGURES}/metrics.json",
            f"{MATCHED}/matched.md", f"{MATCHED}/matched.json")
#: Files the report links when present: (path relative to the report, label).
LINKED = ((f"{MATCHED}/matched.md", "matched safety: the answer, the table, the method"),
          (f"{MATCHED}/matched.json", "matched safety: every knob value, proposal, campaign"),
          (f"{COMPARISON}/comparison.md", "comparison study (Markdown)"),
          (f"{COMPARISON}/comparison.json", "comparison study (JSON)"),
          (f"{ROBUSTNESS}/robustness.md", "robustness analysis (Markdown)"),
          (f"{ROBUSTNESS}/robustness.json", "robustness analysis (JSON)"),
          (NUMBERS, "the deterministic numbers"), (MANIFEST, "stages, versions, machine"),
          (f"{FIGURES}/metrics.json", "metrics of the runs the figures show"),
          ("formulation.md", "formulation (copy of docs/formulation.md)"))
FIGURE_TITLES: dict[str, str] = {
    "matched_safety": "Matched safety: each design's RMSE against its violation probability (log "
               "axis, intervals) at its matched knob, beside the belief-aware ideal",
    "fig2_paths": "Figs. 2, 4-6: end-effector paths in the workspace",
    "fig3_safe_set": "Fig. 3: the safe set h(p) >= 0 in the workspace",
    "fig7_barrier": "Fig. 7: barrier h(t) of every controller (h = 0 dashed)",
    "fig8_mu_bounds": "Fig. 8: mu upper and lower bounds against frequency, per design",
    "fig9_torque": "Fig. 9: torque against time and clearance; where safety acts",
    "fig10_tracking_error": "Fig. 10: tracking error, disturbance window shaded",
    "mc_histograms": "Monte Carlo: histograms of RMSE and min clearance per controller",
}
