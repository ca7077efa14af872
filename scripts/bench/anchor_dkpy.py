"""Anchor run of dkpy 0.1.9 on the S&P distillation problem (never a project dependency).

Run with a throwaway interpreter::

    python3 -m venv /tmp/dkpy-venv && /tmp/dkpy-venv/bin/pip install dkpy==0.1.9
    /tmp/dkpy-venv/bin/python scripts/anchor_dkpy.py [--iterations 30] [--order 4]

Two runs: dkpy's default LMI mu solver (``SsvLmiBisection``), then the same D-K loop with the
mu step replaced by SLICOT ``ab13md`` (the fallback the lead measured before). Prints one JSON
line per run: per-iteration mu peaks, best mu, wall time, and the error if it crashed.
"""

from __future__ import annotations

import argparse
import json
import time
import traceback
from typing import Any

import dkpy
import numpy as np
import slycot


class Ab13mdSsv(dkpy.StructuredSingularValue):
    """mu upper bound and diagonal D scales by SLICOT ab13md (square complex blocks)."""

    def compute_ssv(self, N_omega, block_structure=None):  # type: ignore[no-untyped-def] # noqa: N803
        """Return mu, D_l, D_r (each per frequency) and an empty info dict."""
        sizes = np.array([b.n_exogenous_inputs if hasattr(b, "n_exogenous_inputs") else b[0]
                          for b in block_structure], dtype=int)
        itype = np.full(sizes.size, 2, dtype=int)
        nf = N_omega.shape[2]
        mu = np.empty(nf)
        p, q = N_omega.shape[:2]
        d_l = np.empty((p, p, nf))
        d_r = np.empty((q, q, nf))
        x = None
        for k in range(nf):
            bound, d, _, x = slycot.ab13md(N_omega[:, :, k], sizes, itype, x)
            d = d / d[-1]
            mu[k], d_l[:, :, k], d_r[:, :, k] = bound, np.diag(d), np.diag(d)
        return mu, d_l, d_r, {}


def run(ssv: Any, iterations: int, order: int) -> dict[str, Any]:
    ex = dkpy.example_skogestad2006_p325()
    omega = np.logspace(-3, 3, 61)
    dk = dkpy.DkIterFixedOrder(
        controller_synthesis=dkpy.HinfSynSlicot(),
        structured_singular_value=ssv,
        d_scale_fit=dkpy.DScaleFitSlicot(),
        n_iterations=iterations,
        fit_order=order,
    )
    t0 = time.perf_counter()
    out: dict[str, Any] = {"ssv": type(ssv).__name__, "iterations": iterations, "order": order}
    try:
        _, _, mu, results, _ = dk.synthesize(ex["P"], ex["n_y"], ex["n_u"], omega,
                                             [[1, 1], [1, 1], [2, 2]])
        out["mu_per_iteration"] = [float(np.max(r.mu_omega)) for r in results]
        out["mu_returned"] = float(mu)  # what dkpy hands back as the final mu
    except Exception as exc:  # the anchor records crashes, it does not hide them
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["traceback_tail"] = traceback.format_exc().splitlines()[-3:]
    out["seconds"] = time.perf_counter() - t0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--order", type=int, default=4)
    parser.add_argument("--lmi-iterations", type=int, default=5)
    parser.add_argument("--skip-lmi", action="store_true")
    args = parser.parse_args()
    if not args.skip_lmi:
        lmi = dkpy.SsvLmiBisection(n_jobs=1)
        print(json.dumps(run(lmi, args.lmi_iterations, args.order)), flush=True)
    print(json.dumps(run(Ab13mdSsv(), args.iterations, args.order)), flush=True)


if __name__ == "__main__":
    main()
