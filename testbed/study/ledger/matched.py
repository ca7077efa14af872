"""Claims judged at matched safety: every design at its knob of P(violation) <= p*.

Numbers come from ``r["matched"]``, the data of the decisive study
(:func:`testbed.study.frontier.matched.study.matched_study`, ``python -m testbed matched`` and the
``matched`` stage of ``reproduce``): each safety-aware controller at the smallest value of its
one safety knob whose violation probability (min h < 0 at the true obstacle, or a failed run)
is at most p*, by importance sampling with its interval, and its tracking on the same
full-length seeds as every other design; beside them the belief-aware ideal at its exact
margin for p*. A design with no such knob value in the searched range is named, never dropped.

The paper compares DSA-mu with cascades and MPC whose safety differs; here each claim is
judged for both realizations of DSA-mu against both cascades, and every line says which:

- ``dsa_mu``: the paper's DSA-mu as we read it (an ablation of the family);
- ``dsa_mu_task``: the strongest DSA-mu (task-space W_p);
- ``mu_cbf``: the paper's cascade; ``mu_cbf_aw``: the strongest cascade (anti-windup).

Success is a tracking run completed with min h >= 0. The earlier rule "and RMSE within 1.5x
the ideal's on the same seed" is dropped: at matched P nearly every run of every design
meets it, so it does not separate designs; the RMSE ratio to the ideal does, and the decisive
table states it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

import testbed.study.ledger.ordering as ordering
from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Entry, Measured, MissingInput, all_of, judge

#: The two realizations of DSA-mu and of the cascade, with what each row is.
DSA_ROWS = {"dsa_mu": "the paper's DSA-mu (our reading)",
            "dsa_mu_task": "the strongest DSA-mu"}
CASCADES = {"mu_cbf": "the paper's cascade", "mu_cbf_aw": "the strongest cascade"}
#: The safety-aware baselines of the paper's families (cascades and MPC, both readings).
BASELINES = ("mu_cbf", "mu_cbf_aw", "mpc", "mpc_task")
SOURCE = "at matched safety"


def _data(r: Comparison) -> Mapping[str, Any]:
    data = r.get("matched")
    if data is None:
        raise MissingInput("no matched-safety study in this comparison (`matched`)")
    return data


def _rows(r: Comparison) -> dict[str, Mapping[str, Any]]:
    return {row["controller"]: row for row in _data(r)["rows"] if row["controller"] != "ideal"}


def _point(r: Comparison, name: str) -> Mapping[str, Any]:
    """``name``'s tracking at its matched knob; a design never matched is named."""
    row = _rows(r).get(name)
    if row is None:
        raise MissingInput(f"{name} not in the matched-safety study")
    if row["margin_m"] is None or row["tracking"] is None or row["tracking"]["rmse_m"] is None:
        s = _data(r)["settings"]
        raise MissingInput(f"{name}: no knob value up to {fmt.mm(s['upper_m'])} reached "
                           f"P(violation) <= {s['p_star']:g}")
    return row["tracking"]


def _rmse(r: Comparison, name: str) -> float:
    return float(_point(r, name)["rmse_m"])


def _at(r: Comparison, name: str) -> str:
    """``"dsa_mu_task 14.1 mm at h_act = 20 mm"``."""
    row = _rows(r)[name]
    _point(r, name)
    return f"{name} {fmt.mm(_rmse(r, name))} at {row['knob']} = {fmt.mm(row['margin_m'])}"


def _ideal(r: Comparison) -> str:
    data = _data(r)
    ideal = data["rows"][0]
    return (f"the belief-aware ideal at P <= {data['settings']['p_star']:g}: "
            f"{fmt.mm(ideal['tracking']['rmse_m'])} at margin {fmt.mm(ideal['margin_m'])} "
            f"(exact P {ideal['exact_probability']:.2e})")


def _over(r: Comparison) -> str:
    return f"each at P(violation) <= {_data(r)['settings']['p_star']:g}"


def _judge(r: Comparison, needs: tuple[str, ...], claim: str, paper: str,
           measure: Callable[[], Measured], source: str = SOURCE) -> Entry:
    """:func:`judge` with the swept designs as the study's controllers."""
    names = {"controllers": list(_rows(r)) if r.get("matched") else []}
    return judge(names, needs, claim, source, paper, measure)


