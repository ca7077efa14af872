"""Claims judged at matched safety: every design at the smallest knob value with no violation.

Numbers come from ``r["matched"]``, the data of :func:`testbed.study.frontier.store.frontier_dict`
(``python -m testbed frontier``): each safety-aware controller at the smallest value of its one
safety knob with zero violations (min h < 0 at the true obstacle, or a failed run) over the
same N seeds, its mean RMSE [m], and beside it the belief-aware ideal (the tracker of the
reference projected onto {h_believed >= m}) at the smallest margin with no violation on those
seeds. A design with no zero-violation knob value on its grid is named, never dropped.

The paper compares DSA-mu with cascades and MPC whose safety differs; here each claim is
judged for both realizations of DSA-mu against both cascades, and every line says which:

- ``dsa_mu``: the paper's DSA-mu as we read it (an ablation of the family);
- ``dsa_mu_task``: the strongest DSA-mu (task-space W_p, certified);
- ``mu_cbf``: the paper's cascade; ``mu_cbf_aw``: the strongest cascade (anti-windup).

Success is relative to the ideal on the same seed (``success_rate_vs_ideal``, rule in
:data:`testbed.study.frontier.sweep.SUCCESS_RATIO_TO_IDEAL`), fixed before the sweep was read.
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


def _rows(r: Comparison) -> dict[str, Mapping[str, Any]]:
    data = r.get("matched")
    if data is None:
        raise MissingInput("no matched-safety sweep in this comparison (`frontier`)")
    return {row["controller"]: row for row in data["matched_zero"]}


def _point(r: Comparison, name: str) -> Mapping[str, Any]:
    """``name``'s matched point; a design without a zero-violation knob value is named."""
    row = _rows(r).get(name)
    if row is None:
        raise MissingInput(f"{name} not in the matched-safety sweep")
    if row["point"] is None or row["point"]["rmse_m"] is None:
        raise MissingInput(f"{name}: no knob value of its grid had zero violations in "
                           f"{r['matched']['runs']} runs")
    return row["point"]


def _rmse(r: Comparison, name: str) -> float:
    return float(_point(r, name)["rmse_m"])


def _at(r: Comparison, name: str) -> str:
    """``"dsa_mu_task 14.1 mm at h_act = 20 mm"``."""
    knob, margin = _rows(r)[name]["knob"], _point(r, name)["margin_m"]
    return f"{name} {fmt.mm(_rmse(r, name))} at {knob} = {fmt.mm(margin)}"


def _ideal(r: Comparison) -> str:
    data = r["matched"]
    rows = [row["ideal"] for row in data["matched_zero"]
            if row["ideal"] is not None and row["point"] is not None
            and row["point"]["violation_rate"] == 0]
    margin = data["ideal_smallest_safe_margin_m"]
    if not rows or margin is None:
        return "no ideal margin without violations on these seeds"
    return (f"the belief-aware ideal with no violation: {fmt.mm(rows[0]['rmse_m'])} at margin "
            f"{fmt.mm(margin)}")


def _over(r: Comparison) -> str:
    return f"zero violations in {r['matched']['runs']} runs each"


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
    """RMSE [m] of each of ``names`` swept with a zero-violation knob value (others left out)."""
    out = {}
    for name in names:
        if name in _rows(r):
            try:
                out[name] = _rmse(r, name)
            except MissingInput:
                continue  # a design that is never safe on its grid takes no rank
    return out


def _paired(r: Comparison, a: str, b: str) -> str:
    """``a``'s RMSE against ``b``'s at their matched points, run by run (same seeds)."""
    return ordering.rmse_order(_point(r, a)["rmse_runs"], _point(r, b)["rmse_runs"])[0]


def _reduction(a: float, b: float) -> float:
    return 100.0 * (b - a) / b


def rmse_reduction(r: Comparison) -> list[Entry]:
    """Value: each DSA-mu's RMSE [%] below each cascade's, both at zero violations."""
    out = []
    for dsa, what in DSA_ROWS.items():
        for cascade, which in CASCADES.items():
            def measure(dsa: str = dsa, cascade: str = cascade) -> Measured:
                red = _reduction(_rmse(r, dsa), _rmse(r, cascade))
                return (f"{red:.1f} % ({_at(r, dsa)} vs {_at(r, cascade)}; {_over(r)})",
                        fmt.at_least_holds(red, 35.5),
                        f"a reduction of at least 35.5 % (within the value tolerance): "
                        f"{'yes' if red >= 35.5 else 'no'}; " + _ideal(r))
            out.append(_judge(r, (dsa, cascade), f"DSA-mu reduces RMSE vs cascaded mu-CBF by "
                              f"35.5 % [{dsa}, {what}, vs {cascade}, {which}]", "35.5 %",
                              measure))
    return out


