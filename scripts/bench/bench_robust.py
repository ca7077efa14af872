"""Benchmarks of the robust-control toolkit (numbers go to docs/benchmarks.md).

1. ``mussv`` (upper and lower bound, warm-started AB13MD) on a 10x10 mixed real/complex
   structure over 200 frequencies, against a plain Python loop of raw ``slycot.ab13md`` calls
   on the same matrices; median of ``--repeats`` runs, ratio from the same run.
2. ``musyn`` on Skogestad & Postlethwaite's distillation robust-performance problem: wall
   time and final mu peak beside the textbook's D-K numbers; mu and wall time per iteration
   of the default (log-fit) and the sb10yd D step, 10 iterations each.
3. Full-scaling ``mussv`` against the split bound on structures with repeated blocks: time per
   frequency and tightness.
4. ``dgk`` against complex D-K on the real-parameter plant: time and mixed mu.
5. ``--arm`` (opt-in, tens of minutes on 2 shared cores): ``dgk`` on the torque-level arm
   (:mod:`testbed.design.torque.mixed`) beside the complex-cover ``mu``: times, certified
   mixed mu on the six-parameter structure, controller orders, the 8 corners' gridded gains.
   ``--arm-only`` runs just that case.

Usage: ``python scripts/bench/bench_robust.py [--repeats 5] [--musyn-repeats 3] [--arm]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import control
import numpy as np
import slycot

from controllers.robust import dgk, mussv, musyn
from controllers.robust.examples import REAL_PARAMETER_BLK, distillation_plant, real_parameter_plant
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.block_structure import BlockStructure
from controllers.robust.synthesis.dgk import certified_mixed_mu

MIXED_BLK = [[-1, 0], [-1, 0], [1, 0], [1, 0], [2, 2], [4, 4]]  # 10x10 M
DISTILLATION_BLK = [[1, 0], [1, 0], [2, 2]]
TEXTBOOK = {"iter1": 1.1798, "iter2": 1.0275, "iter3": 1.0207, "iter9": 0.9975,
            "optimal_D": 0.974}
DKPY = "dkpy 0.1.9: 1.038 after 5 iterations in 185 s (docs/benchmarks.md, same problem)"
REPEATED_BLKS = ([[-2, 0], [2, 0], [2, 2]], [[-3, 0], [1, 0], [2, 2]], [[3, 0], [-1, 0], [-1, 0]])


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_mussv(repeats: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    n = 10
    a = rng.standard_normal((8, 8))
    a -= (np.max(np.linalg.eigvals(a).real) + 0.3) * np.eye(8)
    sys = control.ss(a, rng.standard_normal((8, n)), rng.standard_normal((n, 8)),
                     0.3 * rng.standard_normal((n, n)))
    omega = np.logspace(-2, 2, 200)
    stack = freqresp_batch(sys, omega)
    nblock, itype, _ = BlockStructure.from_blk(MIXED_BLK).ab13md_structure()
    nblock, itype = np.asarray(nblock), np.asarray(itype)

    def raw() -> None:
        for k in range(stack.shape[0]):
            slycot.ab13md(stack[k], nblock, itype)

    def ours(lower: bool) -> Callable[[], object]:
        return lambda: mussv(stack, MIXED_BLK, omega, lower=lower)

    raw(), ours(True)()  # warm up imports and caches
    t_raw, t_up, t_full = [], [], []
    for _ in range(repeats):  # interleaved, so drifts of the machine hit all three alike
        t_raw.append(_median_time(raw, 1))
        t_up.append(_median_time(ours(False), 1))
        t_full.append(_median_time(ours(True), 1))
    res = mussv(stack, MIXED_BLK, omega)
    upper, lower = np.asarray(res.upper), np.asarray(res.lower)
    return {
        "raw_ab13md_s": statistics.median(t_raw),
        "mussv_upper_s": statistics.median(t_up),
        "mussv_full_s": statistics.median(t_full),
        "ratio_upper": statistics.median(t_up) / statistics.median(t_raw),
        "ratio_full": statistics.median(t_full) / statistics.median(t_raw),
        "median_gap": float(np.median((upper - lower) / upper)),
        "peak": res.peak,
        "peak_lower": res.peak_lower,
    }


def bench_musyn(repeats: int) -> dict[str, object]:
    p = distillation_plant()
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = musyn(p, 2, 2, DISTILLATION_BLK, verbose=result is None)
        times.append(time.perf_counter() - t0)
    assert result is not None
    return {
        "seconds_median": statistics.median(times),
        "mu_peak": result.mu_peak,
        "gamma_certified": result.gamma,
        "iterations": len(result.history),
        "best_iteration": result.best_iteration,
        "mu_per_iteration": [round(h.mu_upper, 4) for h in result.history],
        "controller_order": result.K.nstates,
    }


def bench_dk_per_iteration() -> dict[str, list[tuple[int, float, float, int, str]]]:
    """(iteration, mu, cumulative wall time [s], K order, D orders) of both D steps."""
    out = {}
    for method in ("log", "sb10yd"):
        res = musyn(distillation_plant(), 2, 2, DISTILLATION_BLK, max_iter=10, tol=0.0,
                    fit_method=method, verbose=False)
        t = np.cumsum([h.seconds for h in res.history])
        out[method] = [(h.iteration, h.mu_upper, float(t[i]), h.controller_order,
                        ",".join(map(str, h.fit_orders))) for i, h in enumerate(res.history)]
    return out


def bench_full_scalings(nfreq: int = 10) -> list[dict[str, float]]:
    """Full-scaling vs split mussv on random stable systems with repeated blocks."""
    rows = []
    rng = np.random.default_rng(1)
    for blk in REPEATED_BLKS:
        n = BlockStructure.from_blk(blk).m_shape[0]
        a = rng.standard_normal((6, 6))
        a -= (np.max(np.linalg.eigvals(a).real) + 0.3) * np.eye(6)
        sys = control.ss(a, rng.standard_normal((6, n)), rng.standard_normal((n, 6)),
                         0.5 * rng.standard_normal((n, n)))
        omega = np.logspace(-1, 1, nfreq)
        stack = freqresp_batch(sys, omega)
        t_split = _median_time(lambda s=stack, b=blk, w=omega: mussv(s, b, w, scalings="split"),
                               3)
        t0 = time.perf_counter()
        full = mussv(stack, blk, omega, scalings="full")
        t_full = time.perf_counter() - t0
        split = np.asarray(full.split_upper)
        up, low = np.asarray(full.upper), np.asarray(full.lower)
        rows.append({"blk": str(blk), "split_ms_per_freq": 1e3 * t_split / nfreq,
                     "full_ms_per_freq": 1e3 * t_full / nfreq,
                     "split_peak": float(split.max()), "full_peak": float(up.max()),
                     "lower_peak": float(low.max()),
                     "median_tightening": float(np.median((split - up) / split)),
                     "median_gap_full": float(np.median((up - low) / up))})
    return rows


def bench_dgk() -> dict[str, float]:
    """Complex D-K then D-G-K on the real-parameter plant; mixed mu of both controllers."""
    p = real_parameter_plant()
    structure = BlockStructure.from_blk(REAL_PARAMETER_BLK)
    t0 = time.perf_counter()
    dk_res = musyn(p, 1, 1, [[1, 0], [1, 0], [1, 2]], verbose=False)
    t_dk = time.perf_counter() - t0
    mixed_dk, _ = certified_mixed_mu(p.lft(dk_res.K, nu=1, ny=1), structure, dk_res.omega)
    t0 = time.perf_counter()
    res = dgk(p, 1, 1, REAL_PARAMETER_BLK, omega=dk_res.omega, start=dk_res)
    t_dgk = time.perf_counter() - t0
    return {"dk_s": t_dk, "dk_complex_mu": dk_res.mu_peak, "dk_mixed_mu": mixed_dk,
            "dgk_s": t_dgk, "dgk_mixed_mu": res.mu_peak, "dgk_beta_certified": res.gamma,
            "dgk_iterations": len(res.history), "dgk_order": res.K.nstates,
            "dk_order": dk_res.K.nstates}


def bench_dgk_arm() -> dict[str, float]:
    """Complex-cover ``mu`` and ``dgk`` on ``paper_torque``'s arm (one run each)."""
    from testbed.design.torque.mixed import corner_gains, design_pair
    from testbed.scenarios import SCENARIOS

    pair = design_pair(SCENARIOS.get("paper_torque"))
    out = {f"{k}_mixed_mu": v for k, v in pair.mixed_mu.items()}
    out.update({f"{k}_s": v for k, v in pair.seconds.items()})
    out.update({f"{k}_order": float(d.K.nstates) for k, d in pair.designs.items()})
    out["mu_complex_cover_mu"] = float(pair.designs["mu"].synthesis["mu_peak"])
    for k, d in pair.designs.items():
        _, gain = corner_gains(d.closed_loop if k == "mu_dgk" else
                               pair.plant.P.lft(d.K, nu=pair.plant.ncon, ny=pair.plant.nmeas),
                               pair.mass.ranks, 1.0, d.omega)
        out[f"{k}_corner_gain_max"] = float(gain.max())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--musyn-repeats", type=int, default=3)
    parser.add_argument("--arm", action="store_true", help="also dgk on the torque-level arm")
    parser.add_argument("--arm-only", action="store_true", help="only dgk on the arm")
    args = parser.parse_args()
    print(f"# machine: {os.cpu_count()} cores")
    if args.arm_only:
        _print_arm()
        return
    m = bench_mussv(args.repeats)
    print("## mussv, 10x10 mixed structure, 200 frequencies "
          f"(median of {args.repeats})")
    print(f"raw ab13md loop      {m['raw_ab13md_s'] * 1e3:8.1f} ms")
    print(f"mussv upper only     {m['mussv_upper_s'] * 1e3:8.1f} ms  ratio {m['ratio_upper']:.2f}")
    print(f"mussv upper + lower  {m['mussv_full_s'] * 1e3:8.1f} ms  ratio {m['ratio_full']:.2f}")
    print(f"peak upper {m['peak']:.4f}, peak lower {m['peak_lower']:.4f}, "
          f"median relative gap {m['median_gap']:.3%}")
    r = bench_musyn(args.musyn_repeats)
    print(f"## musyn, S&P distillation (median of {args.musyn_repeats})")
    print(f"wall time {r['seconds_median']:.2f} s, mu peak {r['mu_peak']:.4f} "
          f"(certified {r['gamma_certified']:.4f}), {r['iterations']} iterations, best "
          f"{r['best_iteration']}, K order {r['controller_order']}")
    print(f"mu per iteration {r['mu_per_iteration']}; textbook {TEXTBOOK}; {DKPY}")
    print("## musyn per iteration, 10 iterations, tol 0 (mu, cumulative s, K order, D orders)")
    for method, rows in bench_dk_per_iteration().items():
        print(method, " ".join(f"{i}:{mu:.4f}@{t:.1f}s/K{k}/D{d}" for i, mu, t, k, d in rows))
    print("## mussv full scalings vs split (10 frequencies)")
    for row in bench_full_scalings():
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in row.items()))
    print("## dgk vs complex D-K, real-parameter plant")
    print(" ".join(f"{k}={v:.4g}" for k, v in bench_dgk().items()))
    if args.arm:
        _print_arm()


def _print_arm() -> None:
    print("## dgk vs the complex-cover mu, torque-level arm (paper_torque)")
    print(" ".join(f"{k}={v:.4g}" for k, v in bench_dgk_arm().items()))


if __name__ == "__main__":
    main()