def _each_dsa(r: Comparison, claim: str, paper: str,
              measure: Callable[[str], Measured]) -> list[Entry]:
    """One entry per realization of DSA-mu: ``"claim [dsa, what it is]"``."""
    return [_judge(r, (dsa,), f"{claim} [{dsa}, {what}]", paper,
                   lambda dsa=dsa: measure(dsa))  # type: ignore[misc]
            for dsa, what in DSA_ROWS.items()]


def _safe_rmses(r: Comparison, names: Iterable[str]) -> dict[str, float]:
    """RMSE [m] of each of ``names`` matched at p* (designs never matched are left out)."""
    out = {}
    for name in names:
        if name in _rows(r):
            try:
                out[name] = _rmse(r, name)
            except MissingInput:
                continue  # a design never matched takes no rank
    return out


def _paired(r: Comparison, a: str, b: str) -> str:
    """``a``'s RMSE against ``b``'s at their matched points, run by run (same seeds)."""
    return ordering.rmse_order(_point(r, a)["rmse_runs"], _point(r, b)["rmse_runs"])[0]


def _reduction(a: float, b: float) -> float:
    return 100.0 * (b - a) / b


def rmse_reduction(r: Comparison) -> list[Entry]:
    """At least: each DSA-mu's RMSE [%] below each cascade's, both matched at p*."""
    out = []
    for dsa, what in DSA_ROWS.items():
        for cascade, which in CASCADES.items():
            def measure(dsa: str = dsa, cascade: str = cascade) -> Measured:
                red = _reduction(_rmse(r, dsa), _rmse(r, cascade))
                verdict, reason = fmt.at_least(red, 35.5)
                return (f"{red:.1f} % ({_at(r, dsa)} vs {_at(r, cascade)}; {_over(r)})",
                        verdict, f"a reduction of {reason}; " + _ideal(r))
            out.append(_judge(r, (dsa, cascade), f"DSA-mu reduces RMSE vs cascaded mu-CBF by "
                              f"35.5 % [{dsa}, {what}, vs {cascade}, {which}]", "35.5 %",
                              measure))
    return out


def lowest_rmse(r: Comparison) -> list[Entry]:
    """Ordering: each DSA-mu has the lowest RMSE of every design matched at p*.

    Decided run by run (:func:`testbed.study.ledger.ordering.rmse_order`): it holds when
    DSA-mu is lower than every other design by the paired interval, and a design within the
    interval makes it a tie.
    """
    def measure(dsa: str) -> Measured:
        ours = _rmse(r, dsa)  # a DSA-mu never matched: the named MissingInput
        vals = _safe_rmses(r, _rows(r))
        ranked = sorted(vals, key=vals.__getitem__)
        rank = ranked.index(dsa) + 1
        top = ", ".join(f"{n} {fmt.mm(vals[n])}" for n in ranked[:3])
        outcomes = {n: _paired(r, dsa, n) for n in vals if n != dsa}
        tied = sorted(n for n, o in outcomes.items() if o == ordering.TIED)
        return (f"{dsa} {fmt.mm(ours)}, rank {rank} of {len(ranked)}; lowest: {top}",
                ordering.best_of(outcomes, ordering.LOWER),
                f"{_over(r)}; paired by seed at {ordering.LEVEL:.0%}"
                + (f", tied with {', '.join(tied)}" if tied else "") + "; " + _ideal(r))
    return _each_dsa(r, "DSA-mu has the lowest RMSE of all controllers", "lowest", measure)


def table_v_rmse(r: Comparison) -> list[Entry]:
    """Value: each DSA-mu's mean RMSE [m] matched at p* against the paper's 8.0 mm."""
    def measure(dsa: str) -> Measured:
        return (f"{_at(r, dsa)} ({_over(r)})", fmt.value_holds(_rmse(r, dsa), 0.0080),
                _ideal(r))
    return _each_dsa(r, "Table V: DSA-mu RMSE 0.0080 m", "8.0 mm", measure)


