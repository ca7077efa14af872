"""The MPC's exact shortcut: when the unconstrained optimum is feasible, it is the QP's solution.

The QP is convex, so if U* = -H^-1 g satisfies every row (the deviation and box rows of the
inputs, the linearized obstacle rows), U* is its unique minimizer and no solver is needed: every
multiplier is zero. Away from the obstacle and the input limits that is most steps (on `paper`
about 80 %). It is checked for all B runs of a batch with a few array operations; the runs whose
U* violates a row go to ProxQP as before. The plan then differs from ProxQP's only by ProxQP's
own tolerance (eps_abs = 1e-7), and is closer to the exact optimum.
"""

from __future__ import annotations

import numpy as np

from controllers.mpc.model import Design, StepTerms
from testbed.arm.types import Array


def unconstrained_plans(d: Design, terms: StepTerms) -> tuple[Array, np.ndarray]:
    """U* = -H^-1 g of every run, and whether it satisfies all of that run's rows.

    Parameters
    ----------
    d : Design
        The shared matrices (``d.hess``, or ``terms.hess`` when the Hessian changes with k).
    terms : StepTerms
        The step's QP data for B runs.

    Returns
    -------
    plans : array (B, n)
        The unconstrained optima [rad/s].
    feasible : array (B,) of bool
        True where the optimum satisfies every row (then it solves the QP exactly).

    """
    if terms.hess is None:
        plans: Array = -(terms.g @ d.hess_inv)  # H symmetric: (H^-1 g)^T = g^T H^-1
    else:
        plans = np.asarray(-np.linalg.solve(terms.hess, terms.g.T).T, dtype=np.float64)
    n = 3 * d.n_c
    inputs = plans @ d.cmat.T  # deviation rows (n), then the box of u_1..u_{Nc-1}
    feasible = np.all((inputs[:, :n] >= terms.lower_dev) & (inputs[:, :n] <= terms.upper_dev),
                      axis=1)
    feasible &= np.all((inputs[:, n:] >= d.lower[n:]) & (inputs[:, n:] <= d.upper[n:]), axis=1)
    feasible &= np.all(np.matvec(terms.rows, plans) >= terms.lower_obs, axis=1)
    return plans, feasible
