"""Benchmarks of the robust-control toolkit (numbers go to docs/robust-benchmarks.md).

1. ``mussv`` (upper and lower bound, warm-started AB13MD) on a 10x10 mixed real/complex
   structure over 200 frequencies, against a plain Python loop of raw ``slycot.ab13md`` calls
   on the same matrices; median of ``--repeats`` runs, ratio from the same run.
2. ``musyn`` on Skogestad & Postlethwaite's distillation robust-performance problem: wall
   time and final mu peak beside the textbook's D-K numbers.

Usage: ``python scripts/bench_robust.py [--repeats 5] [--musyn-repeats 3]``.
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

from controllers.robust import mussv, musyn
from controllers.robust.blocks import BlockStructure
from controllers.robust.examples import distillation_plant
from controllers.robust.freqresp import freqresp_batch

MIXED_BLK = [[-1, 0], [-1, 0], [1, 0], [1, 0], [2, 2], [4, 4]]  # 10x10 M
DISTILLATION_BLK = [[1, 0], [1, 0], [2, 2]]
TEXTBOOK = {"iter1": 1.1798, "iter2": 1.0275, "iter3": 1.0207, "optimal_D": 0.974}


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--musyn-repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"# machine: {os.cpu_count()} cores")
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
    print(f"mu per iteration {r['mu_per_iteration']}; textbook {TEXTBOOK}")


if __name__ == "__main__":
    main()
