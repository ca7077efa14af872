"""Block structures of the uncertainty Delta, in MATLAB's ``mussv`` BLK convention.

Each row of a BLK array describes one diagonal block of ``Delta = blkdiag(Delta_1, ...)``:

============  =====================================================================
row           block
============  =====================================================================
``[-1, 0]``   a real scalar ``delta * I_1``
``[1, 0]``    a complex scalar ``delta * I_1``
``[-k, 0]``   a real scalar repeated ``k`` times, ``delta * I_k`` (``k >= 2``)
``[k, 0]``    a complex scalar repeated ``k`` times, ``delta * I_k`` (``k >= 2``)
``[r, c]``    a full complex ``r``-by-``c`` block (``r, c >= 1``; ``[1, 1]`` is a
              complex scalar)
============  =====================================================================

Dimensions follow MATLAB's ``mussv`` documentation: for a full block ``[r, c]`` the block
``Delta_i`` is ``r``-by-``c``, so ``Delta`` is ``(sum r_i)``-by-``(sum c_i)`` and the matrix
``M`` in ``det(I - M Delta)`` is ``(sum c_i)``-by-``(sum r_i)`` (a scalar block counts as
``r_i = c_i = k``). MATLAB answers a mismatch with "The dimensions of matrix are incompatible
with the BLK dimensions"; we raise :class:`~controllers.robust.errors.RobustControlError`.

SLICOT's AB13MD accepts only square blocks: real scalars of size 1 and complex ``n``-by-``n``
blocks. :meth:`BlockStructure.ab13md_structure` maps our structure onto it:

* a non-square full block ``[r, c]`` is padded with zero rows/columns of ``M`` to a square
  ``max(r, c)`` block. This is exact for mu: ``det(I - M_pad Delta_pad)`` only sees the
  leading ``r``-by-``c`` part of ``Delta_pad``;
* a repeated scalar ``[+-k, 0]`` is split into ``k`` independent scalars. The split set
  contains the repeated one, so the AB13MD bound stays a valid upper bound but may be
  conservative (the D scaling is diagonal instead of a full ``k``-by-``k`` matrix, and the
  G scaling likewise). Lower bounds are always computed on the true (repeated) structure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controllers.robust._types import ComplexArray, IntArray
from controllers.robust.errors import RobustControlError
from controllers.robust.structure.block import Block, BlockKind, parse_row

__all__ = ["Block", "BlockKind", "BlockStructure"]


@dataclass(frozen=True)
class BlockStructure:
    """A validated block-diagonal uncertainty structure (see the module docstring).

    Build it with :meth:`from_blk`. All index arrays are read-only.
    """

    blocks: tuple[Block, ...]

    def __post_init__(self) -> None:
        if not self.blocks:
            raise RobustControlError("a block structure needs at least one block, got none")

    @classmethod
    def from_blk(cls, blk: BlockStructure | Sequence[Sequence[int]] | IntArray) -> BlockStructure:
        """Parse a MATLAB-style BLK array (``nblocks`` rows of ``[n, m]``).

        Raises
        ------
        RobustControlError
            When a row is not two integers or encodes no valid block.

        """
        if isinstance(blk, BlockStructure):
            return blk
        arr = np.asarray(blk, dtype=object)
        if arr.ndim == 1 and arr.size == 2 and not isinstance(arr[0], (list, tuple, np.ndarray)):
            arr = arr.reshape(1, 2)
        if arr.ndim != 2 or arr.shape[0] == 0:
            raise RobustControlError(
                f"BLK must be a non-empty list of [n, m] rows, got shape {arr.shape}"
            )
        return cls(tuple(parse_row(i, row) for i, row in enumerate(arr)))

    # ----------------------------------------------------------------- dimensions
    @property
    def nblocks(self) -> int:
        """Number of BLK rows."""
        return len(self.blocks)

    @property
    def delta_shape(self) -> tuple[int, int]:
        """Shape of ``Delta``: ``(sum r_i, sum c_i)``."""
        return (sum(b.rows for b in self.blocks), sum(b.cols for b in self.blocks))

    @property
    def m_shape(self) -> tuple[int, int]:
        """Shape ``(outputs, inputs)`` of the matrix ``M``: ``(sum c_i, sum r_i)``."""
        rows, cols = self.delta_shape
        return (cols, rows)

    @property
    def n_padded(self) -> int:
        """Side of the square padded problem handed to AB13MD."""
        return sum(b.size for b in self.blocks)

    @property
    def is_square(self) -> bool:
        """Whether every block is square (no padding needed)."""
        return all(b.rows == b.cols for b in self.blocks)

    @property
    def has_real(self) -> bool:
        """Whether any block is a real scalar."""
        return any(b.kind == "real" for b in self.blocks)

    @property
    def as_blk(self) -> IntArray:
        """The structure as a ``(nblocks, 2)`` BLK integer array."""
        return np.array([b.as_row() for b in self.blocks], dtype=int)

    def check_m_shape(self, shape: tuple[int, ...]) -> None:
        """Raise unless ``shape[-2:]`` equals :attr:`m_shape`."""
        if len(shape) < 2 or tuple(shape[-2:]) != self.m_shape:
            raise RobustControlError(
                f"M must be {self.m_shape[0]}x{self.m_shape[1]} (sum of c_i by sum of r_i) "
                f"for BLK {self.as_blk.tolist()}, got shape {tuple(shape)}"
            )

    # ------------------------------------------------------------- AB13MD mapping
    def ab13md_structure(self) -> tuple[IntArray, IntArray, IntArray]:
        """The (padded, split) structure AB13MD sees.

        Returns
        -------
        nblock, itype : ndarray of int, shape (nscal,)
            AB13MD's NBLOCK (block sizes) and ITYPE (1 real, 2 complex). Repeated scalars
            are split into independent scalars, full blocks padded to ``max(r, c)``.
        owner : ndarray of int, shape (nscal,)
            ``owner[j]`` is the BLK row each AB13MD block comes from.

        """
        nblock: list[int] = []
        itype: list[int] = []
        owner: list[int] = []
        for i, b in enumerate(self.blocks):
            if b.is_scalar:
                nblock += [1] * b.rows
                itype += [1 if b.kind == "real" else 2] * b.rows
                owner += [i] * b.rows
            else:
                nblock.append(b.size)
                itype.append(2)
                owner.append(i)
        return (_ro(np.array(nblock)), _ro(np.array(itype)), _ro(np.array(owner)))

    def padding_indices(self) -> tuple[IntArray, IntArray]:
        """Where ``M``'s rows and columns go in the padded square matrix.

        Returns
        -------
        row_index : ndarray of int, shape (sum c_i,)
            ``M_pad[row_index[:, None], col_index] = M``; other entries of ``M_pad`` are 0.
        col_index : ndarray of int, shape (sum r_i,)

        """
        rows: list[int] = []
        cols: list[int] = []
        offset = 0
        for b in self.blocks:
            rows += range(offset, offset + b.cols)
            cols += range(offset, offset + b.rows)
            offset += b.size
        return _ro(np.array(rows, dtype=int)), _ro(np.array(cols, dtype=int))

    def pad(self, m: ComplexArray) -> ComplexArray:
        """Embed ``M`` (shape ``(..., sum c, sum r)``) in the square padded problem."""
        self.check_m_shape(m.shape)
        if self.is_square:
            return np.asarray(m, dtype=complex)
        n = self.n_padded
        out = np.zeros(m.shape[:-2] + (n, n), dtype=complex)
        ri, ci = self.padding_indices()
        out[..., ri[:, None], ci[None, :]] = m
        return out

    def unpad_delta(self, delta_pad: ComplexArray) -> ComplexArray:
        """Cut the padded ``Delta_pad`` (``(..., N, N)``) back to ``(..., sum r, sum c)``.

        Keeps the leading ``r_i``-by-``c_i`` part of each padded block, which is all that
        ``det(I - M_pad Delta_pad)`` depends on.
        """
        if self.is_square:
            return delta_pad
        ri, ci = self.padding_indices()
        # Delta_pad maps padded rows of M to padded columns: Delta rows follow M's columns.
        return delta_pad[..., ci[:, None], ri[None, :]]

    def delta_from_blocks(self, parts: Sequence[ComplexArray]) -> ComplexArray:
        """Assemble ``Delta = blkdiag(parts)`` with the structure's shapes (one matrix)."""
        if len(parts) != self.nblocks:
            raise RobustControlError(f"expected {self.nblocks} blocks, got {len(parts)}")
        out = np.zeros(self.delta_shape, dtype=complex)
        r0 = c0 = 0
        for i, (b, part) in enumerate(zip(self.blocks, parts, strict=True)):
            part = np.asarray(part, dtype=complex)
            if b.is_scalar and part.ndim == 0:
                part = part * np.eye(b.rows)
            if part.shape != (b.rows, b.cols):
                raise RobustControlError(
                    f"block {i}: expected shape {(b.rows, b.cols)}, got {part.shape}"
                )
            out[r0 : r0 + b.rows, c0 : c0 + b.cols] = part
            r0 += b.rows
            c0 += b.cols
        return out

    def split_delta(self, delta: ComplexArray) -> list[ComplexArray]:
        """The diagonal blocks of one ``Delta`` (shape :attr:`delta_shape`)."""
        if delta.shape != self.delta_shape:
            raise RobustControlError(
                f"Delta must have shape {self.delta_shape}, got {delta.shape}"
            )
        parts = []
        r0 = c0 = 0
        for b in self.blocks:
            parts.append(delta[r0 : r0 + b.rows, c0 : c0 + b.cols])
            r0 += b.rows
            c0 += b.cols
        return parts

    def structure_error(self, delta: ComplexArray) -> float:
        """Largest entry by which ``Delta`` leaves the structure (0 when it respects it).

        Counts off-diagonal-block entries, non-scalar parts of scalar blocks and imaginary
        parts of real scalars.
        """
        err = float(np.max(np.abs(delta - self.delta_from_blocks(self.split_delta(delta)))))
        for b, part in zip(self.blocks, self.split_delta(delta), strict=True):
            if b.is_scalar:
                scalar = part[0, 0]
                err = max(err, float(np.max(np.abs(part - scalar * np.eye(b.rows)))))
                if b.kind == "real":
                    err = max(err, abs(float(np.imag(scalar))))
        return err


def _ro(a: IntArray) -> IntArray:
    a.setflags(write=False)
    return a
