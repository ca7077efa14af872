"""Claims on tracking and commands: Table IV (single seeded runs) and Fig. 9 (smoothness).

Numbers come from ``r["single"]``: RMSE and max error [m], settling time [s], degradation [%]
(against the uncertainty-free run), total variation of the command TV(u) and its largest step
[rad/s].
"""

from __future__ import annotations

from collections.abc import Callable

from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Measured, claim
from testbed.study.paper import DEGRADATION_RESOLUTION

#: The Table IV controllers, in the paper's RMSE order (largest first).
RMSE_ORDER = ("ctc", "mpc", "hinf", "mu", "mu_cbf", "dsa_mu")


def _lowest(r: Comparison, key: str, paper_value: float, unit: str) -> Measured:
    """Ordering: DSA-mu has the lowest ``key`` of all controllers (value beside the paper's).

    Parameters
    ----------
    r : Comparison
        The comparison dict.
    key : str
        A single-run metric (``rmse_m``, ``max_error_m`` [m], ``settling_time_s`` [s]).
    paper_value : float
        The paper's number for DSA-mu, in the unit of ``key``.
    unit : str
        ``"m"`` (written in mm) or ``"s"``.

    Returns
    -------
    Measured
        A tie of settling times is "not comparable"; no DSA-mu value "does not hold".

    """
    s = r["single"]
    vals = {n: s[n][key] for n in r["controllers"] if s[n].get(key) is not None}
    best = min(vals, key=vals.__getitem__)
    ours = s["dsa_mu"][key]
    if ours is None:
        return ("DSA-mu: not settled within the window" if key == "settling_time_s"
                else "DSA-mu: no measurement", fmt.DOES_NOT_HOLD,
                "no value to compare (the run did not settle or failed)")
    write: Callable[[float], str] = fmt.mm if unit == "m" else (lambda v: f"{v:.3g} s")
    tie = [n for n, v in vals.items() if v == ours]
    if key == "settling_time_s" and len(tie) > 1:
        others = ", ".join(t for t in tie if t != "dsa_mu")
        return (f"DSA-mu {write(ours)}, tied with {others}",
                fmt.NOT_COMPARABLE, "the disturbance never drives these controllers "
                "out of the 3 mm band after 5 s; the paper gives no band")
    safe = {n: v for n, v in vals.items() if s[n]["min_h_m"] >= 0}
    best_safe = min(safe, key=safe.__getitem__) if safe else None
    among = f"; among safe runs (min h >= 0): {best_safe} {write(safe[best_safe])}" if (
        best_safe) else ""
    return (f"DSA-mu {write(ours)}; lowest: {best} {write(vals[best])}{among}",
            fmt.holds(best == "dsa_mu"), f"value {fmt.value_holds(ours, paper_value)} "
            f"(paper {paper_value})")


@claim(("dsa_mu",), "DSA-mu has the lowest RMSE of all controllers", "Table IV", "0.008")
def lowest_rmse(r: Comparison) -> Measured:
    """Table IV: the lowest single-run RMSE [m] (see :func:`_lowest`)."""
    return _lowest(r, "rmse_m", 0.0080, "m")


@claim(("dsa_mu",), "DSA-mu has the smallest max error of all controllers", "Table IV", "0.018")
def smallest_max_error(r: Comparison) -> Measured:
    """Table IV: the smallest single-run max error [m] (see :func:`_lowest`)."""
    return _lowest(r, "max_error_m", 0.018, "m")


@claim(("dsa_mu",), "DSA-mu has the shortest settling time of all controllers", "Table IV",
       "0.61")
def shortest_settling(r: Comparison) -> Measured:
    """Table IV: the shortest settling time [s] (see :func:`_lowest`)."""
    return _lowest(r, "settling_time_s", 0.61, "s")


@claim(("dsa_mu",), "DSA-mu has the lowest performance degradation (8.9 %)", "Table IV", "8.9 %")
def lowest_degradation(r: Comparison) -> Measured:
    """Ordering: DSA-mu's |degradation| [%] smallest; within ``DEGRADATION_RESOLUTION``: a tie."""
    s = r["single"]
    vals = {n: abs(s[n]["degradation_pct"]) for n in r["controllers"]
            if s[n].get("degradation_pct") is not None}
    best = min(vals, key=vals.__getitem__)
    d = s["dsa_mu"]["degradation_pct"]
    tied = sorted(n for n, v in vals.items() if v - vals[best] < DEGRADATION_RESOLUTION)
    if len(tied) > 1 and "dsa_mu" in tied:
        return (f"DSA-mu {d:.2f} %; within {DEGRADATION_RESOLUTION:g} point of the smallest: "
                f"{', '.join(tied)}", fmt.NOT_COMPARABLE, "a tie: the +-20 % masses barely "
                f"change any RMSE here (stiff velocity servo); value {fmt.value_holds(d, 8.9)}")
    return (f"DSA-mu {d:.2f} %; smallest |degradation|: {best} {vals[best]:.2f} %",
            fmt.holds(best == "dsa_mu"), f"value {fmt.value_holds(d, 8.9)}")