def rmse_vs_best_baseline(r: Comparison) -> list[Entry]:
    """At least: each DSA-mu's RMSE [%] below the best safety-aware baseline's, both matched."""
    def measure(dsa: str) -> Measured:
        base = _safe_rmses(r, BASELINES)
        if not base:
            raise MissingInput("no safety-aware baseline (" + ", ".join(BASELINES)
                               + ") matched in the study")
        best = min(base, key=base.__getitem__)
        red = _reduction(_rmse(r, dsa), base[best])
        verdict, reason = fmt.at_least(red, 35.2)
        return (f"{red:.1f} % vs {_at(r, best)} ({_over(r)})", verdict,
                f"a reduction of {reason}; baselines matched: " + ", ".join(sorted(base)))
    return _each_dsa(r, "35.2 % lower RMSE than the best baseline", "35.2 %", measure)


def min_clearance(r: Comparison) -> list[Entry]:
    """Value: each DSA-mu's smallest clearance min h + d_s [m] over the runs, against 8.0 cm."""
    d_s = r["scenario"]["obstacle"]["safety_distance"]

    def measure(dsa: str) -> Measured:
        runs = [h for h in _point(r, dsa)["min_h_runs"] if h is not None]
        if not runs:
            raise MissingInput(f"no per-run min h for {dsa} in the study")
        low = min(runs) + d_s
        return (f"min {fmt.cm(low)} over {len(runs)} runs at {_rows(r)[dsa]['knob']} = "
                f"{fmt.mm(_rows(r)[dsa]['margin_m'])}", fmt.value_holds(low, 0.080),
                f"clearance = h + d_s, d_s = {100 * d_s:.1f} cm here")
    return _each_dsa(r, "min clearance 8.0 cm", "8.0 cm", measure)


def _successes(r: Comparison, name: str) -> tuple[int, int]:
    """Tracking runs of ``name`` completed with min h >= 0, and its tracking runs."""
    runs = _point(r, name)["min_h_runs"]
    return sum(1 for h in runs if h is not None and h >= 0), len(runs)


def success_rate(r: Comparison) -> list[Entry]:
    """Value and ordering: each DSA-mu's success rate near 98.9 %, the highest (intervals)."""
    def measure(dsa: str) -> Measured:
        count = {n: _successes(r, n) for n in _safe_rmses(r, _rows(r))}
        if dsa not in count:
            _point(r, dsa)  # the named MissingInput
        rates = {n: k / m for n, (k, m) in count.items()}
        best = max(rates, key=rates.__getitem__)
        outcomes = {n: ordering.rate_order(count[dsa], count[n]) for n in rates if n != dsa}
        verdict, reason = all_of([
            (f"value {100 * rates[dsa]:.1f} % vs 98.9 %", fmt.value_holds(100 * rates[dsa], 98.9)),
            (f"highest ({best}; exact intervals at {ordering.LEVEL:.0%})",
             ordering.best_of(outcomes, ordering.HIGHER))])
        return (f"{100 * rates[dsa]:.1f} % of {count[dsa][1]} runs; highest: {best} "
                f"{100 * rates[best]:.1f} %", verdict,
                f"{reason}; success: completed with min h >= 0, {_over(r)} (the 1.5x-the-ideal "
                "RMSE rule is dropped: it does not separate designs at matched P)")
    return _each_dsa(r, "success rate 98.9 %, the highest", "98.9 %", measure)


def static_law_matches(r: Comparison) -> list[Entry]:
    """Ordering (this testbed's own claim): ``pd_repulsive`` below ``dsa_mu`` at equal safety."""
    def measure() -> Measured:
        outcome = _paired(r, "pd_repulsive", "dsa_mu")
        return (f"{_at(r, 'pd_repulsive')} vs {_at(r, 'dsa_mu')} ({_over(r)})",
                ordering.best_of({"dsa_mu": outcome}, ordering.LOWER),
                f"paired by seed at {ordering.LEVEL:.0%}: {outcome}; " + _ideal(r))
    return [_judge(r, ("pd_repulsive", "dsa_mu"), "a static repulsive law (pd_repulsive) "
                   "tracks better than the paper's DSA-mu at equal safety", "-", measure,
                   source="this testbed (README)")]
