"""Claims on safety and robustness: the abstract's safety margin, Tables II and III, Fig. 8.

Safety numbers are single seeded runs (``r["single"]``, min h [m]) unless the claim is about the
Monte Carlo (``r["table_v"]``); robustness numbers come from the stored designs' mu analysis
(``r["robustness"]``, mu and ||T_zw||_inf [-]).
"""

from __future__ import annotations

import functools

from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Entry, Measured, claim, entry, judge
from testbed.study.paper import PAPER_TABLE_II

#: The designs of Table II, with the names the claims use.
TABLE_II_LABELS = (("mu", "classical mu"), ("mu_cbf", "cascaded mu-CBF"), ("dsa_mu", "DSA-mu"))


@claim(("dsa_mu",), "DSA-mu keeps a positive safety margin under +-20 % uncertainty",
       "abstract, Fig. 7", "h > 0 throughout")
def positive_margin(r: Comparison) -> Measured:
    """Bound: the smallest min h [m] over DSA-mu's Monte Carlo runs is >= 0."""
    m = r["table_v"]["dsa_mu"]
    return (f"min h over {m['runs']} runs {fmt.cm(m['min_h_min_m'])}, violations "
            f"{100 * m['safety_violation_rate']:.1f} %", fmt.holds(m["min_h_min_m"] >= 0), "")


def _table_ii_row(r: Comparison, name: str, h: float, violated: bool) -> Measured:
    """Value: min h [m] of one single run against Table II's, once the sign agrees."""
    m = r["single"][name]
    sign_ok = (m["min_h_m"] < 0) == violated
    verdict = fmt.value_holds(m["min_h_m"], h) if sign_ok else fmt.DOES_NOT_HOLD
    reason = ("sign (violated or not) agrees" if sign_ok else "sign differs") + (
        "; the depth of a violation is set by our obstacle placement (reference 3 cm "
        "inside the ring)" if violated else "")
    return (f"min h {fmt.cm(m['min_h_m'])}, violation {'yes' if m['min_h_m'] < 0 else 'no'}"
            f", collision {'yes' if m['collision'] else 'no'}", verdict, reason)


def table_ii_min_h(r: Comparison) -> list[Entry]:
    """Table II, one claim per design: its min h [m] and whether safety is violated."""
    out = []
    for name, label in TABLE_II_LABELS:
        _, h, violated = PAPER_TABLE_II[name]
        out.append(judge(r, (name,), f"Table II {label}: min h = {h} m, "
                         f"{'violated' if violated else 'satisfied'}", "Table II", fmt.cm(h),
                         functools.partial(_table_ii_row, r, name, h, violated)))
    return out


@claim(("mu", "mu_cbf", "dsa_mu"), "classical mu violates safety; mu-CBF and DSA-mu satisfy it",
       "Table II", "violated / satisfied / satisfied")
def table_ii_verdicts(r: Comparison) -> Measured:
    """Ordering: mu's min h < 0 <= min h of mu-CBF and DSA-mu (single runs)."""
    s = r["single"]
    return (" / ".join("violated" if s[n]["min_h_m"] < 0 else "satisfied"
                       for n in ("mu", "mu_cbf", "dsa_mu")),
            fmt.holds(s["mu"]["min_h_m"] < 0 <= min(s["mu_cbf"]["min_h_m"],
                                                    s["dsa_mu"]["min_h_m"])),
            "single seeded run; Table V gives the Monte Carlo rates")


@claim(("mu", "mu_cbf", "dsa_mu"), "min h ordering DSA-mu > mu-CBF > mu", "Table II, Sec. V",
       "0.0152 > 0.0060 > -0.0018")
def min_h_ordering(r: Comparison) -> Measured:
    """Ordering: min h [m] of DSA-mu > mu-CBF > mu (single runs)."""
    s = r["single"]
    return (f"{fmt.cm(s['dsa_mu']['min_h_m'])} / {fmt.cm(s['mu_cbf']['min_h_m'])} / "
            f"{fmt.cm(s['mu']['min_h_m'])}",
            fmt.holds(s["dsa_mu"]["min_h_m"] > s["mu_cbf"]["min_h_m"] > s["mu"]["min_h_m"]), "")


def _mu_peaks(r: Comparison) -> Measured:
    """Ordering: DSA-mu's mu upper peak [-] below mu's (own models; common model beside)."""
    rob = r["robustness"]
    mu, dsa = rob["mu"]["mu_upper_peak"], rob["dsa_mu"]["mu_upper_peak"]
    return (f"mu {mu:.3f} -> DSA-mu {dsa:.3f} (own models; common model "
            f"{rob['mu']['common_mu_peak']:.3f} -> {rob['dsa_mu']['common_mu_peak']:.3f})",
            fmt.holds(dsa < mu), "ordering checked; values depend on weights the paper does not "
            "give (not comparable as numbers)")


@claim(("mu", "dsa_mu"), "peak mu drops 0.91 -> 0.67 (26 %) with DSA-mu", "Sec. V, Fig. 8",
       "0.91 -> 0.67")
def mu_peak_drop(r: Comparison) -> Measured:
    """Sec. V: the mu peak drops from mu to DSA-mu (see :func:`_mu_peaks`)."""
    return _mu_peaks(r)


@claim(("mu", "dsa_mu"), "Table III mu peaks 0.82 (mu) / 0.74 (mu-CBF) / 0.63 (DSA-mu)",
       "Table III", "0.82 / 0.74 / 0.63")
def table_iii_mu_peaks(r: Comparison) -> Measured:
    """Table III: the mu peaks, ordering only (see :func:`_mu_peaks`)."""
    return _mu_peaks(r)


def mu_cbf_not_analysed(r: Comparison) -> list[Entry]:
    """Table III's own mu and ||T_zw|| of mu-CBF: not comparable, whatever ``r`` holds."""
    return [entry("Table III: mu-CBF has its own mu (0.74) and ||T_zw|| (0.96)", "Table III",
                  "0.74, 0.96", "= mu's linear part", fmt.NOT_COMPARABLE,
                  "the cascaded design's linear part is mu; the QP filter is a nonlinear "
                  "projection that mu analysis does not cover")]


@claim(("mu", "dsa_mu"), "||T_zw||_inf 1.19 (mu) > 0.74 (DSA-mu)", "Table III", "1.19 / 0.74")
def hinf_norm_ordering(r: Comparison) -> Measured:
    """Ordering: DSA-mu's ||T_zw||_inf [-] below mu's, each on its own design model."""
    rob = r["robustness"]
    return (f"{rob['mu']['hinf_norm_Tzw']:.3f} / {rob['dsa_mu']['hinf_norm_Tzw']:.3f}",
            fmt.holds(rob["dsa_mu"]["hinf_norm_Tzw"] < rob["mu"]["hinf_norm_Tzw"]),
            "each on its own design model")


@claim(("mu", "dsa_mu"), "robust stability: yes for mu, mu-CBF, DSA-mu", "Table III, IV", "yes")
def robust_stability(r: Comparison) -> Measured:
    """Bound: the RS mu peak [-] < 1 for mu and DSA-mu (common model; own model beside)."""
    rob = r["robustness"]
    return (f"RS mu peak mu {rob['mu']['common_rs_mu_peak']:.3f}, DSA-mu "
            f"{rob['dsa_mu']['common_rs_mu_peak']:.3f} (own model "
            f"{rob['dsa_mu']['rs_mu_peak']:.3f})",
            fmt.holds(bool(rob["mu"]["robust_stability"] and rob["dsa_mu"]["robust_stability"])),
            "mu < 1 over Delta_p; mu-CBF: linear part only")
