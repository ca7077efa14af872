"""The QPs of all runs of a step solved together: a dual active-set method, vectorized over runs.

Every run b of the batch has the QP

    min  0.5 x^T H x + g_b^T x   s.t.  l_b <= C_b x <= u_b                 (x in R^n, m rows)

with one Hessian H for the whole batch (``mpc``: fixed; ``mpc_task``: the step's), factored once:
with H = L L^T and w = L^T x the QP is the projection of w*_b = -L^-1 g_b (the unconstrained
optimum) onto the polyhedron l_b <= F_b w <= u_b, F_b = C_b L^-T.

The method is Goldfarb and Idnani's dual active set (Math. Programming 27:1-33, 1983), every run
in lockstep. A working set W of rows held at one bound is dual feasible: w is the optimum with W
held as equalities and every multiplier lambda_W >= 0. Each iteration takes one violated row p
per run and raises its multiplier along the direction that keeps W held; a multiplier of W that
reaches zero first leaves W (a drop), else p joins W (an add). A row in the span of W with no
multiplier to drop certifies the QP infeasible. W stays linearly independent, so |W| <= n; the
inverse of its Gram matrix is kept per run (bordered on an add, downdated on a drop), so an
iteration is a few batched products, no factorization. The row p is the violated one farthest
from w within W's face (violation over the norm of its part outside W's span): the MPC's
obstacle rows are a chain of near-parallel rows, and the most violated one by plain distance
walks the chain one row at a time (measured, warm: 5.1 iterations per QP against 3.5). The runs that
finished leave the arrays a quarter at a time; after :data:`TAIL_ITER` rounds the slowest
:data:`TAIL_FRACTION` stop as NOT_CONVERGED, for the caller to solve.

Warm start: W from the step before (each row with its bound), its Gram matrix inverted, the
equality-constrained optimum solved, the row of the most negative multiplier dropped until the
rest is dual feasible (:data:`controllers.mpc.working_set.WARM_ROUNDS` tries, then cold: W
empty, w = w*). On `paper`'s obstacle arc: 4.0 iterations per QP against 6.6 cold.

Exact polish and check: a run whose W moved after the warm start has its final W's
equality-constrained problem solved once more from scratch (the warm start's is that already),
x = L^-T w; a run is :data:`CONVERGED` when every multiplier has its sign (>= -
:data:`DUAL_TOL`, relative) and every row holds to :data:`PRIMAL_TOL`; stationarity holds by
construction (to rounding), complementarity exactly. Else :data:`NOT_CONVERGED` (a cap, or the
check) or :data:`INFEASIBLE`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controllers.mpc.equalities import equality_optimum
from controllers.mpc.working_set import (
    CONVERGED,
    DUAL_TOL,
    INFEASIBLE,
    NOT_CONVERGED,
    PRIMAL_TOL,
    WorkingSet,
)
from testbed.arm.types import Array

__all__ = ["CONVERGED", "INFEASIBLE", "NOT_CONVERGED", "Solution", "factor", "polish", "solve"]

#: Iterations (adds plus drops, warm-start solves included) before a run is NOT_CONVERGED.
MAX_ITER = 50
#: After this many rounds the last :data:`TAIL_FRACTION` of the batch (at least 2 runs) stop
#: as NOT_CONVERGED: a round costs about the same however few runs are left, and the caller's
#: own solver is cheaper for a handful (on `paper`, 2.6 % of the QPs need more than 8).
TAIL_ITER, TAIL_FRACTION = 8, 0.02


class Solution(NamedTuple):
    """The batch's solutions, one row per run.

    x (B, n); z (B, m) multipliers with ProxQP's signs (< 0 at a lower bound, > 0 at an upper,
    0 off W); ``side`` (B, m) int8, the final W (-1 lower, +1 upper: the next step's warm
    start); ``status`` (B,) and ``iterations`` (B,).
    """

    x: Array
    z: Array
    side: np.ndarray
    status: np.ndarray
    iterations: np.ndarray


def factor(hess: Array) -> Array:
    """L^-1 (n, n) of the Cholesky factor of the shared Hessian, H = L L^T."""
    return np.asarray(np.linalg.inv(np.linalg.cholesky(hess)), dtype=float)


def solve(linv: Array, g: Array, cmat: Array, lower: Array, upper: Array, side: np.ndarray,
          max_iter: int = MAX_ITER, tail_iter: int = TAIL_ITER) -> Solution:
    """The B QPs ``min 0.5 x^T H x + g^T x, lower <= cmat x <= upper`` warm-started at ``side``.

    Parameters
    ----------
    linv : array (n, n)
        :func:`factor` of the shared Hessian.
    g : array (B, n)
        The gradients.
    cmat : array (B, m, n)
        The rows.
    lower, upper : arrays (B, m)
        Their bounds, lower < upper.
    side : array (B, m) int8
        The warm start's W: -1 at the lower bound, +1 at the upper, 0 off (all 0: cold).
    max_iter : int
        The iteration cap per run.
    tail_iter : int
        The rounds after which the slowest runs stop (:data:`TAIL_FRACTION`); ``max_iter``:
        never.

    """
    f = cmat @ linv.T
    w_free = -(g @ linv.T)
    work = WorkingSet(f, lower, upper, w_free)
    work.warm(np.array(side, dtype=np.int8))
    work.iterate(max_iter, tail_iter, max(2, int(np.ceil(TAIL_FRACTION * len(g)))))
    return polish(linv, f, lower, upper, w_free, work)


def polish(linv: Array, f: Array, lower: Array, upper: Array, w_free: Array,
           work: WorkingSet) -> Solution:
    """The exact solution on each run's final W, checked: CONVERGED, else NOT_CONVERGED.

    A run whose W moved after the warm start is solved again from scratch on its final W (its
    iterate carries the rounding of the updates); one that did not has that solution already.
    """
    w, z, status = work.w_out.copy(), work.z_out.copy(), work.status.copy()
    moved = np.flatnonzero(work.moved_out & (status == CONVERGED))
    rows, lam, w_moved = equality_optimum(f[moved], lower[moved], upper[moved], w_free[moved],
                                          work.side[moved])
    w[moved], z[moved] = w_moved, 0.0
    z[moved[:, None], rows.ids] = np.where(rows.valid, -rows.sign * np.nan_to_num(lam), 0.0)
    r = np.matvec(f, w)
    ok = np.all((r >= lower - PRIMAL_TOL) & (r <= upper + PRIMAL_TOL), axis=1)
    held = work.side != 0
    scale = np.maximum(1.0, np.max(np.abs(z), axis=1))
    ok &= ~np.any(held & (z * work.side < -DUAL_TOL * scale[:, None]), axis=1)  # signs
    ok[moved] &= np.all(np.isfinite(lam), axis=1)
    status[(status == CONVERGED) & ~ok] = NOT_CONVERGED
    return Solution(w @ linv, z, work.side, status, work.iterations)
