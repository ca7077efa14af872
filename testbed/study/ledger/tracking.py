"""Claims on tracking: Table IV (single seeded runs).

Numbers come from ``r["single"]``: RMSE and max error [m], settling time [s], degradation [%]
(signed, against the uncertainty-free run: an RMSE increase is positive, as in
``r["definitions"]["degradation_pct"]``). A missing number (a failed run, a None metric) is
named, never zero. The smoothness claims (Fig. 9) are in :mod:`~.smoothness`, the claims at
matched safety in :mod:`~.matched`.
"""

from __future__ import annotations

from collections.abc import Callable

import testbed.study.ledger.inputs as inputs
from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Measured, all_of, claim
from testbed.study.paper import DEGRADATION_RESOLUTION

#: The Table IV controllers, in the paper's RMSE order (largest first).
RMSE_ORDER = ("ctc", "mpc", "hinf", "mu", "mu_cbf", "dsa_mu")


def _settling(r: Comparison) -> dict[str, float]:
    """Settling times [s] of the controllers that settled (None: not settled, left out)."""
    return {n: v for n in r["controllers"]
            if (v := inputs.single_row(r, n)["settling_time_s"]) is not None}


def _band(r: Comparison) -> tuple[str, str]:
    """The settling rule of this scenario: ``("the 3.0 mm band", "the window 2-2.5 s")``."""
    sc = r["scenario"]
    w0, w1 = sc["settle_window_s"]
    return f"the {1e3 * sc['settle_band_m']:.1f} mm band", f"the window {w0:g}-{w1:g} s"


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
        A tie of settling times is "not comparable"; DSA-mu not settled "does not hold".

    """
    write: Callable[[float], str] = fmt.mm if unit == "m" else (lambda v: f"{v:.3g} s")
    if key == "settling_time_s":
        vals = _settling(r)
        if "dsa_mu" not in vals:
            band, window = _band(r)
            return ("DSA-mu: not settled", fmt.DOES_NOT_HOLD,
                    f"DSA-mu's error is outside {band} at the end of {window}")
    else:
        vals = {n: inputs.single(r, n, key) for n in r["controllers"]}
    ours = vals["dsa_mu"]
    best = min(vals, key=vals.__getitem__)
    tie = [n for n, v in vals.items() if v == ours]
    if key == "settling_time_s" and len(tie) > 1 and vals[best] == ours:
        others = ", ".join(t for t in tie if t != "dsa_mu")
        band, window = _band(r)
        how = (f"never left {band} in {window}" if ours == 0 else
               f"entered {band} for good at the same time in {window}")
        return (f"DSA-mu {write(ours)}, tied with {others}", fmt.NOT_COMPARABLE,
                f"a tie: these runs {how}")
    safe = {n: v for n, v in vals.items() if inputs.single(r, n, "min_h_m") >= 0}
    best_safe = min(safe, key=safe.__getitem__) if safe else None
    among = f"; among safe runs (min h >= 0): {best_safe} {write(safe[best_safe])}" if (
        best_safe) else ""
    return (f"DSA-mu {write(ours)}; lowest: {best} {write(vals[best])}{among}",
            fmt.holds(best == "dsa_mu"), f"value {write(ours)} vs paper {write(paper_value)}: "
            f"{fmt.value_holds(ours, paper_value)}")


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


def _degradation(r: Comparison) -> dict[str, float]:
    """Signed degradation [%] of every controller (an RMSE increase is positive); never None."""
    return {n: inputs.single(r, n, "degradation_pct") for n in r["controllers"]}


@claim(("dsa_mu",), "DSA-mu has the lowest performance degradation (8.9 %)", "Table IV", "8.9 %")
def lowest_degradation(r: Comparison) -> Measured:
    """Ordering: DSA-mu's signed degradation [%] lowest; closer than the resolution: a tie."""
    vals = _degradation(r)
    best = min(vals, key=vals.__getitem__)
    d = vals["dsa_mu"]
    value = f"value {fmt.pct(d)} vs paper +8.9 %: {fmt.value_holds(d, 8.9)}"
    tied = sorted(n for n, v in vals.items() if v - vals[best] < DEGRADATION_RESOLUTION)
    if len(tied) > 1 and "dsa_mu" in tied:
        lo, hi = min(vals[n] for n in tied), max(vals[n] for n in tied)
        return (f"DSA-mu {fmt.pct(d)}; within {DEGRADATION_RESOLUTION:g} point of the lowest: "
                f"{', '.join(tied)}", fmt.NOT_COMPARABLE,
                f"a tie: {len(tied)} degradations between {fmt.pct(lo)} and {fmt.pct(hi)}; "
                + value)
    return (f"DSA-mu {fmt.pct(d)}; lowest: {best} {fmt.pct(vals[best])}",
            fmt.holds(best == "dsa_mu"), value)


@claim(("ctc",), "CTC has the largest tracking error and degradation", "Table IV, Sec. V",
       "0.062 m, 52.3 %")
def ctc_worst(r: Comparison) -> Measured:
    """Ordering: CTC has the largest RMSE [m] and the largest signed degradation [%]."""
    rm = {n: inputs.single(r, n, "rmse_m") for n in r["controllers"]}
    dg = _degradation(r)
    top_rm, top_dg = max(rm, key=rm.__getitem__), max(dg, key=dg.__getitem__)
    verdict, reason = all_of([(f"largest RMSE {top_rm}", fmt.holds(top_rm == "ctc")),
                              (f"largest degradation {top_dg}", fmt.holds(top_dg == "ctc"))])
    return (f"CTC RMSE {fmt.mm(rm['ctc'])} (largest: {top_rm} {fmt.mm(rm[top_rm])}), "
            f"degradation {fmt.pct(dg['ctc'])} (largest: {top_dg} {fmt.pct(dg[top_dg])})",
            verdict, reason)


@claim(RMSE_ORDER, "RMSE ordering CTC > MPC > H-inf > mu > mu-CBF > DSA-mu", "Table IV",
       "0.062 > 0.043 > 0.034 > 0.021 > 0.0123 > 0.0080")
def rmse_ordering(r: Comparison) -> Measured:
    """Ordering: the single-run RMSEs [m] fall in the paper's order."""
    rm = {n: inputs.single(r, n, "rmse_m") for n in RMSE_ORDER}
    return (" > ".join(sorted(RMSE_ORDER, key=lambda n: -rm[n])),
            fmt.holds(all(rm[a] > rm[b] for a, b in zip(RMSE_ORDER, RMSE_ORDER[1:],
                                                          strict=False))), "")


@claim(("mu", "mu_cbf"), "the CBF filter improves mu's tracking (0.021 -> 0.0123 m)",
       "Table IV, Sec. V", "0.021 -> 0.0123 m")
def cbf_improves_mu(r: Comparison) -> Measured:
    """Ordering: mu-CBF's RMSE [m] below mu's (min h [m] of both in the reason)."""
    rm = {n: inputs.single(r, n, "rmse_m") for n in ("mu", "mu_cbf")}
    h = {n: inputs.single(r, n, "min_h_m") for n in ("mu", "mu_cbf")}
    return (f"{fmt.mm(rm['mu'])} -> {fmt.mm(rm['mu_cbf'])}",
            fmt.holds(rm["mu_cbf"] < rm["mu"]),
            f"min h: mu {fmt.cm(h['mu'])}, mu-CBF {fmt.cm(h['mu_cbf'])}")
