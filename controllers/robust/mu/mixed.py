"""Lower bound of mu for mixed real/complex structures by a vertex (gain) search.

The phase-Newton certificate of :mod:`controllers.robust.mu.lower` often stops far below the
upper bound when real blocks are present. Here every vertex ``Q = diag(+-1)`` of the real
blocks is tried at gain ``t``: with the real part fixed at ``Delta_R = t Q`` the complex blocks
see

``M_C(t) = M_CC + M_CR t Q (I - t M_RR Q)^-1 M_RC``,

and the loop is singular as soon as a complex ``Delta_C`` of norm ``<= t`` makes
``I - M_C(t) Delta_C`` singular, i.e. when the certified complex lower bound of ``M_C(t)``
reaches ``1 / t``. The smallest such ``t`` over the vertices is found by bisection (all vertices
at once, the complex bound from the power iteration), and
``Delta = blkdiag(t Q, Delta_C)`` has ``det(I - M Delta) = det(I - t M_RR Q) det(I - M_C
Delta_C) = 0`` and ``||Delta|| = t``: ``lower = 1 / t``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.structure.block import Block
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["MAX_VERTEX_BLOCKS", "mixed_vertex_search"]

MAX_VERTEX_BLOCKS = 8  # real blocks searched exhaustively (2^n vertices)
_BISECT = 20


def _split(structure: BlockStructure) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                               BlockStructure]:
    """Padded coordinates of the real and complex blocks, real-block owner, complex part."""
    sizes = np.array([b.size for b in structure.blocks])
    owner = np.repeat(np.arange(sizes.size), sizes)
    real_blocks = [i for i, b in enumerate(structure.blocks) if b.kind == "real"]
    is_real = np.isin(owner, real_blocks)
    ridx, cidx = np.flatnonzero(is_real), np.flatnonzero(~is_real)
    rowner = np.searchsorted(real_blocks, owner[ridx])
    cplx = BlockStructure(tuple(_square(b) for b in structure.blocks if b.kind != "real"))
    return ridx, cidx, rowner, cplx


def _square(b: Block) -> Block:
    """The padded square version of a block (``M`` is already padded)."""
    return b if b.rows == b.cols else Block("full", b.size, b.size)


LowerFn = Callable[[ComplexArray, BlockStructure], tuple[FloatArray, ComplexArray]]


def mixed_vertex_search(zpad: ComplexArray, structure: BlockStructure, upper: FloatArray,
                        lower_fn: LowerFn) -> tuple[FloatArray, ComplexArray]:
    """Certified lower bounds and padded Delta at every frequency (0 where none found).

    ``lower_fn(stack, structure) -> (lower, delta)`` is the complex lower bound (the power
    iteration of :func:`controllers.robust.mu.lower.lower_bound`); ``upper`` starts the gain
    scan at ``1 / upper``.
    """
    ridx, cidx, rowner, cplx = _split(structure)
    nr = int(rowner.max()) + 1
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=nr)))[:, rowner]  # (V, R)
    nf, n, _ = zpad.shape
    low, delta = np.zeros(nf), np.zeros_like(zpad)
    for k in range(nf):
        if upper[k] > 0:
            found = _search_one(_Parts(zpad[k], ridx, cidx, signs, cplx, lower_fn),
                                float(upper[k]))
            if found is not None:
                low[k], delta[k] = found
    return low, delta


class _Parts:
    """One frequency's matrix split into real (R) and complex (C) coordinates."""

    def __init__(self, m: ComplexArray, ridx: np.ndarray, cidx: np.ndarray, signs: FloatArray,
                 cplx: BlockStructure, lower_fn: LowerFn) -> None:
        self.m, self.ridx, self.cidx, self.signs = m, ridx, cidx, signs
        self.cplx, self.lower_fn = cplx, lower_fn
        self.mrr, self.mrc = m[np.ix_(ridx, ridx)], m[np.ix_(ridx, cidx)]
        self.mcr, self.mcc = m[np.ix_(cidx, ridx)], m[np.ix_(cidx, cidx)]

    def at(self, t: float) -> tuple[FloatArray, ComplexArray, FloatArray]:
        """Complex lower bounds and Delta_C of ``M_C(t)`` at every vertex, and which are valid.

        Returns ``(lower_c, delta_c, ok)``: ``ok`` where ``t lower_c >= 1`` and the real loop
        ``I - t M_RR Q`` is invertible.
        """
        q = t * self.signs[:, None, :]  # (V, 1, R): scales columns
        inner = np.eye(self.ridx.size) - self.mrr[None] * q
        rhs = np.broadcast_to(self.mrc, (self.signs.shape[0],) + self.mrc.shape)
        mc = self.mcc[None] + (self.mcr[None] * q) @ np.linalg.solve(inner, rhs)
        lo_c, d_c = self.lower_fn(mc, self.cplx)
        ok = (lo_c * t >= 1.0) & (np.abs(np.linalg.det(inner)) > 1e-12)
        return lo_c, d_c, ok


def _search_one(parts: _Parts, upper: float) -> tuple[float, ComplexArray] | None:
    """Smallest destabilizing gain over the vertices at one frequency: ``(1 / t, Delta)``."""
    lo_t, hi_t = 1.0 / upper, None
    for t in lo_t * np.geomspace(1.0, 1e3, 13)[1:]:
        if parts.at(float(t))[2].any():
            hi_t = float(t)
            break
        lo_t = float(t)
    if hi_t is None:
        return None
    for _ in range(_BISECT):
        mid = float(np.sqrt(lo_t * hi_t))
        lo_t, hi_t = (lo_t, mid) if parts.at(mid)[2].any() else (mid, hi_t)
    lo_c, d_c, ok = parts.at(hi_t)
    v = int(np.argmax(np.where(ok, lo_c, -1.0)))
    n = parts.m.shape[0]
    full = np.zeros((n, n), dtype=complex)
    full[parts.ridx, parts.ridx] = hi_t * parts.signs[v]
    full[np.ix_(parts.cidx, parts.cidx)] = d_c[v]
    return 1.0 / hi_t, full
