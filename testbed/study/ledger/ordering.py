"""Ordering claims decided by intervals: a difference inside the noise is a tie, not a win.

Every matched point of the frontier runs the same seeds, so two designs compare run by run:

- **RMSE** (:func:`rmse_order`): the paired differences d_s = RMSE_a(s) - RMSE_b(s) over the
  seeds both completed, and the Student-t interval of their mean at :data:`LEVEL`. ``a`` is
  lower when the interval lies below 0, higher when above, a tie when it holds 0.
- **Success rates** (:func:`rate_order`): the exact (Clopper-Pearson) intervals of the two
  rates at :data:`LEVEL`; ``a`` is higher only when its interval lies above ``b``'s.

A claim "X is the best" holds when X wins against every other design, does not hold when one
beats it, and is a tie otherwise (:data:`testbed.study.fmt.TIE`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy import stats

from testbed.study import fmt
from testbed.study.frontier.rare import clopper_pearson

#: Confidence level of every ordering interval.
LEVEL = 0.95
#: The outcomes of one comparison of ``a`` with ``b``.
LOWER, HIGHER, TIED = "lower", "higher", "tied"


def rmse_order(a: Sequence[float | None], b: Sequence[float | None],
               level: float = LEVEL) -> tuple[str, tuple[float, float]]:
    """Whether ``a``'s RMSE is lower, higher or tied with ``b``'s, paired by seed.

    Parameters
    ----------
    a, b : sequences of float or None
        Per-seed RMSE [m] of the two designs on the same seeds (None: a failed run).
    level : float
        Confidence level of the interval.

    Returns
    -------
    (str, (float, float))
        :data:`LOWER`, :data:`HIGHER` or :data:`TIED`, and the interval of the mean paired
        difference a - b [m].

    """
    if len(a) != len(b):
        raise ValueError(f"a paired comparison needs the same seeds, got {len(a)} and {len(b)} "
                         "runs")
    d = np.array([x - y for x, y in zip(a, b, strict=True) if x is not None and y is not None])
    if d.size < 2:
        return TIED, (-math.inf, math.inf)
    half = float(stats.t.ppf(0.5 + level / 2, d.size - 1) * d.std(ddof=1) / math.sqrt(d.size))
    lo, hi = float(d.mean()) - half, float(d.mean()) + half
    return (LOWER if hi < 0 else HIGHER if lo > 0 else TIED), (lo, hi)


def rate_order(a: tuple[int, int], b: tuple[int, int], level: float = LEVEL) -> str:
    """Whether rate ``a`` = (successes, runs) is higher, lower or tied with ``b``'s."""
    a_lo, a_hi = clopper_pearson(*a, level)
    b_lo, b_hi = clopper_pearson(*b, level)
    return HIGHER if a_lo > b_hi else LOWER if a_hi < b_lo else TIED


def best_of(outcomes: Mapping[str, str], win: str) -> str:
    """The verdict of "best": ``win`` against every other, a loss to one, or a tie."""
    loss = HIGHER if win == LOWER else LOWER
    if any(o == loss for o in outcomes.values()):
        return fmt.DOES_NOT_HOLD
    return fmt.HOLDS if all(o == win for o in outcomes.values()) else fmt.TIE
