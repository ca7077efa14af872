"""Multiplicative uncertainty covers, like MATLAB's ``ucover``.

Given a nominal response ``G0(j w)`` and a family ``G_i(j w)`` on a grid, the relative error

* ``side="output"``: ``E_i = (G_i - G0) G0^{-1}``, so ``G_i = (I + E_i) G0``;
* ``side="input"``:  ``E_i = G0^{-1} (G_i - G0)``, so ``G_i = G0 (I + E_i)``;

is bounded per frequency by ``r(w) = max_i sigma_max(E_i(j w))``. A scalar weight
``W(s) = k prod_j (s / z_j + 1) / (s / p_j + 1)`` with ``z_j, p_j > 0`` (stable and minimum
phase by construction) is fitted to ``log r`` by nonlinear least squares, then its gain ``k``
is raised until ``|W(j w)| >= r(w)`` at every grid point, so that every family member lies in
``{(I + W Delta) G0 : ||Delta||_inf <= 1}`` on the grid. Non-square ``G0`` use the
pseudo-inverse (the family must then lie in G0's range for the cover to be exact).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.statespace.freqresp import check_omega

__all__ = ["UcoverResult", "ucover"]

_DEFAULT_ORDER = 2
_COVER_MARGIN = 1.0 + 1e-9  # the weight's magnitude exceeds the data by this factor


@dataclass(frozen=True)
class UcoverResult:
    """A multiplicative uncertainty cover.

    Attributes
    ----------
    weight : control.StateSpace
        Stable, minimum-phase SISO weight ``W(s)``.
    rel_error : ndarray, shape (nfreq,)
        ``r(w) = max_i sigma_max(E_i(j w))`` (dimensionless).
    weight_mag : ndarray, shape (nfreq,)
        ``|W(j w)|`` on the grid; ``>= rel_error`` everywhere.
    omega : ndarray, shape (nfreq,)
        The grid [rad/s].
    order : int
        Number of pole/zero pairs of ``W``.
    side : {"output", "input"}
        Where the multiplicative uncertainty enters.

    """

    weight: control.StateSpace
    rel_error: FloatArray
    weight_mag: FloatArray
    omega: FloatArray
    order: int
    side: str


def _relative_error(g0: ComplexArray, fam: ComplexArray, side: str) -> FloatArray:
    """``r(w) = max_i sigma_max(E_i(j w))``, shape (nfreq,), for ``side`` "output" or "input"."""
    inv = np.linalg.pinv(g0)  # (nfreq, m, p); the true inverse when G0 is square
    diff = fam - g0[None]
    e = diff @ inv[None] if side == "output" else inv[None] @ diff
    return np.max(np.linalg.norm(e, 2, axis=(-2, -1)), axis=0)


def _log_mag(params: FloatArray, omega: FloatArray, order: int) -> FloatArray:
    """``log |W(j omega)|`` for ``params = [log k, log z_1.., log p_1..]`` (omega [rad/s])."""
    logk, lz, lp = params[0], params[1 : 1 + order], params[1 + order :]
    w2 = omega[:, None] ** 2
    num = 0.5 * np.log1p(w2 / np.exp(2 * lz)[None]).sum(axis=1)
    den = 0.5 * np.log1p(w2 / np.exp(2 * lp)[None]).sum(axis=1)
    return logk + num - den


def _weight_ss(logk: float, zeros: FloatArray, poles: FloatArray) -> control.StateSpace:
    """``W(s) = k prod_j (s / z_j + 1) / (s / p_j + 1)`` as a StateSpace (z_j, p_j [rad/s])."""
    num = np.array([1.0])
    den = np.array([1.0])
    for z, p in zip(zeros, poles, strict=True):
        num = np.polymul(num, [1.0 / z, 1.0])
        den = np.polymul(den, [1.0 / p, 1.0])
    return control.ss(control.tf(np.exp(logk) * num, den))


def ucover(
    nominal_resp: ArrayLike,
    family_resp: ArrayLike,
    omega: ArrayLike,
    order: int = _DEFAULT_ORDER,
    *,
    side: Literal["output", "input"] = "output",
) -> UcoverResult:
    """Fit a stable minimum-phase weight covering a family's relative error.

    Parameters
    ----------
    nominal_resp : array_like, shape (nfreq, p, m) or (nfreq,)
        ``G0(j w)``; a 1-D array is read as a SISO response.
    family_resp : array_like, shape (nfam, nfreq, p, m) or (nfam, nfreq)
        The family's responses on the same grid.
    omega : array_like, shape (nfreq,)
        Frequencies [rad/s], finite and > 0.
    order : int
        Pole/zero pairs of the weight (0: a constant).
    side : {"output", "input"}
        Output (``G = (I + W Delta) G0``) or input (``G = G0 (I + W Delta)``) uncertainty.

    Returns
    -------
    UcoverResult

    """
    w, g0, fam = _check_responses(nominal_resp, family_resp, omega, order, side)
    rel = _relative_error(g0, fam, side)
    if np.any(rel <= 0):
        raise RobustControlError("the family's relative error vanishes at some frequency")
    target = np.log(rel)
    order = int(order)
    x = _fit_log_weight(target, w, order)
    x[0] += float(np.max(target - _log_mag(x, w, order))) + np.log(_COVER_MARGIN)
    weight = _weight_ss(float(x[0]), np.exp(x[1 : 1 + order]), np.exp(x[1 + order :]))
    mag = np.exp(_log_mag(x, w, order))
    for arr in (rel, mag, w):
        arr.setflags(write=False)
    return UcoverResult(weight, rel, mag, w, order, side)


def _check_responses(nominal_resp: ArrayLike, family_resp: ArrayLike, omega: ArrayLike,
                     order: int, side: str) -> tuple[FloatArray, ComplexArray, ComplexArray]:
    """Validated ``(omega, G0, family)``: shapes (nfreq,), (nfreq, p, m), (nfam, nfreq, p, m)."""
    w = check_omega(omega).copy()
    g0 = np.asarray(nominal_resp, dtype=complex)
    fam = np.asarray(family_resp, dtype=complex)
    if g0.ndim == 1:
        g0 = g0[:, None, None]
        fam = fam[..., None, None]
    if g0.ndim != 3 or g0.shape[0] != w.size or fam.ndim != 4 or fam.shape[1:] != g0.shape:
        raise RobustControlError(
            f"expected nominal (nfreq={w.size}, p, m) and family (nfam, nfreq, p, m), got "
            f"{g0.shape} and {fam.shape}"
        )
    if side not in ("output", "input"):
        raise RobustControlError(f"side must be 'output' or 'input', got {side!r}")
    if int(order) != order or order < 0:
        raise RobustControlError(f"order must be an integer >= 0, got {order!r}")
    if not (np.all(np.isfinite(g0)) and np.all(np.isfinite(fam))):
        raise RobustControlError("responses contain NaN or infinite values")
    return w, g0, fam


def _fit_log_weight(target: FloatArray, w: FloatArray, order: int) -> FloatArray:
    """Least-squares fit of :func:`_log_mag` to ``target = log r(w)``; returns a fresh copy."""
    lw = np.log(w)
    x0 = np.concatenate([[target[0]], np.linspace(lw[0], lw[-1], order + 2)[1:-1],
                         np.linspace(lw[0], lw[-1], order + 2)[1:-1] + 0.5])
    if order:
        sol = scipy.optimize.least_squares(
            lambda x: _log_mag(x, w, order) - target, x0,
            bounds=(np.r_[-np.inf, [lw[0] - 6] * 2 * order],
                    np.r_[np.inf, [lw[-1] + 6] * 2 * order]),
        )
        if not sol.success:
            raise SynthesisError(f"ucover: the magnitude fit failed ({sol.message})")
        x = sol.x
    else:
        x = x0
    return x.copy()
