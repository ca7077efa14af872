"""Claims on safety and robustness: the abstract's safety margin, Tables II and III, Fig. 8.

Safety numbers are single seeded runs (``r["single"]``, min h [m]) unless the claim is about the
Monte Carlo (``r["table_v"]``); robustness numbers come from the stored designs' mu analysis
(``r["robustness"]``, mu and ||T_zw||_inf [-]). A design without a mu analysis of its own
(robust stability None, e.g. mu-CBF, whose CBF-QP filter mu does not cover) makes its part of a
claim "not comparable"; it never borrows another design's numbers. A claim that gives the
paper's numbers is judged on them (within ``VALUE_TOLERANCE``) and on its ordering, part by
part (:func:`~testbed.study.ledger.judge.all_of`).
"""

from __future__ import annotations

import functools

import testbed.study.ledger.inputs as inputs
from testbed.study import fmt
from testbed.study.ledger.judge import (
    Comparison,
    Entry,
    Measured,
    Part,
    all_of,
    claim,
    judge,
)
from testbed.study.paper import PAPER_TABLE_II, PAPER_TABLE_III

#: The designs of Tables II and III, with the names the claims use.
TABLE_II_LABELS = (("mu", "classical mu"), ("mu_cbf", "cascaded mu-CBF"), ("dsa_mu", "DSA-mu"))


@claim(("dsa_mu",), "DSA-mu keeps a positive safety margin under +-20 % uncertainty",
       "abstract, Fig. 7", "h > 0 throughout")
def positive_margin(r: Comparison) -> Measured:
    """Bound: no DSA-mu Monte Carlo run has min h [m] < 0, and none failed (their h unknown)."""
    m = inputs.mc(r, "dsa_mu")
    done, failed = inputs.completed(r, "dsa_mu")
    min_h = inputs.mc_value(r, "dsa_mu", "min_h_min_m")
    ours = (f"min h {fmt.cm(min_h)}; violations {m['safety_violations']} of {done} runs, "
            f"{failed} failed")
    if failed:
        return ours, fmt.DOES_NOT_HOLD, (f"{failed} of {m['runs']} runs failed or diverged; "
                                         "their h is not measured")
    return ours, fmt.holds(min_h >= 0), ""


def _intrusion(r: Comparison) -> str:
    """Where this scenario puts the obstacle: how deep the reference enters the safety ring."""
    ob = r["scenario"]["obstacle"]
    if ob["position"] is not None:
        return f"obstacle placed at {ob['position']} m"
    return f"reference {100 * ob['intrusion_m']:.1f} cm inside the safety ring"


def _table_ii_row(r: Comparison, name: str, h: float, violated: bool) -> Measured:
    """Sign and value: min h [m] of one single run against Table II's."""
    m = inputs.single_row(r, name)
    ours_h = inputs.single(r, name, "min_h_m")
    ours_violated = ours_h < 0
    verdict, reason = all_of([
        (f"sign (violated: ours {'yes' if ours_violated else 'no'}, paper "
         f"{'yes' if violated else 'no'})", fmt.holds(ours_violated == violated)),
        (f"value {fmt.cm(ours_h)} vs {fmt.cm(h)}", fmt.value_holds(ours_h, h))])
    return (f"min h {fmt.cm(ours_h)}, violation {'yes' if ours_violated else 'no'}, collision "
            f"{'yes' if m['collision'] else 'no'}", verdict, f"{reason}; {_intrusion(r)}")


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
    h = {n: inputs.single(r, n, "min_h_m") for n in ("mu", "mu_cbf", "dsa_mu")}
    return (" / ".join("violated" if v < 0 else "satisfied" for v in h.values()),
            fmt.holds(h["mu"] < 0 <= min(h["mu_cbf"], h["dsa_mu"])),
            f"single run, seed {r['seed']}")


@claim(("mu", "mu_cbf", "dsa_mu"), "min h ordering DSA-mu > mu-CBF > mu", "Table II, Sec. V",
       "0.0152 > 0.0060 > -0.0018")
def min_h_ordering(r: Comparison) -> Measured:
    """Ordering: min h [m] of DSA-mu > mu-CBF > mu (single runs)."""
    h = {n: inputs.single(r, n, "min_h_m") for n in ("dsa_mu", "mu_cbf", "mu")}
    return (" / ".join(fmt.cm(v) for v in h.values()),
            fmt.holds(h["dsa_mu"] > h["mu_cbf"] > h["mu"]), "")


def _values(r: Comparison, key: str, paper: dict[str, float]) -> tuple[dict[str, float],
                                                                       list[Part]]:
    """``key`` of each analysed design and one value part per design of ``paper``.

    Parameters
    ----------
    r : Comparison
        The comparison dict.
    key : str
        A number of the design's own analysis (``mu_upper_peak``, ``hinf_norm_Tzw``).
    paper : dict
        Design -> the paper's number.

    Returns
    -------
    (dict, list of Part)
        The analysed designs' numbers, and per design "value ours vs paper" (within
        ``VALUE_TOLERANCE``) or "not analysed" (not comparable).

    """
    ours, parts = {}, []
    for name, p in paper.items():
        if inputs.analysed(r, name) is None:
            parts.append((inputs.not_analysed(r, name), fmt.NOT_COMPARABLE))
            continue
        ours[name] = inputs.analysis(r, name, key)
        parts.append((f"{name} {ours[name]:.3f} vs {p}", fmt.value_holds(ours[name], p)))
    return ours, parts


