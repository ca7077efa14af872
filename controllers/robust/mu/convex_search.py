"""Convex searches of the constant-D bound: cutting planes in a trust box, batched golden sections.

:func:`minimize_max` minimizes the largest of several convex functions by Kelley's method: every
evaluation of ``f_k(y)`` and a subgradient ``s_k`` at ``y_j`` adds the cut
``f_k(y) >= f_k(y_j) + s_k (y - y_j)`` (valid everywhere, by convexity) for each ``k``; an LP
(HiGHS) minimizes the cuts' maximum over a box around the best point so far. A point that lowers
the best value by a tenth of the predicted decrease becomes the centre and doubles the box. The
LP's optimum is a lower bound of ``max_k f_k`` over the box, so the search stops when it is
within ``tol`` of the best value. :func:`golden_min` minimizes many convex functions of one
variable at once (one golden-section search each, evaluated together). Used by
:mod:`controllers.robust.mu.constant`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.optimize

from controllers.robust._types import FloatArray

__all__ = ["golden_min", "minimize_max"]

_SERIOUS = 0.1  # fraction of the predicted decrease a step must achieve to move the centre
_GOLD = (np.sqrt(5.0) - 1.0) / 2.0


def minimize_max(evaluate: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
                 y0: FloatArray, tol: float, *, max_iter: int = 400,
                 reach: float = 30.0) -> tuple[FloatArray, float]:
    """The best point found for ``max_k f_k`` and its value.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(y) -> (f, s)``: the values ``f_k(y)``, shape ``(nk,)``, and a subgradient of
        each, shape ``(nk, n)``.
    y0 : ndarray, shape (n,)
        The start (the first centre; the box starts with half-width 1).
    tol : float
        Stop when the LP's lower bound is within ``tol`` of the best value.
    max_iter : int
        Evaluations at most.
    reach : float
        Largest half-width of the box.

    Returns
    -------
    y : ndarray, shape (n,)
    value : float
        ``max_k f_k(y)``.

    """
    n = y0.size
    best = np.asarray(y0, dtype=float)
    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []

    def cut(y: FloatArray) -> float:
        f, s = evaluate(y)
        rows.append(np.hstack([s, -np.ones((f.size, 1))]))  # s y - t <= s y_j - f
        rhs.append(s @ y - f)
        return float(np.max(f))

    f_best, radius = cut(best), 1.0
    if n == 0:
        return best, f_best
    objective = np.eye(n + 1)[-1]
    for _ in range(max_iter):
        bounds = [(c - radius, c + radius) for c in best] + [(None, None)]
        res = scipy.optimize.linprog(objective, A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                                     bounds=bounds, method="highs")
        if res.status != 0 or f_best - res.x[-1] <= tol:
            break
        y = np.asarray(res.x[:n], dtype=float)
        f_y = cut(y)
        if f_y <= f_best - _SERIOUS * (f_best - res.x[-1]):
            best, f_best, radius = y, f_y, min(2.0 * radius, reach)
    return best, f_best


def golden_min(f: Callable[[FloatArray], FloatArray], lo: FloatArray, hi: FloatArray,
               steps: int) -> tuple[FloatArray, FloatArray]:
    """Golden-section searches of convex functions of one variable, all at once.

    ``f(x)`` evaluates every function at its own point (``x`` and the result of shape
    ``(n,)``); ``[lo, hi]`` brackets each minimum and shrinks by 0.618 per step. Returns the
    midpoints of the final intervals and ``f`` there.
    """
    c, d = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
    fc, fd = f(c), f(d)
    for _ in range(steps):
        left = fc <= fd  # the minimum is in [lo, d]
        hi, lo = np.where(left, d, hi), np.where(left, lo, c)
        c_new = np.where(left, hi - _GOLD * (hi - lo), d)
        d_new = np.where(left, c, lo + _GOLD * (hi - lo))
        f_new = f(np.where(left, c_new, d_new))
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
        c, d = c_new, d_new
    x = 0.5 * (lo + hi)
    return x, f(x)
