"""Claims on the Monte Carlo (Table V) and the computation time: RMSE, clearance, success, CPU.

Numbers come from ``r["table_v"]`` (per controller over ``r["runs"]`` seeded realizations:
RMSE [m], min clearance [m] over the completed runs, rates [-] over all runs, the failed and
diverged ones counted separately) and ``r["cpu_single_run"]`` (per-call controller wall time
of single runs [ms]). Every line says how many runs a number is over and how many failed.
"""

from __future__ import annotations

import testbed.study.ledger.inputs as inputs
from testbed.study import fmt
from testbed.study.ledger.judge import Comparison, Measured, all_of, claim
from testbed.study.paper import SAFE_SET


def reduction_pct(a: float, b: float) -> float:
    """How much lower ``a`` is than ``b`` [%]: 100 (b - a) / b."""
    return 100.0 * (b - a) / b


def _safe_share(r: Comparison, names: tuple[str, ...]) -> str:
    """The RMSE of the closest safe path as a share of each controller's Monte Carlo mean RMSE."""
    safe = r["definitions"]["safety_induced_rmse_m"]
    return (f"the closest safe path alone has RMSE {fmt.mm(safe)}: "
            + ", ".join(f"{100 * safe / inputs.mc_value(r, n, 'rmse_mean_m'):.0f} % of {n}'s"
                        for n in names))


@claim(("dsa_mu", "mu_cbf"), "DSA-mu reduces RMSE vs cascaded mu-CBF by 35.5 %",
       "abstract, Table IV", "35.5 %")
def rmse_reduction_vs_cbf(r: Comparison) -> Measured:
    """At least: DSA-mu's RMSE [%] below mu-CBF's (Monte Carlo mean; single run beside)."""
    a, b = inputs.mc_value(r, "dsa_mu", "rmse_mean_m"), inputs.mc_value(r, "mu_cbf", "rmse_mean_m")
    red = reduction_pct(a, b)
    one = reduction_pct(inputs.single(r, "dsa_mu", "rmse_m"), inputs.single(r, "mu_cbf", "rmse_m"))
    verdict, reason = fmt.at_least(red, 35.5)
    return (f"{red:.1f} % (MC mean: dsa_mu over {inputs.over_runs(r, 'dsa_mu')}, mu_cbf over "
            f"{inputs.over_runs(r, 'mu_cbf')}; single run {one:.1f} %)", verdict,
            f"a reduction of {reason}; " + _safe_share(r, ("dsa_mu", "mu_cbf")))


@claim(("dsa_mu",), "Table V: DSA-mu RMSE 0.0080 m over 1000 runs", "Table V", "8.0 mm")
def table_v_rmse(r: Comparison) -> Measured:
    """Value: DSA-mu's Monte Carlo mean RMSE [m] against 0.0080 m."""
    mean = inputs.mc_value(r, "dsa_mu", "rmse_mean_m")
    std = inputs.mc(r, "dsa_mu")["rmse_std_m"]
    return (f"{fmt.mm(mean)} +- {fmt.mm(std)} over {inputs.over_runs(r, 'dsa_mu')}",
            fmt.value_holds(mean, 0.0080), _safe_share(r, ("dsa_mu",)))


@claim(("dsa_mu",), "35.2 % lower RMSE than the best baseline", "Table V text", "35.2 %")
def rmse_vs_best_baseline(r: Comparison) -> Measured:
    """At least: DSA-mu's mean RMSE [%] below the best safety-aware baseline's (``SAFE_SET``)."""
    others = {n: inputs.mc_value(r, n, "rmse_mean_m") for n in r["controllers"] if n != "dsa_mu"}
    safe = {n: v for n, v in others.items() if n in SAFE_SET}
    if not safe:
        return ("-", fmt.NOT_COMPARABLE, "no safety-aware baseline (" + ", ".join(
            n for n in SAFE_SET if n != "dsa_mu") + ") in this study")
    best = min(safe, key=safe.__getitem__)
    red = reduction_pct(inputs.mc_value(r, "dsa_mu", "rmse_mean_m"), safe[best])
    low = min(others, key=others.__getitem__)
    m = inputs.mc(r, low)
    verdict, reason = fmt.at_least(red, 35.2)
    return (f"{red:.1f} % vs {best} ({fmt.mm(safe[best])} over {inputs.over_runs(r, best)}); "
            f"lowest RMSE of all: {low} {fmt.mm(others[low])}, h < 0 in "
            f"{m['safety_violations']} of {m['completed']} runs", verdict,
            f"a reduction of {reason}; safety-aware baselines in this study: "
            + ", ".join(sorted(safe)))


