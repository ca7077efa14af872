"""The D step that minimizes the scaled H-inf optimum directly, over the D fits' parameters.

D-K alternates: K optimal for fixed D, then D optimal (pointwise, then fitted) for fixed K. On
problems whose optimal closed loop is flat in frequency it stalls where neither step alone
lowers the peak, above the best that the D parameterization allows. This search moves
``D`` and ``K`` together: its objective is ``gamma_opt(x) = min_K ||D_x F_l(P, K) D_x^-1||_inf``,
the H-inf optimum of the plant scaled by the fits of parameters ``x``
(:mod:`controllers.robust.scalings.dfit`), each value by a bisection of SLICOT ``sb10fd``
feasibility (success, reciprocal condition numbers, internal stability) on the conditioned
plant (:func:`controllers.robust.synthesis.k_step.condition`). Nelder-Mead searches ``x``
from the best D-K iterate's fits; the caller verifies the result (``hinfsyn_verified`` and
``ab13dd``). It sees every frequency, not a grid, so it reaches the same D whatever grid the
D-K iteration started from. See ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize
import slycot

from controllers.robust._types import FloatArray
from controllers.robust.errors import RobustControlError
from controllers.robust.scalings.dfit import DFit, bounds, to_systems
from controllers.robust.scalings.dscale import ChannelLayout, scaled_plant
from controllers.robust.statespace.hygiene import validate_ss
from controllers.robust.synthesis.k_step import condition

__all__ = ["DEFAULT_BUDGET", "SearchResult", "search_budget", "search_scalings"]

#: Evaluations of musyn's direct D search on the "log" path (about 0.1-0.3 s each).
DEFAULT_BUDGET = 120

_RCOND_MIN = 1e-13  # as hinfsyn_verified's default
_RTOL = 5e-4  # relative width of each gamma bracket
_DOWN, _UP = 0.99, 1.05  # first bracket below / above the best gamma so far
_SIMPLEX_STEP = 0.1  # initial simplex: this step in every parameter (log units)


@dataclass(frozen=True)
class SearchResult:
    """What :func:`search_scalings` found.

    Attributes
    ----------
    fit : DFit
        The best scalings (inside the parameter box).
    gamma : float
        Their H-inf optimum by bisection (within ``_RTOL``; not yet verified by ``ab13dd``).
    gamma_start : float
        The same at the starting scalings.
    evals : int
        Objective evaluations (each a handful of ``sb10fd`` calls).

    """

    fit: DFit
    gamma: float
    gamma_start: float
    evals: int


def search_budget(d_search: int | None, method: str) -> int:
    """The evaluations of musyn's ``d_search``: :data:`DEFAULT_BUDGET` on the "log" path only."""
    if d_search is None:
        return DEFAULT_BUDGET if method == "log" else 0
    if not isinstance(d_search, int | np.integer) or d_search < 0:
        raise RobustControlError(f"musyn: d_search must be an int >= 0, got {d_search!r}")
    if d_search > 0 and method != "log":
        raise RobustControlError("musyn: d_search needs the 'log' D step (fit_order='auto', "
                                 f"continuous plant, no constant_blocks); got {method!r}")
    return int(d_search)


@dataclass
class _Best:
    """The search's best point so far and its count of evaluations."""

    gamma: float
    x: FloatArray
    n: int


def _feasible(ps: control.StateSpace, nmeas: int, ncon: int, gamma: float) -> bool:
    """Whether ``sb10fd`` gives, at ``gamma``, a well-conditioned internally stabilizing K."""
    a, b, c, d = validate_ss(ps)
    try:
        ak, bk, ck, dk, rcond = slycot.sb10fd(a.shape[0], b.shape[1], c.shape[0], ncon, nmeas,
                                              gamma, a, b, c, d)
    except slycot.exceptions.SlycotError:
        return False
    if np.min(rcond) < _RCOND_MIN or not (np.all(np.isfinite(ak)) and np.all(np.isfinite(ck))):
        return False
    cl = ps.lft(control.StateSpace(ak, bk, ck, dk), nu=ncon, ny=nmeas)
    return bool(cl.nstates == 0 or np.max(np.linalg.eigvals(cl.A).real) < 0.0)


def _gamma_opt(ps: control.StateSpace, nmeas: int, ncon: int, ref: float) -> float:
    """The H-inf optimum of ``ps`` bracketed from ``ref`` and bisected to ``_RTOL``.

    Values far above ``ref`` only need to be worse: ``(1 + 2 (_UP - 1)) ref`` when even
    ``_UP ref`` is infeasible.
    """
    if _feasible(ps, nmeas, ncon, ref):
        hi, lo = ref, _DOWN * ref
        while _feasible(ps, nmeas, ncon, lo):
            hi, lo = lo, _DOWN * lo
    else:
        lo, hi = ref, _UP * ref
        if not _feasible(ps, nmeas, ncon, hi):
            return (2.0 * _UP - 1.0) * ref
    while hi / lo - 1.0 > _RTOL:
        mid = math.sqrt(hi * lo)
        if _feasible(ps, nmeas, ncon, mid):
            hi = mid
        else:
            lo = mid
    return hi


def search_scalings(p: control.StateSpace, layout: ChannelLayout, nmeas: int, ncon: int,
                    start: DFit, w: FloatArray, budget: int, ref: float) -> SearchResult:
    """Minimize the H-inf optimum of ``D_x P D_x^-1`` over ``x`` from ``start`` (Nelder-Mead).

    ``w`` [rad/s] sets the parameter box (corner frequencies inside it,
    :func:`controllers.robust.scalings.dfit.bounds`); ``budget`` caps the evaluations;
    ``ref`` is a guess of the optimum at ``start`` (its fitted peak), where brackets begin.
    """
    ncol, npj = start.x.shape
    lb, ub = (np.tile(v, ncol) for v in bounds(start.order, w))
    span = np.where(np.isfinite(ub - lb), ub - lb, 1.0)
    lb, ub = lb + 1e-6 * span, ub - 1e-6 * span

    def to_fit(x: FloatArray) -> DFit:
        return DFit(np.clip(x, lb, ub).reshape(ncol, npj), start.order)

    best = _Best(math.inf, np.clip(start.x.ravel(), lb, ub), 0)

    def objective(x: FloatArray) -> float:
        best.n += 1
        ps, _ = condition(scaled_plant(p, to_systems(to_fit(x)), layout))
        g = _gamma_opt(ps, nmeas, ncon, min(best.gamma, float(ref)))
        if g < best.gamma:
            best.gamma, best.x = g, np.clip(x, lb, ub)
        return g

    x0 = np.clip(start.x.ravel(), lb, ub)
    g0 = objective(x0)
    if budget > 1 and x0.size:
        simplex = np.vstack([x0, x0 + _SIMPLEX_STEP * np.eye(x0.size)])
        scipy.optimize.minimize(objective, x0, method="Nelder-Mead", options={
            "maxfev": budget - 1, "initial_simplex": simplex, "adaptive": True,
            "xatol": 1e-4, "fatol": _RTOL * g0})
    return SearchResult(to_fit(best.x), best.gamma, g0, best.n)