def _ordering(ours: dict[str, float]) -> Part:
    """Ordering part: the designs' numbers fall in the order given (largest first)."""
    names = list(ours)
    label = f"ordering {' > '.join(names)}"
    if len(names) < 2:
        return label, fmt.NOT_COMPARABLE
    return label, fmt.holds(all(ours[a] > ours[b] for a, b in zip(names, names[1:],
                                                                   strict=False)))


def _common(r: Comparison) -> str:
    """The mu peaks of mu and DSA-mu on the common (classical-mu) model, for the ``ours``."""
    return (f"common model {inputs.analysis(r, 'mu', 'common_mu_peak'):.3f} -> "
            f"{inputs.analysis(r, 'dsa_mu', 'common_mu_peak'):.3f}")


@claim(("mu", "dsa_mu"), "peak mu drops 0.91 -> 0.67 (26 %) with DSA-mu", "Sec. V, Fig. 8",
       "0.91 -> 0.67 (26 %)")
def mu_peak_drop(r: Comparison) -> Measured:
    """Values (0.91, 0.67, the 26 % drop) and ordering of the mu upper peaks [-], own models."""
    ours, parts = _values(r, "mu_upper_peak", {"mu": 0.91, "dsa_mu": 0.67})
    mu, dsa = inputs.analysis(r, "mu", "mu_upper_peak"), inputs.analysis(r, "dsa_mu",
                                                                          "mu_upper_peak")
    drop = 100.0 * (mu - dsa) / mu
    verdict, reason = all_of([*parts, (f"drop {drop:.1f} % vs 26 %", fmt.value_holds(drop, 26.0)),
                              _ordering(ours)])
    return (f"mu {mu:.3f} -> DSA-mu {dsa:.3f}, drop {drop:.1f} % (own models; {_common(r)})",
            verdict, reason)


@claim(("mu", "dsa_mu"), "Table III mu peaks 0.82 (mu) / 0.74 (mu-CBF) / 0.63 (DSA-mu)",
       "Table III", "0.82 / 0.74 / 0.63")
def table_iii_mu_peaks(r: Comparison) -> Measured:
    """Values and ordering of the mu upper peaks [-] (own models); mu-CBF's if analysed."""
    paper = {n: PAPER_TABLE_III[n][1] for n in ("mu", "mu_cbf", "dsa_mu")}
    ours, parts = _values(r, "mu_upper_peak", paper)
    verdict, reason = all_of([*parts, _ordering(ours)])
    return (" / ".join(f"{n} {v:.3f}" for n, v in ours.items()) + f" (own models; {_common(r)})",
            verdict, reason)


@claim(("mu_cbf",), "Table III: mu-CBF has its own mu (0.74) and ||T_zw|| (0.96)", "Table III",
       "0.74, 0.96")
def mu_cbf_own_analysis(r: Comparison) -> Measured:
    """Values: mu-CBF's own mu peak and ||T_zw||_inf [-]; not comparable when not analysed."""
    if inputs.analysed(r, "mu_cbf") is None:
        return "not analysed", fmt.NOT_COMPARABLE, inputs.not_analysed(r, "mu_cbf")
    hinf_p, mu_p, _ = PAPER_TABLE_III["mu_cbf"]
    mu = inputs.analysis(r, "mu_cbf", "mu_upper_peak")
    hinf = inputs.analysis(r, "mu_cbf", "hinf_norm_Tzw")
    verdict, reason = all_of([(f"mu {mu:.3f} vs {mu_p}", fmt.value_holds(mu, mu_p)),
                              (f"||T_zw|| {hinf:.3f} vs {hinf_p}",
                               fmt.value_holds(hinf, hinf_p))])
    return f"mu {mu:.3f}, ||T_zw|| {hinf:.3f}", verdict, reason


@claim(("mu", "dsa_mu"), "||T_zw||_inf 1.19 (mu) > 0.74 (DSA-mu)", "Table III", "1.19 / 0.74")
def hinf_norm_ordering(r: Comparison) -> Measured:
    """Values (1.19, 0.74) and ordering of ||T_zw||_inf [-], each on its own design model."""
    ours, parts = _values(r, "hinf_norm_Tzw", {n: PAPER_TABLE_III[n][0] for n in ("mu", "dsa_mu")})
    verdict, reason = all_of([*parts, _ordering(ours)])
    return " / ".join(f"{v:.3f}" for v in ours.values()), verdict, reason


#: What the robust-stability line's numbers certify (the time-varying bounds: robustness.md).
RS_CERTIFICATE = "RS mu peak (common model; LTI mu: frozen blocks only)"


@claim(("mu", "mu_cbf", "dsa_mu"), "robust stability: yes for mu, mu-CBF, DSA-mu",
       "Table III, IV", "yes")
def robust_stability(r: Comparison) -> Measured:
    """Bound: the RS mu peak [-] < 1 (common model) for each design; unanalysed: not comparable."""
    parts, ours = [], []
    for name in ("mu", "mu_cbf", "dsa_mu"):
        row = inputs.analysed(r, name)
        if row is None:
            parts.append((inputs.not_analysed(r, name), fmt.NOT_COMPARABLE))
            ours.append(f"{name} not analysed")
            continue
        peak = inputs.analysis(r, name, "common_rs_mu_peak")
        parts.append((f"{name} RS mu {peak:.3f} < 1", fmt.holds(bool(row["robust_stability"]))))
        ours.append(f"{name} {peak:.3f}")
    verdict, reason = all_of(parts)
    return (f"{RS_CERTIFICATE}: " + ", ".join(ours), verdict, reason)
