"""The claims ledger of the comparison study: one entry per claim of the abstract and Sec. V.

Verdict rules, fixed for every claim: a *value* claim holds when ours is within
``VALUE_TOLERANCE`` (20 %) of the paper's; an *at least* claim (a reduction by X %) holds when
ours is at least X, with no tolerance (:func:`testbed.study.fmt.at_least`: its verdict and its
reason come from one comparison, so they cannot disagree); an *ordering* claim (A better
than B) holds when the ordering holds in our measurement, and at matched safety only when its
interval says so (:mod:`~testbed.study.ledger.ordering`: paired by seed, 95 %), a difference
inside the interval being a "tie"; a *bound* claim holds when the bound is satisfied. A claim
that gives the paper's numbers and an ordering is judged on each part
(:func:`~testbed.study.ledger.judge.all_of`: one failing part and it does not hold), and its
reason says which part failed. "not comparable" says why the number cannot be set beside ours:
a controller not in the study, a named missing input (:mod:`~testbed.study.ledger.inputs`: no
Monte Carlo rows, a failed run, a None), a design without a mu analysis of its own, a tie that
the metric cannot break. A reason states only what the comparison measured, or is empty; a
Monte Carlo line says how many runs count and how many failed.

The claims live by subject in :mod:`~testbed.study.ledger.safety` (Tables II, III),
:mod:`~testbed.study.ledger.tracking` (Table IV), :mod:`~testbed.study.ledger.monte_carlo`
(Table V at each design's default knob), :mod:`~testbed.study.ledger.matched` (the 35.5 %, the
lowest-RMSE and the Table V claims again at matched safety, for both readings of DSA-mu against
both cascades) and :mod:`~testbed.study.ledger.smoothness` (Fig. 9, noise-free, over the
obstacle window); :data:`CLAIMS` lists them in the ledger's order. :func:`render_markdown`
writes ``comparison.md``; the paper's numbers are in
:mod:`testbed.study.paper`.
"""

from __future__ import annotations

from testbed.study.ledger import matched, monte_carlo, safety, smoothness, theorems, tracking
from testbed.study.ledger.judge import Claims, Comparison, Entry
from testbed.study.ledger.markdown import render_markdown
from testbed.study.paper import (
    DEGRADATION_RESOLUTION,
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
    SAFE_SET,
    VALUE_TOLERANCE,
)

__all__ = ["CLAIMS", "DEGRADATION_RESOLUTION", "PAPER_TABLE_II", "PAPER_TABLE_III",
           "PAPER_TABLE_IV", "PAPER_TABLE_V", "SAFE_SET", "VALUE_TOLERANCE", "Entry",
           "build_ledger", "render_markdown"]

#: Every claim family, in the ledger's order (each: comparison dict -> its entries).
CLAIMS: tuple[Claims, ...] = (
    monte_carlo.rmse_reduction_vs_cbf,
    safety.positive_margin,
    safety.table_ii_min_h,
    safety.table_ii_verdicts,
    safety.min_h_ordering,
    safety.mu_peak_drop,
    safety.table_iii_mu_peaks,
    safety.mu_cbf_own_analysis,
    safety.hinf_norm_ordering,
    safety.robust_stability,
    tracking.lowest_rmse,
    tracking.smallest_max_error,
    tracking.shortest_settling,
    tracking.lowest_degradation,
    tracking.ctc_worst,
    tracking.rmse_ordering,
    tracking.cbf_improves_mu,
    monte_carlo.table_v_rmse,
    monte_carlo.rmse_vs_best_baseline,
    monte_carlo.min_clearance,
    monte_carlo.cpu_time,
    monte_carlo.shortest_cpu_time,
    monte_carlo.success_rate,
    matched.rmse_reduction,
    matched.lowest_rmse,
    matched.table_v_rmse,
    matched.rmse_vs_best_baseline,
    matched.min_clearance,
    matched.success_rate,
    matched.static_law_matches,
    smoothness.smoother_than_cbf,
    smoothness.cbf_chatter,
    theorems.margin_holds,
    theorems.chattering_free,
    theorems.error_within_bound,
)


def build_ledger(r: Comparison) -> list[Entry]:
    """One entry per claim of the abstract and Sec. V (verdict rules: module docstring).

    Parameters
    ----------
    r : Comparison
        The comparison dict of :func:`testbed.study.compare.study.run_study` (``controllers``,
        ``single``, ``table_v``, ``robustness``, ``cpu_single_run``, ``definitions``, ``runs``).

    Returns
    -------
    list of Entry
        The ledger rows, in the order of :data:`CLAIMS`.

    """
    return [e for claims in CLAIMS for e in claims(r)]
