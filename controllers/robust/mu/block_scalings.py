"""Per-block D scalings of a block structure: channels, scaled responses and the best free ones.

:class:`ScalingProblem` holds what the constant-D bound (:mod:`controllers.robust.mu.constant`)
evaluates: ``D N D^-1`` for one positive scaling per BLK row (on the block's ``c_i`` outputs and
``r_i`` inputs of N), its top singular value with the subgradient in ``log d`` of the top
singular pair, and, for fixed constant scalings, the best scalings of the free blocks at every
frequency: a batched golden-section search for one free block, else AB13MD on ``D_c N D_c^-1``
with every constant block merged into one full block (normalized to 1). Real and repeated
scalars are treated as complex blocks with one scaling (valid, possibly conservative).
"""

from __future__ import annotations

import control
import numpy as np
from numpy.typing import ArrayLike

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.mu.convex_search import golden_min
from controllers.robust.mu.upper import upper_bounds
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["REACH", "ScalingProblem", "scaled_system"]

#: Largest |log d| a search goes from its start (a scaling ratio of 1e13).
REACH = 30.0
_GOLDEN_STEPS = 48  # the interval 2 REACH shrinks to 6e-9 in log d


class ScalingProblem:
    """The channels of each block, the merged structure of the inner bound, and evaluations."""

    def __init__(self, structure: BlockStructure, constant: tuple[int, ...]) -> None:
        self.structure, self.nb = structure, structure.nblocks
        sizes_out = [b.cols for b in structure.blocks]
        sizes_in = [b.rows for b in structure.blocks]
        self.own_out = np.repeat(np.arange(self.nb), sizes_out)
        self.own_in = np.repeat(np.arange(self.nb), sizes_in)
        self.hot_out = (self.own_out[:, None] == np.arange(self.nb)).astype(float)
        self.hot_in = (self.own_in[:, None] == np.arange(self.nb)).astype(float)
        self.ref = constant if constant else (self.nb - 1,)  # merged, normalized to 1
        self.vary = list(constant[:-1])  # the constant scalings searched (the last one is 1)
        self.free = [i for i in range(self.nb) if i not in self.ref]
        self.perm_out = np.concatenate([np.flatnonzero(self.own_out == i) for i in self.free]
                                       + [np.flatnonzero(np.isin(self.own_out, self.ref))])
        self.perm_in = np.concatenate([np.flatnonzero(self.own_in == i) for i in self.free]
                                      + [np.flatnonzero(np.isin(self.own_in, self.ref))])
        rows = [_complex_row(structure.blocks[i].rows, structure.blocks[i].cols,
                             structure.blocks[i].is_scalar) for i in self.free]
        r_ref = sum(sizes_in[i] for i in self.ref)
        c_ref = sum(sizes_out[i] for i in self.ref)
        self.merged = BlockStructure.from_blk(rows + [_complex_row(r_ref, c_ref, False)])

    def scalings(self, xv: FloatArray, xf: FloatArray) -> FloatArray:
        """``(nf, nblocks)`` scalings: searched constants ``exp(xv)``, free ``exp(xf)``, ref 1."""
        d = np.ones((xf.shape[0], self.nb))
        d[:, self.vary] = np.exp(xv)
        d[:, self.free] = np.exp(xf)
        return d

    def scaled(self, stack: ComplexArray, d: FloatArray) -> ComplexArray:
        """``D N D^-1`` at every frequency for per-block scalings ``d``."""
        return d[:, self.own_out][:, :, None] * stack / d[:, self.own_in][:, None, :]

    def sigma(self, stack: ComplexArray, d: FloatArray) -> FloatArray:
        """``sigma_max(D N D^-1)`` at every frequency."""
        sv = np.linalg.svd(self.scaled(stack, d), compute_uv=False)
        return np.asarray(sv[:, 0], dtype=float)

    def cuts(self, stack: ComplexArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``log sigma_max`` and its gradient in ``log d`` per block, ``(nf,)`` and ``(nf, nb)``.

        The gradient of the top singular pair ``(u, v)`` is a subgradient of the convex
        ``log sigma_max`` (every top pair gives one when it is repeated).
        """
        u, sv, vh = np.linalg.svd(self.scaled(stack, d))
        top = np.maximum(sv[:, 0], np.finfo(float).tiny)
        grad = np.abs(u[:, :, 0]) ** 2 @ self.hot_out - np.abs(vh[:, 0, :]) ** 2 @ self.hot_in
        return np.log(top), grad

    def inner(self, stack: ComplexArray, xv: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Best free log-scalings per frequency for the constants ``xv``, and the bound there."""
        if not self.free:
            d = self.scalings(xv, np.zeros((stack.shape[0], 0)))
            return self.sigma(stack, d), np.zeros((stack.shape[0], 0))
        pre = self.scaled(stack, self.scalings(xv, np.zeros((stack.shape[0], len(self.free)))))
        if len(self.free) == 1:
            return self._golden(pre)
        sub = pre[:, self.perm_out[:, None], self.perm_in[None, :]]
        upper, dm, _, _ = upper_bounds(self.merged.pad(sub), self.merged, warm_start=True)
        return upper, np.log(dm[:, :-1])


    def _golden(self, pre: ComplexArray) -> tuple[FloatArray, FloatArray]:
        """One free block: golden-section search of its log-scaling, all frequencies at once."""
        out, inn = self.own_out == self.free[0], self.own_in == self.free[0]

        def f(x: FloatArray) -> FloatArray:
            left = np.where(out[None, :], np.exp(x)[:, None], 1.0)
            right = np.where(inn[None, :], np.exp(-x)[:, None], 1.0)
            sv = np.linalg.svd(left[:, :, None] * pre * right[:, None, :], compute_uv=False)
            return np.asarray(sv[:, 0], dtype=float)

        full = np.full(pre.shape[0], REACH)
        x, value = golden_min(f, -full, full, _GOLDEN_STEPS)
        return value, x[:, None]


def _complex_row(rows: int, cols: int, scalar: bool) -> list[int]:
    """The BLK row of a complex block with one scaling: ``[1, 0]`` or a full ``[r, c]``."""
    return [1, 0] if scalar and rows == 1 else [rows, cols]


def scaled_system(n: control.StateSpace, blk: BlockStructure | ArrayLike,
                  d: ArrayLike) -> control.StateSpace:
    """``D_out N D_in^-1`` for constant per-block scalings ``d`` (shape ``(nblocks,)``)."""
    structure = BlockStructure.from_blk(blk)  # type: ignore[arg-type]
    structure.check_m_shape((n.noutputs, n.ninputs))
    prob = ScalingProblem(structure, ())
    dv = np.asarray(d, dtype=float).reshape(-1)
    left, right = dv[prob.own_out], 1.0 / dv[prob.own_in]
    return control.ss(n.A, np.asarray(n.B) * right[None, :], left[:, None] * np.asarray(n.C),
                      left[:, None] * np.asarray(n.D) * right[None, :], n.dt)
