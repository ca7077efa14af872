"""Claims on the Monte Carlo (Table V) and the computation time: RMSE, clearance, success, CPU.

Numbers come from ``r["table_v"]`` (per controller over ``r["runs"]`` seeded realizations:
RMSE [m], min clearance [m], rates [-]) and ``r["cpu_single_run"]`` (per-call controller wall
time of single runs [ms]).
"""

from __future__ import annotations

from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Measured, claim
from testbed.study.paper import SAFE_SET


def reduction_pct(a: float, b: float) -> float:
    """How much lower ``a`` is than ``b`` [%]: 100 (b - a) / b."""
    return 100.0 * (b - a) / b


@claim(("dsa_mu", "mu_cbf"), "DSA-mu reduces RMSE vs cascaded mu-CBF by 35.5 %",
       "abstract, Table IV", "35.5 %")
def rmse_reduction_vs_cbf(r: Comparison) -> Measured:
    """Value: DSA-mu's RMSE [%] below mu-CBF's (Monte Carlo mean; single run beside)."""
    tv, s = r["table_v"], r["single"]
    red = reduction_pct(tv["dsa_mu"]["rmse_mean_m"], tv["mu_cbf"]["rmse_mean_m"])
    one = reduction_pct(s["dsa_mu"]["rmse_m"], s["mu_cbf"]["rmse_m"])
    return (f"{red:.1f} % (MC mean; single run {one:.1f} %)", fmt.value_holds(red, 35.5),
            "both detour around the obstacle; RMSE is dominated by the safety detour")


@claim(("dsa_mu",), "Table V: DSA-mu RMSE 0.0080 m over 1000 runs", "Table V", "8.0 mm")
def table_v_rmse(r: Comparison) -> Measured:
    """Value: DSA-mu's Monte Carlo mean RMSE [m] against 0.0080 m."""
    m = r["table_v"]["dsa_mu"]
    return (f"{fmt.mm(m['rmse_mean_m'])} +- {fmt.mm(m['rmse_std_m'])} ({r['runs']} runs)",
            fmt.value_holds(m["rmse_mean_m"], 0.0080), "")


@claim(("dsa_mu",), "35.2 % lower RMSE than the best baseline", "Table V text", "35.2 %")
def rmse_vs_best_baseline(r: Comparison) -> Measured:
    """Value: DSA-mu's mean RMSE [%] below the best safety-aware baseline's (``SAFE_SET``)."""
    tv = r["table_v"]
    others = {n: tv[n]["rmse_mean_m"] for n in r["controllers"] if n != "dsa_mu"}
    safe = {n: v for n, v in others.items() if n in SAFE_SET}
    if not safe:
        return ("-", fmt.NOT_COMPARABLE, "no safety-aware baseline (mpc, mu_cbf, pd_cbf) in "
                "this study")
    best = min(safe, key=safe.__getitem__)
    red = reduction_pct(tv["dsa_mu"]["rmse_mean_m"], safe[best])
    low = min(others, key=others.__getitem__)
    return (f"{red:.1f} % vs {best} (best safety-aware baseline, {fmt.mm(safe[best])}; "
            f"lowest RMSE of all: {low} {fmt.mm(others[low])}, which violates "
            f"{100 * tv[low]['safety_violation_rate']:.0f} % of runs)", fmt.value_holds(red, 35.2),
            "the paper's baselines (Table V) are other papers' safety-critical methods; "
            "ours are the safety-aware Sec. V controllers in the same physics")


@claim(("dsa_mu",), "min clearance 8.0 cm", "Table V", "8.0 cm")
def min_clearance(r: Comparison) -> Measured:
    """Value: DSA-mu's smallest min clearance [m] over the runs against 0.080 m."""
    m = r["table_v"]["dsa_mu"]
    return (f"min {fmt.cm(m['min_clearance_min_m'])}, mean {fmt.cm(m['min_clearance_mean_m'])}",
            fmt.value_holds(m["min_clearance_min_m"], 0.080),
            "clearance = h + d_s here; the paper's 8.0 cm and 1.52 cm are inconsistent "
            "(READING 2)")


@claim(("dsa_mu",), "CPU time 0.68 ms per step", "Table V", "0.68 ms")
def cpu_time(r: Comparison) -> Measured:
    """Bound: DSA-mu's mean per-call time [ms] <= 0.68 ms (machine dependent)."""
    cpu = r["cpu_single_run"]["dsa_mu"]
    mine = cpu["mean_ms"]
    return (f"{mine:.4f} ms mean, {cpu['p95_ms']:.4f} ms p95 (single runs)",
            fmt.holds(mine <= 0.68), "bound holds; the value itself is hardware and language "
            "dependent (paper: MATLAB, ours: Python on a shared 2-core machine)")


@claim(("dsa_mu",), "DSA-mu has the shortest computation time", "Table V text", "shortest")
def shortest_cpu_time(r: Comparison) -> Measured:
    """Ordering: DSA-mu has the smallest mean per-call time [ms] of all controllers."""
    m = {n: r["cpu_single_run"][n]["mean_ms"] for n in r["controllers"]}
    best = min(m, key=m.__getitem__)
    safe = {n: v for n, v in m.items() if n in SAFE_SET}
    return (f"fastest: {best} {m[best]:.4f} ms; DSA-mu {m['dsa_mu']:.4f} ms; fastest "
            f"safety-aware: {min(safe, key=safe.__getitem__)}",
            fmt.holds(best == "dsa_mu"), "")


@claim(("dsa_mu",), "success rate 98.9 %, the highest", "Table V", "98.9 %")
def success_rate(r: Comparison) -> Measured:
    """Value and ordering: DSA-mu's success rate [%] near 98.9 % and the highest of all."""
    rates = {n: r["table_v"][n]["success_rate"] for n in r["controllers"]}
    best = max(rates, key=rates.__getitem__)
    d = rates["dsa_mu"]
    return (f"{100 * d:.1f} % (threshold {fmt.mm(r['definitions']['success_threshold_m'])}); "
            f"highest: {best} {100 * rates[best]:.1f} %",
            fmt.holds(fmt.value_holds(100 * d, 98.9) == fmt.HOLDS and d >= rates[best]),
            "success: no collision, min h >= 0, RMSE under the threshold (comparison.md)")