def lowest_rmse(r: Comparison) -> list[Entry]:
    """Ordering: each DSA-mu has the lowest RMSE of every design at zero violations.

    Decided run by run (:func:`testbed.study.ledger.ordering.rmse_order`): it holds when
    DSA-mu is lower than every other design by the paired interval, and a design within the
    interval makes it a tie.
    """
    def measure(dsa: str) -> Measured:
        ours = _rmse(r, dsa)  # a DSA-mu never safe on its grid: the named MissingInput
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
    """Value: each DSA-mu's mean RMSE [m] at zero violations against the paper's 8.0 mm."""
    def measure(dsa: str) -> Measured:
        return (f"{_at(r, dsa)} ({_over(r)})", fmt.value_holds(_rmse(r, dsa), 0.0080),
                _ideal(r))
    return _each_dsa(r, "Table V: DSA-mu RMSE 0.0080 m", "8.0 mm", measure)


def rmse_vs_best_baseline(r: Comparison) -> list[Entry]:
    """Value: each DSA-mu's RMSE [%] below the best safety-aware baseline's, both matched."""
    def measure(dsa: str) -> Measured:
        base = _safe_rmses(r, BASELINES)
        if not base:
            raise MissingInput("no safety-aware baseline (" + ", ".join(BASELINES)
                               + ") with zero violations in the sweep")
        best = min(base, key=base.__getitem__)
        red = _reduction(_rmse(r, dsa), base[best])
        return (f"{red:.1f} % vs {_at(r, best)} ({_over(r)})", fmt.at_least_holds(red, 35.2),
                "baselines at zero violations: " + ", ".join(sorted(base)))
    return _each_dsa(r, "35.2 % lower RMSE than the best baseline", "35.2 %", measure)


def min_clearance(r: Comparison) -> list[Entry]:
    """Value: each DSA-mu's smallest clearance min h + d_s [m] over the runs, against 8.0 cm."""
    d_s = r["scenario"]["obstacle"]["safety_distance"]

    def measure(dsa: str) -> Measured:
        runs = [h for h in _point(r, dsa)["min_h_runs"] if h is not None]
        if not runs:
            raise MissingInput(f"no per-run min h for {dsa} in the sweep")
        low = min(runs) + d_s
        return (f"min {fmt.cm(low)} over {len(runs)} runs at {_rows(r)[dsa]['knob']} = "
                f"{fmt.mm(_point(r, dsa)['margin_m'])}", fmt.value_holds(low, 0.080),
                f"clearance = h + d_s, d_s = {100 * d_s:.1f} cm here")
    return _each_dsa(r, "min clearance 8.0 cm", "8.0 cm", measure)


def success_rate(r: Comparison) -> list[Entry]:
    """Value and ordering: each DSA-mu's success rate vs the ideal near 98.9 %, the highest."""
    def measure(dsa: str) -> Measured:
        _point(r, dsa)
        rates = {n: row["success_rate_vs_ideal"] for n, row in _rows(r).items()
                 if row["point"] is not None and row.get("success_rate_vs_ideal") is not None}
        if dsa not in rates:
            raise MissingInput(f"no per-run RMSE for {dsa} in the sweep")
        best = max(rates, key=rates.__getitem__)
        d = rates[dsa]
        count = {n: (round(v * _point(r, n)["runs"]), int(_point(r, n)["runs"]))
                 for n, v in rates.items()}
        outcomes = {n: ordering.rate_order(count[dsa], count[n]) for n in rates if n != dsa}
        verdict, reason = all_of([
            (f"value {100 * d:.1f} % vs 98.9 %", fmt.value_holds(100 * d, 98.9)),
            (f"highest ({best}; exact intervals at {ordering.LEVEL:.0%})",
             ordering.best_of(outcomes, ordering.HIGHER))])
        return (f"{100 * d:.1f} % of {_point(r, dsa)['runs']} runs; highest: {best} "
                f"{100 * rates[best]:.1f} %", verdict,
                f"{reason}; success: completed, min h >= 0, RMSE <= "
                f"{r['matched'].get('success_ratio_to_ideal', 1.5):g} x the ideal's on the "
                "same seed")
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
