"""Array type aliases of the robust-control toolkit, defined here once and imported elsewhere."""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
ComplexArray: TypeAlias = NDArray[np.complex128]
IntArray: TypeAlias = NDArray[np.int_]
BoolArray: TypeAlias = NDArray[np.bool_]

__all__ = ["BoolArray", "ComplexArray", "FloatArray", "IntArray"]