@claim(("dsa_mu",), "min clearance 8.0 cm", "Table V", "8.0 cm")
def min_clearance(r: Comparison) -> Measured:
    """Value: DSA-mu's smallest min clearance [m] over the runs against 0.080 m."""
    low = inputs.mc_value(r, "dsa_mu", "min_clearance_min_m")
    mean = inputs.mc_value(r, "dsa_mu", "min_clearance_mean_m")
    d_s = r["scenario"]["obstacle"]["safety_distance"]
    return (f"min {fmt.cm(low)}, mean {fmt.cm(mean)} over {inputs.over_runs(r, 'dsa_mu')}",
            fmt.value_holds(low, 0.080), f"clearance = h + d_s, d_s = {100 * d_s:.1f} cm here")


@claim(("dsa_mu",), "CPU time 0.68 ms per step", "Table V", "0.68 ms")
def cpu_time(r: Comparison) -> Measured:
    """Bound: DSA-mu's mean per-call time [ms] <= 0.68 ms (machine dependent)."""
    cpu = inputs.cpu(r, "dsa_mu")
    return (f"{cpu['mean_ms']:.4f} ms mean, {cpu['p95_ms']:.4f} ms p95 (single runs)",
            fmt.holds(cpu["mean_ms"] <= 0.68),
            f"per-call controller wall time over {cpu['calls']} calls, single runs on seeds "
            f"{r['timing_seeds']}")


@claim(("dsa_mu",), "DSA-mu has the shortest computation time", "Table V text", "shortest")
def shortest_cpu_time(r: Comparison) -> Measured:
    """Ordering: DSA-mu has the smallest mean per-call time [ms] of all controllers."""
    m = {n: inputs.cpu(r, n)["mean_ms"] for n in r["controllers"]}
    best = min(m, key=m.__getitem__)
    safe = {n: v for n, v in m.items() if n in SAFE_SET}
    return (f"fastest: {best} {m[best]:.4f} ms; DSA-mu {m['dsa_mu']:.4f} ms; fastest "
            f"safety-aware: {min(safe, key=safe.__getitem__)}",
            fmt.holds(best == "dsa_mu"), "")


@claim(("dsa_mu",), "success rate 98.9 %, the highest", "Table V", "98.9 %")
def success_rate(r: Comparison) -> Measured:
    """Value and ordering: DSA-mu's success rate [%] near 98.9 % and the highest of all."""
    rates = {n: inputs.mc_value(r, n, "success_rate") for n in r["controllers"]}
    best = max(rates, key=rates.__getitem__)
    d = rates["dsa_mu"]
    runs, (_, failed) = inputs.mc(r, "dsa_mu")["runs"], inputs.completed(r, "dsa_mu")
    verdict, reason = all_of([
        (f"value {100 * d:.1f} % vs 98.9 %", fmt.value_holds(100 * d, 98.9)),
        (f"highest ({best})", fmt.holds(d >= rates[best]))])
    return (f"{100 * d:.1f} % of {runs} runs, {failed} failed (threshold "
            f"{fmt.mm(r['definitions']['success_threshold_m'])}); highest: {best} "
            f"{100 * rates[best]:.1f} %", verdict,
            f"{reason}; success: {r['definitions']['success_rule']}")
