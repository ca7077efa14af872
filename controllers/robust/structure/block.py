"""One diagonal block of Delta and the parser of its MATLAB BLK row.

The BLK convention (``[-k, 0]`` real scalar, ``[k, 0]`` complex scalar, ``[r, c]`` full block)
is tabulated in :mod:`controllers.robust.structure.block_structure`, which re-exports
:class:`Block`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from controllers.robust.errors import RobustControlError

BlockKind = Literal["real", "complex", "full"]

__all__ = ["Block", "BlockKind", "parse_row"]


@dataclass(frozen=True)
class Block:
    """One diagonal block of Delta.

    Attributes
    ----------
    kind : {"real", "complex", "full"}
        ``"real"``/``"complex"``: a (possibly repeated) scalar ``delta * I_k``;
        ``"full"``: a full complex ``rows``-by-``cols`` block.
    rows, cols : int
        Shape of ``Delta_i`` (``rows == cols == k`` for a scalar block).

    """

    kind: BlockKind
    rows: int
    cols: int

    @property
    def is_scalar(self) -> bool:
        """Whether the block is a (possibly repeated) scalar ``delta * I``."""
        return self.kind != "full"

    @property
    def size(self) -> int:
        """Side of the square (padded) block that AB13MD sees."""
        return max(self.rows, self.cols)

    def as_row(self) -> tuple[int, int]:
        """The BLK row that encodes this block."""
        if self.kind == "real":
            return (-self.rows, 0)
        if self.kind == "complex":
            return (self.rows, 0)
        return (self.rows, self.cols)


def parse_row(index: int, row: object) -> Block:
    """The :class:`Block` encoded by BLK row number ``index`` (0-based).

    Raises
    ------
    RobustControlError
        When the row is not two integers or encodes no valid block.

    """
    try:
        values = np.asarray(row, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise RobustControlError(
            f"BLK row {index}: expected two integers [n, m], got {row!r}"
        ) from exc
    if values.size != 2 or not np.all(np.isfinite(values)) or np.any(values != np.round(values)):
        raise RobustControlError(f"BLK row {index}: expected two integers [n, m], got {row!r}")
    n, m = int(values[0]), int(values[1])
    if n == 0:
        raise RobustControlError(f"BLK row {index}: block size must be nonzero, got [{n}, {m}]")
    if m == 0:
        kind: BlockKind = "real" if n < 0 else "complex"
        return Block(kind, abs(n), abs(n))
    if n < 0 or m < 0:
        raise RobustControlError(
            f"BLK row {index}: a full block [r, c] needs r, c >= 1 and a real scalar is "
            f"[-k, 0]; got [{n}, {m}]"
        )
    if n == 1 and m == 1:
        return Block("complex", 1, 1)
    return Block("full", n, m)
