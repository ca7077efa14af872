"""Batched frequency responses of state-space systems on a frequency grid.

``freqresp_batch`` evaluates ``G(s) = C (s I - A)^{-1} B + D`` at every grid point at once:

* when ``A`` is diagonalizable with a well-conditioned eigenvector matrix ``V``
  (``cond(V) <= _DEFAULT_EIG_COND``), ``G(s) = (C V) diag(1 / (s - lambda)) (V^{-1} B) + D``,
  one ``einsum`` over all frequencies;
* otherwise ``A`` is reduced once to upper Hessenberg form ``A = Q H Q^T`` and the shifted
  systems ``(s I - H) X = Q^T B`` are solved in one batched LAPACK call.

Continuous systems use ``s = j omega``, discrete ones ``z = exp(j omega dt)``.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.errors import RobustControlError

__all__ = ["default_grid", "freqresp_batch", "check_omega"]

_DEFAULT_EIG_COND = 1e6  # largest cond(V) for which the modal evaluation is trusted
_DEFAULT_DECADES = 2.0  # default_grid: decades beyond the slowest and fastest dynamics
_DEFAULT_NFREQ = 200


def check_omega(omega: ArrayLike, dt: float | None = None) -> FloatArray:
    """Validate a frequency grid: 1-D, finite, strictly positive [rad/s].

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s]. ``omega = 0`` is refused (integrators make it singular).
    dt : float, optional
        Sample time [s] of a discrete system; frequencies must then be ``<= pi / dt``.

    Returns
    -------
    ndarray, shape (nfreq,)
        The grid as a float array.

    """
    w = np.asarray(omega, dtype=float)
    if w.ndim == 0:
        w = w.reshape(1)
    if w.ndim != 1 or w.size == 0:
        raise RobustControlError(f"omega must be a non-empty 1-D grid, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        bad = w[~(np.isfinite(w) & (w > 0.0))]
        raise RobustControlError(
            f"omega must be finite and > 0 rad/s (leave 0 out of grids), got {bad[:5].tolist()}"
        )
    if dt is not None and np.any(w > np.pi / dt * (1 + 1e-12)):
        raise RobustControlError(
            f"omega must be <= pi/dt = {np.pi / dt:.6g} rad/s for dt = {dt} s, "
            f"got max {w.max():.6g}"
        )
    return w


def _sample_time(sys: control.StateSpace) -> float | None:
    dt = sys.dt
    if dt is None or dt is False or dt == 0:
        return None
    if dt is True:
        return 1.0
    return float(dt)


def freqresp_batch(sys: control.StateSpace, omega: ArrayLike) -> ComplexArray:
    """Frequency response of ``sys`` at every frequency of ``omega``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous (``dt = 0``) or discrete (``dt > 0``, or ``True`` read as 1 s) system.
    omega : array_like, shape (nfreq,)
        Frequencies [rad/s], finite and > 0 (and <= pi/dt when discrete).

    Returns
    -------
    ndarray of complex, shape (nfreq, p, m)
        ``G(j omega_k)`` (or ``G(exp(j omega_k dt))``) for outputs p and inputs m.

    """
    if not isinstance(sys, control.StateSpace):
        raise RobustControlError(
            f"freqresp_batch needs a control.StateSpace, got {type(sys).__name__}"
        )
    dt = _sample_time(sys)
    w = check_omega(omega, dt)
    a, b, c, d = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))
    p, m = d.shape
    s = np.exp(1j * w * dt) if dt is not None else 1j * w
    out = np.broadcast_to(d.astype(complex), (w.size, p, m)).copy()
    n = a.shape[0]
    if n == 0:
        return out
    lam, v = np.linalg.eig(a)
    if np.linalg.cond(v) <= _DEFAULT_EIG_COND:
        cv = c @ v
        vib = np.linalg.solve(v, b.astype(complex))
        if np.any(np.isclose(s[:, None], lam[None, :], rtol=1e-14, atol=1e-300)):
            raise RobustControlError("a grid frequency coincides with a pole of the system")
        out += np.einsum("pn,kn,nm->kpm", cv, 1.0 / (s[:, None] - lam[None, :]), vib)
        return out
    h, q = scipy.linalg.hessenberg(a, calc_q=True)
    shifted = s[:, None, None] * np.eye(n) - h[None, :, :]
    try:
        x = np.linalg.solve(shifted, np.broadcast_to((q.T @ b).astype(complex), (w.size, n, m)))
    except np.linalg.LinAlgError as exc:
        raise RobustControlError("a grid frequency coincides with a pole of the system") from exc
    out += np.einsum("pn,knm->kpm", c @ q, x)
    return out


def default_grid(
    sys: control.StateSpace,
    n: int = _DEFAULT_NFREQ,
    *,
    decades: float = _DEFAULT_DECADES,
) -> FloatArray:
    """A log-spaced grid around the magnitudes of the system's poles [rad/s].

    Parameters
    ----------
    sys : control.StateSpace
        The system whose dynamics set the range.
    n : int
        Number of grid points (>= 2).
    decades : float
        How many decades below the slowest and above the fastest nonzero pole the
        grid extends.

    Returns
    -------
    ndarray, shape (n,)
        Strictly positive frequencies; capped at ``0.999 pi / dt`` for discrete systems.

    """
    if int(n) != n or n < 2:
        raise RobustControlError(f"default_grid needs n >= 2 points, got {n!r}")
    if decades <= 0 or not np.isfinite(decades):
        raise RobustControlError(f"decades must be finite and > 0, got {decades!r}")
    dt = _sample_time(sys)
    a = np.asarray(sys.A, dtype=float)
    roots = np.linalg.eigvals(a) if a.size else np.zeros(0)
    if dt is not None:
        roots = np.log(roots[np.abs(roots) > 0].astype(complex)) / dt
    mags = np.abs(roots)
    mags = mags[(mags > 1e-12) & np.isfinite(mags)]
    lo, hi = (float(mags.min()), float(mags.max())) if mags.size else (1.0, 1.0)
    w_lo, w_hi = lo * 10.0**-decades, hi * 10.0**decades
    if dt is not None:
        w_hi = min(w_hi, 0.999 * np.pi / dt)
        w_lo = min(w_lo, w_hi / 10.0)
    return np.logspace(np.log10(w_lo), np.log10(w_hi), int(n))
