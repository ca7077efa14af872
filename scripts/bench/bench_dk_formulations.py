"""D-K on the distillation problem posed seven ways (issue 25; numbers go to docs/benchmarks.md).

The members of :func:`controllers.robust.examples.distillation_formulations` (three grids over
1e-3..1e3 rad/s, minimal and non-minimal realizations, dense coordinate changes) plus the
default one (minimal, ``musyn``'s own grid). For each: ``musyn`` with its defaults (or
``--d-search N``), the mu peak per iteration with the cumulative wall time, the K order, the
ab13dd certificate, mu on a grid 4x denser than the synthesis grid, the failed K steps (from
the log), and the distance to the textbook's optimal-D value 0.974 (S&P Sec. 8.12.4; their
D-K: 0.9975 after nine iterations).

Usage: ``python scripts/bench/bench_dk_formulations.py [--only NAME] [--d-search N]
[--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from typing import Any

import control
import numpy as np

from controllers.robust.examples import (
    DISTILLATION_BLK,
    distillation_formulations,
    distillation_plant,
)
from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.synthesis.closed_loop import default_omega
from controllers.robust.synthesis.musyn import musyn

OPTIMUM, TEXTBOOK = 0.974, 0.9975
FAILED = ("a K step failed", "K_prev kept", "no verified gamma")


class _Count(logging.Handler):
    """Counts the log records that say a K step failed."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.failed = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.failed += any(f in record.getMessage() for f in FAILED)


def run(name: str, p: control.StateSpace, w: np.ndarray | None,
        d_search: int | None) -> dict[str, Any]:
    """One member: musyn, then mu on the 4x grid; a plain-data record."""
    count = _Count()
    logger = logging.getLogger("controllers.robust.synthesis.musyn")
    logger.addHandler(count)
    logger.setLevel(logging.INFO)
    t0 = time.perf_counter()
    try:
        res = musyn(p, 2, 2, DISTILLATION_BLK, omega=w, verbose=False, d_search=d_search)
    finally:
        logger.removeHandler(count)
    seconds = time.perf_counter() - t0
    grid = default_omega(p) if w is None else w
    dense = np.logspace(np.log10(grid[0]), np.log10(grid[-1]), 4 * grid.size)
    cl = p.lft(res.K, nu=2, ny=2)
    mu = float(mussv(freqresp_batch(cl, dense), DISTILLATION_BLK, dense, lower=False).peak)
    elapsed = np.cumsum([h.seconds for h in res.history])
    return {
        "name": name, "states": p.nstates, "grid": int(grid.size), "seconds": seconds,
        "mu": res.mu_peak, "mu_dense": mu, "certificate": res.gamma,
        "k_order": res.K.nstates, "failed_k_steps": count.failed,
        "distance_pct": 100.0 * (mu - OPTIMUM) / OPTIMUM,
        "iterations": [{"mu": h.mu_upper, "t": float(t), "k_order": h.controller_order,
                        "evals": h.evals} for h, t in zip(res.history, elapsed, strict=True)],
    }


def _markdown(rows: list[dict[str, Any]]) -> str:
    """The per-formulation table and the per-iteration table."""
    out = ["| formulation | states, grid | mu (4x grid) | to 0.974 | certificate | K order "
           "| failed K steps | wall [s] |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['name']} | {r['states']}, {r['grid']} | **{r['mu_dense']:.4f}** | "
                   f"{r['distance_pct']:+.2f} % | {r['certificate']:.4f} | {r['k_order']} | "
                   f"{r['failed_k_steps']} | {r['seconds']:.1f} |")
    out += ["", "| formulation | mu per iteration (cumulative wall time; D search last) |",
            "|---|---|"]
    for r in rows:
        its = ", ".join(f"{i['mu']:.4f} @ {i['t']:.0f} s" for i in r["iterations"])
        out.append(f"| {r['name']} | {its} |")
    return "\n".join(out)


def main() -> None:
    """Run the members, print the Markdown tables (and write JSON with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--only", action="append", help="member name (repeatable)")
    parser.add_argument("--d-search", type=int, default=None, help="musyn's d_search")
    parser.add_argument("--json", default=None, help="write the records here")
    args = parser.parse_args()
    members: dict[str, tuple[control.StateSpace, np.ndarray | None]] = {
        "default (minimal, musyn's grid)": (distillation_plant(), None)}
    members.update(distillation_formulations())
    rows = []
    for name, (p, w) in members.items():
        if args.only and name not in args.only:
            continue
        rows.append(run(name, p, w, args.d_search))
        r = rows[-1]
        print(f"{name}: mu {r['mu_dense']:.4f} ({r['distance_pct']:+.2f} % to {OPTIMUM}), "
              f"K order {r['k_order']}, {r['seconds']:.1f} s", flush=True)
    print(_markdown(rows))
    print(f"\ntextbook D-K: {TEXTBOOK} after 9 iterations; optimal D: {OPTIMUM}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