@claim(("ctc",), "CTC has the largest tracking error and degradation", "Table IV, Sec. V",
       "0.062 m, 52.3 %")
def ctc_worst(r: Comparison) -> Measured:
    """Ordering: CTC has the largest RMSE [m] and the largest degradation [%] (None as 0)."""
    s = r["single"]
    rm = {n: s[n]["rmse_m"] for n in r["controllers"]}
    dg = {n: s[n]["degradation_pct"] or 0.0 for n in r["controllers"]}
    return (f"CTC RMSE {fmt.mm(rm['ctc'])} (largest: {max(rm, key=rm.__getitem__)}), "
            f"degradation {dg['ctc']:.0f} % (largest: {max(dg, key=dg.__getitem__)})",
            fmt.holds(max(rm, key=rm.__getitem__) == "ctc"
                      and max(dg, key=dg.__getitem__) == "ctc"), "")


@claim(RMSE_ORDER, "RMSE ordering CTC > MPC > H-inf > mu > mu-CBF > DSA-mu", "Table IV",
       "0.062 > 0.043 > 0.034 > 0.021 > 0.0123 > 0.0080")
def rmse_ordering(r: Comparison) -> Measured:
    """Ordering: the single-run RMSEs [m] fall in the paper's order."""
    s = r["single"]
    return (" > ".join(sorted(RMSE_ORDER, key=lambda n: -s[n]["rmse_m"])),
            fmt.holds(all(s[a]["rmse_m"] > s[b]["rmse_m"]
                          for a, b in zip(RMSE_ORDER, RMSE_ORDER[1:], strict=False))), "")


@claim(("mu", "mu_cbf"), "the CBF filter improves mu's tracking (0.021 -> 0.0123 m)",
       "Table IV, Sec. V", "0.021 -> 0.0123 m")
def cbf_improves_mu(r: Comparison) -> Measured:
    """Ordering: mu-CBF's RMSE [m] below mu's."""
    s = r["single"]
    return (f"{fmt.mm(s['mu']['rmse_m'])} -> {fmt.mm(s['mu_cbf']['rmse_m'])}",
            fmt.holds(s["mu_cbf"]["rmse_m"] < s["mu"]["rmse_m"]),
            "the detour is a tracking error; unfiltered mu tracks through the ring")


@claim(("dsa_mu", "mu_cbf"), "DSA-mu commands are smoother than mu-CBF's (no chattering)",
       "Sec. V, Fig. 9", "qualitative")
def smoother_than_cbf(r: Comparison) -> Measured:
    """Ordering: DSA-mu's TV(u) and largest command step [rad/s] both below mu-CBF's."""
    a, b = r["single"]["dsa_mu"], r["single"]["mu_cbf"]
    return (f"TV(u) {a['tv_u']:.2f} vs {b['tv_u']:.2f} rad/s; max step {a['du_max']:.3f} vs "
            f"{b['du_max']:.3f} rad/s",
            fmt.holds(a["tv_u"] < b["tv_u"] and a["du_max"] < b["du_max"]), "")


@claim(("mu", "mu_cbf"), "the cascaded CBF-QP filter adds steep corrections / chatter",
       "Sec. V, Fig. 9", "qualitative")
def cbf_chatter(r: Comparison) -> Measured:
    """Bound: the filter raises TV(u) [rad/s] by > 10 % or the largest step 2x over mu's."""
    a, b = r["single"]["mu"], r["single"]["mu_cbf"]
    return (f"TV(u) mu {a['tv_u']:.2f} -> mu-CBF {b['tv_u']:.2f} rad/s; max step "
            f"{a['du_max']:.3f} -> {b['du_max']:.3f} rad/s",
            fmt.holds(b["tv_u"] > 1.1 * a["tv_u"] or b["du_max"] > 2 * a["du_max"]),
            "holds if the filter raises TV(u) by > 10 % or the largest step 2x")
