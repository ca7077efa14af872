"""The regime map: Table IV's degradation and robust-stability claims judged in each regime.

Each claim is judged with the ledger's rules (:func:`~testbed.study.ledger.judge.judge`) on one
regime's numbers: the degradations of a sweep over regimes
(:func:`testbed.study.regimes.sweep.run_sweep` rows, obstacle-free twins) and the robust-stability
mu peaks of the regime's stored designs (:func:`testbed.study.regimes.regime_map.rs_peaks`). Only a
regime's own designs count: a design run outside its regime (``foreign``) is left out, so a claim
that needs it is "not comparable" there. Every entry names its regime. :func:`regime_map` returns
the entries, :func:`render_regime_map` the Markdown map (per claim, per regime: holds / does not
hold / not comparable).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from testbed.study import fmt
from testbed.study.ledger.judge import Claims, Comparison, Entry, Measured, MissingInput, claim
from testbed.study.paper import DEGRADATION_RESOLUTION, PAPER_TABLE_IV, VALUE_TOLERANCE

#: Table IV's order of degradation (largest first).
DEGRADATION_ORDER: tuple[str, ...] = ("ctc", "mpc", "hinf", "mu", "mu_cbf", "dsa_mu")
#: The designs whose robust stability Table IV states and whose mu the testbed can recompute.
RS_DESIGNS: tuple[str, ...] = ("mu", "dsa_mu")
#: A level's own member of a Table IV family: at the torque level the MPC is ``mpc_torque``.
FAMILY: dict[str, str] = {"mpc_torque": "mpc"}


def regime_inputs(sweep: Mapping[str, Any], regime: str,
                  rs: Mapping[str, float] | None = None) -> dict[str, Any]:
    """One regime's numbers: ``controllers`` (its own designs), ``mean``, ``worst``, ``rs``.

    Parameters
    ----------
    sweep : Mapping
        A :func:`~testbed.study.regimes.sweep.run_sweep` result (its ``rows``).
    regime : str
        The regime (rows with ``point_regime == regime`` and ``foreign`` false count; a
        level's own family member counts as the family, :data:`FAMILY`).
    rs : Mapping, optional
        {design: robust-stability mu peak [-]} of the regime's stored designs.

    """
    rows = [r for r in sweep["rows"] if r["point_regime"] == regime and not r["foreign"]
            and r["diverged"] == 0]
    names = [FAMILY.get(r["controller"], r["controller"]) for r in rows]
    return {"regime": regime, "controllers": names,
            "mean": {n: r["mean_pct"] for n, r in zip(names, rows, strict=True)},
            "worst": {n: r["worst_corner_pct"] for n, r in zip(names, rows, strict=True)},
            "rs": dict(rs or {})}


def _vals(r: Comparison, key: str = "worst") -> dict[str, float]:
    """{controller: degradation [%]}: the worst corner (the judged number) or the ``mean``.

    The mean of a signed degradation over the symmetric +-20 % box is close to zero wherever
    the RMSE is close to linear in the masses (every measured regime: |mean| < 1 %), so the
    claims are judged on the worst corner, Table IV's numbers being large and positive.
    """
    vals = dict(r[key])
    if len(vals) < 2:
        raise MissingInput(f"only {list(vals) or 'no controller'} measured in regime "
                           f"{r['regime']}: nothing to order")
    return vals


@claim(("dsa_mu",), "DSA-mu degrades least under +-20 % masses/inertias", "Table IV", "8.9 %")
def least_degradation(r: Comparison) -> Measured:
    """Ordering: DSA-mu's worst-corner degradation [%] the lowest (closer than 1 point: a tie)."""
    vals = _vals(r)
    best = min(vals, key=vals.__getitem__)
    tied = sorted(n for n, v in vals.items() if v - vals[best] < DEGRADATION_RESOLUTION)
    ours = f"DSA-mu {fmt.pct(vals['dsa_mu'])}; lowest {best} {fmt.pct(vals[best])} (worst corner)"
    if len(tied) > 1 and "dsa_mu" in tied:
        return ours, fmt.NOT_COMPARABLE, f"a tie within {DEGRADATION_RESOLUTION:g} point: " + (
            ", ".join(tied))
    return ours, fmt.holds(best == "dsa_mu"), ""


@claim(("ctc",), "CTC degrades most", "Table IV", "52.3 %")
def ctc_degrades_most(r: Comparison) -> Measured:
    """Ordering: CTC's worst-corner degradation [%] the largest."""
    vals = _vals(r)
    top = max(vals, key=vals.__getitem__)
    return (f"CTC {fmt.pct(vals['ctc'])}; largest {top} {fmt.pct(vals[top])}",
            fmt.holds(top == "ctc"), "")


@claim(DEGRADATION_ORDER, "degradation ordering CTC > MPC > H-inf > mu > mu-CBF > DSA-mu",
       "Table IV", "52.3 > 38.6 > 31.4 > 24.8 > 18.9 > 8.9 %")
def degradation_ordering(r: Comparison) -> Measured:
    """Ordering: the worst-corner degradations [%] fall in Table IV's order.

    A neighbour pair reversed by a point or more: does not hold; else a pair closer than a
    point: not comparable (a tie); else holds.
    """
    vals = _vals(r)
    gaps = [vals[a] - vals[b] for a, b in zip(DEGRADATION_ORDER, DEGRADATION_ORDER[1:],
                                              strict=False)]
    ours = " > ".join(sorted(DEGRADATION_ORDER, key=lambda n: -vals[n]))
    if min(gaps) <= -DEGRADATION_RESOLUTION:
        return ours, fmt.DOES_NOT_HOLD, ""
    if min(abs(g) for g in gaps) < DEGRADATION_RESOLUTION:
        return ours, fmt.NOT_COMPARABLE, (f"a tie: neighbours within "
                                          f"{DEGRADATION_RESOLUTION:g} point")
    return ours, fmt.HOLDS, ""


def _value_claim(name: str) -> Claims:
    paper = PAPER_TABLE_IV[name][3]

    @claim((name,), f"{name} degrades by {paper:g} % (worst +-20 % corner)", "Table IV",
           f"{paper:g} %")
    def measure(r: Comparison) -> Measured:
        ours = dict(r["worst"])[name]
        verdict, reason = fmt.value_within(ours, paper, "%", VALUE_TOLERANCE)
        return (f"worst corner {fmt.pct(ours)}, mean {fmt.pct(dict(r['mean'])[name])}",
                verdict, reason)

    return measure


@claim(RS_DESIGNS, "robust stability of mu and DSA-mu under the mass/inertia uncertainty",
       "Table IV", "Yes")
def robust_stability(r: Comparison) -> Measured:
    """Bound: the Delta_p mu peak [-] of each design's stored certificate < 1."""
    missing = [n for n in RS_DESIGNS if n not in r["rs"]]
    if missing:
        raise MissingInput(f"no stored certificate of {', '.join(missing)} in regime "
                           f"{r['regime']}")
    peaks = {n: float(r["rs"][n]) for n in RS_DESIGNS}
    return (", ".join(f"{n} {v:.3f}" for n, v in peaks.items()),
            fmt.holds(all(v < 1 for v in peaks.values())), "Delta_p block of N = F_l(P, K)")


#: The claims of the map, in its order.
REGIME_CLAIMS: tuple[Claims, ...] = (
    least_degradation, ctc_degrades_most, degradation_ordering,
    *(_value_claim(n) for n in DEGRADATION_ORDER), robust_stability)


def regime_map(sweep: Mapping[str, Any], regimes: Sequence[str],
               rs: Mapping[str, Mapping[str, float]] | None = None) -> list[Entry]:
    """Every claim of :data:`REGIME_CLAIMS` in every regime; each entry has its ``regime``."""
    out: list[Entry] = []
    for regime in regimes:
        r = regime_inputs(sweep, regime, (rs or {}).get(regime))
        for claims in REGIME_CLAIMS:
            out += [{**e, "regime": regime} for e in claims(r)]
    return out


def render_regime_map(entries: Sequence[Entry]) -> str:
    """The map as Markdown: one row per claim, one column per regime (verdict and ours)."""
    regimes = list(dict.fromkeys(e["regime"] for e in entries))
    claims = list(dict.fromkeys(e["claim"] for e in entries))
    cell = {(e["claim"], e["regime"]): e for e in entries}
    lines = ["| claim | the paper | " + " | ".join(regimes) + " |",
             "|---|---|" + "---|" * len(regimes)]
    for c in claims:
        first = next(e for e in entries if e["claim"] == c)
        cells = [_cell(cell[(c, g)]) if (c, g) in cell else fmt.MISSING for g in regimes]
        lines.append(f"| {c} | {first['paper']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell(e: Entry) -> str:
    """``**verdict**: ours`` (and the reason when not comparable)."""
    text = "" if e["ours"] in ("", fmt.MISSING) else e["ours"]
    if e["verdict"] == fmt.NOT_COMPARABLE and e["reason"]:
        text = f"{text}; {e['reason']}" if text else e["reason"]
    return f"**{e['verdict']}**: {text}"
