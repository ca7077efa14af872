"""Mu upper bound with full D and G scalings: one LMI per frequency (cvxpy with Clarabel).

For ``Delta`` with repeated scalar blocks AB13MD sees independent scalars (a diagonal D and
G per repeated block, :mod:`controllers.robust.structure.block_structure`), which is conservative.
Here the scalings commute with the true structure (Fan, Tits & Doyle 1991; Young, Newlin & Doyle):

* real scalar ``delta I_k``: a full Hermitian ``D_i > 0`` and a full Hermitian ``G_i``;
* complex scalar ``delta I_k``: a full Hermitian ``D_i > 0``, ``G_i = 0``;
* full block (padded square): ``D_i = d_i I``, ``G_i = 0``;

and ``mu(M) <= beta`` whenever ``M^H D M + j (G M - M^H G) - beta^2 D <= 0``. The smallest
such ``beta`` is found by bisection between a lower bound and the split (AB13MD) bound, one
SDP feasibility problem per step (``beta^2`` a cvxpy Parameter: the problem is compiled once
per frequency). Every reported bound is certified from the solver's own ``(D, G)``:
``beta^2 = lambda_max(D^-1/2 (M^H D M + j (G M - M^H G)) D^-1/2)``, so solver inaccuracy can
only cost tightness, never validity. Used by :func:`controllers.robust.mu.mussv.mussv`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["certified_bound", "full_upper_bounds"]

_BISECT_TOL = 1e-4  # relative width at which the bisection on beta stops
_MAX_STEPS = 30  # SDP solves per frequency at most
_D_FLOOR = 1.0  # D >= I normalizes the homogeneous LMI


def certified_bound(m: ComplexArray, d: ComplexArray, g: ComplexArray) -> float:
    """The ``beta`` that ``(D, G)`` certify for ``M``: ``mu(M) <= beta`` (inf if D is not > 0).

    ``beta^2 = max(0, lambda_max(D^-1/2 (M^H D M + j (G M - M^H G)) D^-1/2))``.
    """
    d = 0.5 * (d + d.conj().T)
    g = 0.5 * (g + g.conj().T)
    try:
        lo = np.linalg.cholesky(d)
    except np.linalg.LinAlgError:
        return float("inf")
    mh = m.conj().T
    h = mh @ d @ m + 1j * (g @ m - mh @ g)
    li = sla.solve_triangular(lo, np.eye(d.shape[0]), lower=True)
    s = li @ h @ li.conj().T
    top = float(np.max(np.linalg.eigvalsh(0.5 * (s + s.conj().T))))
    return float(np.sqrt(max(top, 0.0)))


class _FrequencyLMI:
    """The LMI of one padded matrix ``M``, compiled once; ``beta^2`` is a Parameter."""

    def __init__(self, m: ComplexArray, structure: BlockStructure) -> None:
        n = m.shape[0]
        self.beta2 = cp.Parameter(nonneg=True)
        d_parts: list[Any] = []  # cvxpy expressions, or constant arrays
        g_parts: list[Any] = []
        cons: list[cp.Constraint] = []
        for b in structure.blocks:
            k = b.size
            if b.is_scalar:
                dk = cp.Variable((k, k), hermitian=True)
                cons.append(dk >> _D_FLOOR * np.eye(k))
                gk = cp.Variable((k, k), hermitian=True) if b.kind == "real" else None
            else:
                dv = cp.Variable(nonneg=True)
                cons.append(dv >= _D_FLOOR)
                dk = dv * np.eye(k)
                gk = None
            d_parts.append(dk)
            g_parts.append(gk if gk is not None else np.zeros((k, k)))
        self.d_parts, self.g_parts = d_parts, g_parts
        dmat = _blkdiag(d_parts, n)
        gmat = _blkdiag(g_parts, n)
        mh = m.conj().T
        lmi = mh @ dmat @ m + 1j * (gmat @ m - mh @ gmat) - self.beta2 * dmat
        cons.append(cp.hermitian_wrap(lmi) << 0)
        self.dmat, self.gmat = dmat, gmat
        self.problem = cp.Problem(cp.Minimize(0), cons)

    def solve(self, beta: float) -> tuple[ComplexArray, ComplexArray] | None:
        """``(D, G)`` feasible at ``beta`` (None when the solver finds none)."""
        self.beta2.value = beta**2
        try:
            with warnings.catch_warnings():  # "inaccurate" solutions are certified anyway
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            return None
        if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return None
        d = np.asarray(self.dmat.value, dtype=complex)
        g = np.asarray(self.gmat.value if hasattr(self.gmat, "value") else self.gmat,
                       dtype=complex)
        return d, g


def _blkdiag(parts: Sequence[Any], n: int) -> Any:
    """Block-diagonal cvxpy expression of square parts (expressions or arrays) of size ``n``."""
    sizes = [p.shape[0] for p in parts]
    rows = []
    for i, p in enumerate(parts):
        row = [p if j == i else np.zeros((sizes[i], sizes[j])) for j in range(len(parts))]
        rows.append(row)
    if len(parts) == 1:
        return parts[0] + np.zeros((n, n))
    with warnings.catch_warnings():  # cvxpy warns about nested lists of mixed operands
        warnings.simplefilter("ignore", UserWarning)
        return cp.bmat(rows)


def full_upper_bounds(zpad: ComplexArray, structure: BlockStructure, split: FloatArray,
                      lower: FloatArray) -> tuple[FloatArray, ComplexArray, ComplexArray]:
    """Full-scaling upper bounds and their ``(D, G)`` at every frequency of a padded stack.

    Parameters
    ----------
    zpad : ndarray of complex, shape (nfreq, N, N)
        ``M`` padded by :meth:`BlockStructure.pad`.
    structure : BlockStructure
        The (unsplit) structure.
    split, lower : ndarray, shape (nfreq,)
        The split (AB13MD) upper bound and a lower bound: the bisection's bracket.

    Returns
    -------
    upper : ndarray, shape (nfreq,)
        Certified bounds, each at most the split bound (which is kept where the LMI does
        not improve on it).
    d, g : ndarray of complex, shape (nfreq, N, N)
        The certifying scalings (NaN where the split bound was kept).

    """
    nf, n, _ = zpad.shape
    upper = np.array(split, dtype=float)
    dd = np.full((nf, n, n), np.nan, dtype=complex)
    gg = np.full((nf, n, n), np.nan, dtype=complex)
    for k in range(nf):
        if split[k] <= 0:
            continue
        lmi = _FrequencyLMI(zpad[k], structure)
        lo, hi = max(float(lower[k]), 0.0), float(split[k])
        for _ in range(_MAX_STEPS):
            if hi - lo <= _BISECT_TOL * hi:
                break
            mid = 0.5 * (lo + hi) if lo > 0 else 0.5 * hi
            sol = lmi.solve(mid)
            cert = np.inf if sol is None else certified_bound(zpad[k], *sol)
            if cert < hi:
                hi = cert
                upper[k], dd[k], gg[k] = cert, sol[0], sol[1]  # type: ignore[index]
            if cert > mid * (1 + 10 * _BISECT_TOL):
                lo = mid
    return upper, dd, gg
