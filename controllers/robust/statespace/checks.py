"""Basic checks of state-space systems: time base, shapes and finiteness, poles, stability.

Every SLICOT call of the toolkit goes through :func:`validate_ss` first (see
:mod:`controllers.robust.statespace.hygiene`); :mod:`controllers.robust.statespace.hygiene`
re-exports these names.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.errors import RobustControlError

__all__ = ["is_discrete", "is_stable", "poles", "same_time", "validate_ss"]


def is_discrete(sys: control.StateSpace) -> bool:
    """Return True when ``sys`` is a discrete-time system (``dt`` is True or > 0)."""
    dt = sys.dt
    return dt is True or (dt is not None and not isinstance(dt, bool) and float(dt) > 0)


def validate_ss(
    sys: object, name: str = "system"
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Check that ``sys`` is a finite, consistently shaped ``control.StateSpace``.

    Parameters
    ----------
    sys : control.StateSpace
        System to check.
    name : str
        Name used in error messages.

    Returns
    -------
    A, B, C, D : ndarray
        Contiguous float64 copies, shapes ``(n, n)``, ``(n, m)``, ``(p, n)``, ``(p, m)``.

    Raises
    ------
    RobustControlError
        If ``sys`` is not a StateSpace, has inconsistent shapes, or holds NaN/inf.

    """
    if not isinstance(sys, control.StateSpace):
        raise RobustControlError(
            f"{name}: expected a control.StateSpace, got {type(sys).__name__}"
        )
    mats = []
    for label, mat in zip("ABCD", (sys.A, sys.B, sys.C, sys.D), strict=True):
        arr = np.array(mat, dtype=float, order="F", copy=True)
        if arr.ndim != 2:
            raise RobustControlError(f"{name}: {label} must be 2-D, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise RobustControlError(f"{name}: {label} contains NaN or inf")
        mats.append(arr)
    a, b, c, d = mats
    n, m, p = a.shape[0], d.shape[1], d.shape[0]
    expected = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m)}
    for label, arr in zip("ABCD", mats, strict=True):
        if arr.shape != expected[label]:
            raise RobustControlError(
                f"{name}: {label} has shape {arr.shape}, expected {expected[label]} "
                f"for n={n} states, m={m} inputs, p={p} outputs"
            )
    return a, b, c, d


def same_time(
    template: control.StateSpace, a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike
) -> control.StateSpace:
    """Build a StateSpace with the time base of ``template``."""
    if is_discrete(template):
        return control.StateSpace(a, b, c, d, template.dt)
    return control.StateSpace(a, b, c, d)


def poles(sys: control.StateSpace) -> ComplexArray:
    """Eigenvalues of ``sys.A`` (LAPACK ``geev`` with balancing)."""
    a, _, _, _ = validate_ss(sys)
    if a.shape[0] == 0:
        return np.zeros(0, dtype=complex)
    return np.asarray(sla.eigvals(a), dtype=complex)


def is_stable(sys: control.StateSpace, margin: float = 0.0) -> bool:
    """Strict stability test.

    Parameters
    ----------
    sys : control.StateSpace
        System to test; balance and minimize badly scaled realizations first
        (:func:`balance_minimize`), otherwise rounding can move poles across the boundary.
    margin : float
        Required distance from the boundary: ``Re(p) < -margin`` [rad/s] in continuous
        time, ``|p| < 1 - margin`` in discrete time.

    Returns
    -------
    bool
        True when every pole lies strictly inside the stability region.

    """
    eig = poles(sys)
    if eig.size == 0:
        return True
    if is_discrete(sys):
        return bool(np.max(np.abs(eig)) < 1.0 - margin)
    return bool(np.max(eig.real) < -margin)
