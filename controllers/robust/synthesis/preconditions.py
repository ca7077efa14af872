"""Preconditions of H-infinity synthesis, checked before any SLICOT call.

SLICOT's ``sb10fd``/``sb10dd`` abort or fail obscurely when the standard assumptions are
violated; :func:`check_problem` tests them in Python and says which one failed.
"""

from __future__ import annotations

import numpy as np

from controllers.robust._types import FloatArray
from controllers.robust.errors import RobustControlError

__all__ = ["check_problem"]

_RANK_TOL = 1e-10


def check_problem(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray, nmeas: int,
                  ncon: int, discrete: bool) -> None:
    """Check the SLICOT preconditions that would otherwise abort or fail obscurely.

    Parameters
    ----------
    a, b, c, d : ndarray
        The plant's state-space matrices; inputs ``[w; u]``, outputs ``[z; y]``.
    nmeas, ncon : int
        Number of measurements (last outputs) and controls (last inputs).
    discrete : bool
        Discrete time: unstable modes are ``|lambda| >= 1``, else ``Re lambda >= 0``.

    Raises
    ------
    RobustControlError
        Bad counts, rank-deficient D12/D21, or (A, B2) / (C2, A) not stabilizable/detectable.

    """
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    for label, val in (("nmeas", nmeas), ("ncon", ncon)):
        if not isinstance(val, int | np.integer) or val < 1:
            raise RobustControlError(
                f"hinfsyn_verified: {label} must be a positive int, got {val!r}"
            )
    if n < 1:
        raise RobustControlError("hinfsyn_verified: the plant needs at least one state")
    m1, p1 = m - ncon, p - nmeas
    if not (ncon <= p1 and nmeas <= m1):
        raise RobustControlError(
            f"hinfsyn_verified: need ncon <= outputs - nmeas and nmeas <= inputs - ncon; "
            f"got {m} inputs, {p} outputs, ncon={ncon}, nmeas={nmeas}"
        )
    d12, d21 = d[:p1, m1:], d[p1:, :m1]
    s12 = np.linalg.svd(d12, compute_uv=False)
    s21 = np.linalg.svd(d21, compute_uv=False)
    if s12[-1] <= _RANK_TOL * max(1.0, s12[0]):
        raise RobustControlError(
            f"hinfsyn_verified: D12 ({p1}x{ncon}) must have full column rank (every control "
            f"must be penalized directly); singular values {s12}"
        )
    if s21[-1] <= _RANK_TOL * max(1.0, s21[0]):
        raise RobustControlError(
            f"hinfsyn_verified: D21 ({nmeas}x{m1}) must have full row rank (every "
            f"measurement needs its own noise); singular values {s21}"
        )
    _check_modes(a, b[:, m1:], c[p1:, :], discrete)


def _check_modes(a: FloatArray, b2: FloatArray, c2: FloatArray, discrete: bool) -> None:
    """Raise unless every non-stable mode of ``A`` is controllable from B2 and seen by C2."""
    n = a.shape[0]
    eig = np.linalg.eigvals(a)
    bad = np.abs(eig) >= 1.0 - 1e-12 if discrete else eig.real >= -1e-12
    scale = max(1.0, float(np.linalg.norm(a, 1)))
    for lam in eig[bad]:
        shifted = a - lam * np.eye(n)
        if np.linalg.matrix_rank(np.hstack([shifted, b2]), tol=1e-9 * scale) < n:
            raise RobustControlError(
                f"hinfsyn_verified: (A, B2) is not stabilizable: mode {lam:.4g} is "
                "uncontrollable from the control inputs"
            )
        if np.linalg.matrix_rank(np.vstack([shifted, c2]), tol=1e-9 * scale) < n:
            raise RobustControlError(
                f"hinfsyn_verified: (C2, A) is not detectable: mode {lam:.4g} is "
                "unobservable from the measurements"
            )
