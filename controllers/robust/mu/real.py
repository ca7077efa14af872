"""Lower bound of mu for all-real structures by an exhaustive vertex and edge (gain) search.

The power iteration of :mod:`controllers.robust.mu.lower` often finds nothing for real
scalars: for a complex ``M`` no vertex ``Q = diag(+-1)`` makes ``M Q`` have a real eigenvalue.
For non-repeated real scalars ``det(I - t M Q)`` is multi-affine in the entries of ``Q``, and
the smallest destabilizing Delta lies on an edge of the cube (de Gaston & Safonov 1988): all
scalars at ``+-t`` but one, ``t s`` with ``|s| <= 1``. On an edge, with ``Q_0`` the vertex pattern
with a 0 at the free entry and ``Q_1`` with a 1 there,

``det(I - t M Q(s)) = alpha(t) + s beta(t)``, ``alpha = det(I - t M Q_0)``,
``beta = det(I - t M Q_1) - alpha``,

so the loop is singular at the gain ``t`` where ``s(t) = -alpha / beta`` is real with
``|s| <= 1``. The search scans ``t`` upward from ``1 / upper`` on every edge at once, brackets the
first sign change of ``Im s`` and bisects it; vertices are checked by the real eigenvalues of
``M Q``. Repeated real blocks are searched at their vertices only (``det`` is then not affine
in the block). Every returned ``Delta = t Q(s)`` has ``det(I - M Delta) = 0`` to rounding and
``||Delta|| = t``, so ``lower = 1 / t``.
"""

from __future__ import annotations

import itertools

import numpy as np

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["MAX_EDGE_BLOCKS", "real_search"]

MAX_EDGE_BLOCKS = 8  # exhaustive edges up to this many real blocks (n 2^(n-1) edges)
_T_SPAN = 1e3  # gains scanned: from 1 / upper to _T_SPAN / upper
_T_POINTS = 240
_BISECT = 60
_REAL_EIG_TOL = 1e-9


def _vertices(nb: int) -> FloatArray:
    """All sign patterns of ``nb`` blocks, shape (2^nb, nb)."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=nb)))


def _vertex_best(m: ComplexArray, owner: np.ndarray, nb: int) -> tuple[float, FloatArray]:
    """Largest ``|lambda|`` over real eigenvalues of ``M Q`` at the vertices, and its ``Q``.

    Returns ``(0, zeros)`` when no vertex has a real eigenvalue.
    """
    signs = _vertices(nb)
    q = signs[:, owner]
    lam = np.linalg.eigvals(m[None] * q[:, None, :])
    real = np.abs(lam.imag) <= _REAL_EIG_TOL * np.maximum(np.abs(lam), 1e-300)
    mag = np.where(real & (np.abs(lam) > 0), np.abs(lam), 0.0)
    i, j = np.unravel_index(int(np.argmax(mag)), mag.shape)
    if mag[i, j] <= 0:
        return 0.0, np.zeros(owner.size)
    sign = 1.0 if lam[i, j].real > 0 else -1.0
    return float(mag[i, j]), sign * q[i] / float(mag[i, j])  # Delta diagonal: Q / lambda


def _edge_s(m: ComplexArray, q0: FloatArray, e: FloatArray, t: FloatArray) -> ComplexArray:
    """``s(t) = -alpha / beta`` for edges ``(q0, e)`` (shape (E, n)) at gains ``t`` (E, T)."""
    n = m.shape[0]
    eye = np.eye(n)
    a0 = eye - t[..., None, None] * (m[None, None] * q0[:, None, None, :])
    a1 = eye - t[..., None, None] * (m[None, None] * (q0 + e)[:, None, None, :])
    alpha = np.linalg.det(a0)
    beta = np.linalg.det(a1) - alpha
    return -alpha / np.where(np.abs(beta) > 0, beta, 1e-300)


def _edge_best(m: ComplexArray, upper: float) -> tuple[float, FloatArray]:
    """Smallest edge gain ``t`` (returned as ``1 / t``) and its ``Delta`` diagonal (0: none)."""
    n = m.shape[0]
    signs = _vertices(n - 1)
    q0s, es = [], []
    for j in range(n):
        q0 = np.insert(signs, j, 0.0, axis=1)
        q0s.append(q0)
        es.append(np.tile(np.eye(n)[j], (signs.shape[0], 1)))
    q0, e = np.concatenate(q0s), np.concatenate(es)
    grid = np.geomspace(1.0, _T_SPAN, _T_POINTS) / upper
    s = _edge_s(m, q0, e, np.broadcast_to(grid, (q0.shape[0], grid.size)))
    im = s.imag
    cross = (np.sign(im[:, :-1]) != np.sign(im[:, 1:])) & (np.abs(s.real[:, :-1]) <= 1.5)
    if not cross.any():
        return 0.0, np.zeros(n)
    first = np.where(cross.any(axis=1), np.argmax(cross, axis=1), -1)
    rows = np.flatnonzero(first >= 0)
    lo, hi = grid[first[rows]], grid[first[rows] + 1]
    f_lo = _edge_s(m, q0[rows], e[rows], lo[:, None])[:, 0].imag
    for _ in range(_BISECT):
        mid = 0.5 * (lo + hi)
        f_mid = _edge_s(m, q0[rows], e[rows], mid[:, None])[:, 0].imag
        left = np.sign(f_mid) == np.sign(f_lo)
        lo, f_lo = np.where(left, mid, lo), np.where(left, f_mid, f_lo)
        hi = np.where(left, hi, mid)
    t = 0.5 * (lo + hi)
    sv = _edge_s(m, q0[rows], e[rows], t[:, None])[:, 0]
    ok = (np.abs(sv.real) <= 1.0) & (np.abs(sv.imag) <= 1e-8 * np.maximum(1.0, np.abs(sv)))
    if not ok.any():
        return 0.0, np.zeros(n)
    k = int(np.argmin(np.where(ok, t, np.inf)))
    diag = t[k] * (q0[rows[k]] + sv[k].real * e[rows[k]])
    return float(1.0 / t[k]), diag


def real_search(zpad: ComplexArray, structure: BlockStructure,
                upper: FloatArray) -> tuple[FloatArray, ComplexArray]:
    """Certified lower bounds and real ``Delta`` (padded, diagonal) at every frequency.

    Parameters
    ----------
    zpad : ndarray of complex, shape (nfreq, N, N)
        ``M`` (all blocks real scalars: no padding).
    structure : BlockStructure
        All-real structure.
    upper : ndarray, shape (nfreq,)
        Upper bounds: the edge scan starts at the gain ``1 / upper``.

    Returns
    -------
    lower : ndarray, shape (nfreq,)
        0 where nothing was found.
    delta : ndarray of complex, shape (nfreq, N, N)

    """
    nf, n, _ = zpad.shape
    sizes = np.array([b.size for b in structure.blocks])
    owner = np.repeat(np.arange(sizes.size), sizes)
    edges = bool(np.all(sizes == 1)) and sizes.size <= MAX_EDGE_BLOCKS
    low = np.zeros(nf)
    delta = np.zeros_like(zpad)
    for k in range(nf):
        best, diag = _vertex_best(zpad[k], owner, sizes.size)
        if edges and upper[k] > 0:
            cand, cdiag = _edge_best(zpad[k], float(upper[k]))
            if cand > best:
                best, diag = cand, cdiag
        low[k] = best
        delta[k] = np.diag(diag.astype(complex))
    return low, delta
