"""G scalings of D-G-K (:mod:`controllers.robust.synthesis.dgk`): fit, spectral factors.

The mixed-mu bound (Fan, Tits & Doyle 1991) in Young's form: ``mu(M) <= beta`` when, with
``D > 0`` and ``G`` real diagonal on the real scalars,
``|| (D M D^-1 / beta - j G) (I + G^2)^-1/2 || <= 1``. From the LMI scalings of AB13MD
(``M^H D_L M + j (G_L M - M^H G_L) <= beta^2 D_L``): ``D = D_L^1/2``, ``G = G_L / (beta D_L)``.

Each real channel's ``g(w)`` is fitted by a sum of odd "bumps",
``g(w) = sum_k c_k (w/p_k) / (1 + (w/p_k)^2) = w a(w^2) / b(w^2)``, so that
``j g(w) = Psi(j w)`` with ``Psi(s) = s a(-s^2) / b(-s^2)``. ``Psi`` is not stable, but with
``c(s)`` the Hurwitz spectral factor of ``b(-s^2)^2 - s^2 a(-s^2)^2`` (positive on the axis:
``b^2 + w^2 a^2``) both

``G_h(s) = b(-s^2) / c(s)``  (``|G_h(j w)| = (1 + g^2)^-1/2``) and
``G_s(s) = Psi G_h = s a(-s^2) / c(s)``

are stable and proper, so ``(D M D^-1 / beta - j G) (I + G^2)^-1/2 = (D M D^-1 / beta - G_s)
G_h`` on the axis and the K step is an H-inf problem (:func:`scaled_mixed_plant`). Any fitted
``g`` gives a valid certificate; a poor fit only costs conservatism.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize
from numpy.polynomial import polynomial as npoly

from controllers.robust._types import FloatArray

__all__ = ["GFit", "fit_g", "g_systems", "young_g"]

_BUMPS = 1  # odd bumps per real channel (G_h and G_s: 2 states each per bump)


@dataclass(frozen=True)
class GFit:
    """Fitted ``g(w)`` of one real channel: ``sum_k c_k (w/p_k) / (1 + (w/p_k)^2)``.

    Attributes
    ----------
    c : ndarray, shape (nbump,)
        Bump heights (dimensionless; ``g`` peaks near ``c_k / 2`` at ``w = p_k``).
    p : ndarray, shape (nbump,)
        Bump centres [rad/s], > 0.

    """

    c: FloatArray
    p: FloatArray

    def __call__(self, w: FloatArray) -> FloatArray:
        """``g`` on the grid ``w`` [rad/s]."""
        r = w[:, None] / self.p[None, :]
        return np.sum(self.c[None, :] * r / (1.0 + r**2), axis=1)

    def scaled(self, factor: float) -> GFit:
        """``factor * g`` (Young's G scales as ``1 / beta``)."""
        return GFit(self.c * factor, self.p)


def young_g(d: FloatArray, g: FloatArray, beta: float) -> FloatArray:
    """Young-form ``G`` from AB13MD's ``(D, G_L)`` (``d`` = D, ``G_L`` homogeneous with D^2)."""
    return g / (beta * d**2)


def fit_g(target: FloatArray, w: FloatArray, weight: FloatArray, nbump: int = _BUMPS) -> GFit:
    """Weighted least-squares fit of ``g(w)`` to ``target`` (bump centres spread over ``w``)."""
    lw = np.log(w)
    if not np.any(np.abs(target) > 1e-9):
        return GFit(np.zeros(nbump), np.exp(np.linspace(lw[0], lw[-1], nbump + 2)[1:-1]))
    k = int(np.argmax(np.abs(target) * weight))
    centres = np.linspace(lw[0], lw[-1], nbump + 2)[1:-1]
    centres[np.argmin(np.abs(centres - lw[k]))] = lw[k]
    x0 = np.concatenate([np.full(nbump, 2.0 * target[k] / nbump), centres])
    sw = np.sqrt(weight)

    def res(x: FloatArray) -> FloatArray:
        return sw * (GFit(x[:nbump], np.exp(x[nbump:]))(w) - target)

    lb = np.concatenate([np.full(nbump, -np.inf), np.full(nbump, lw[0])])
    ub = np.concatenate([np.full(nbump, np.inf), np.full(nbump, lw[-1])])
    sol = scipy.optimize.least_squares(res, np.clip(x0, lb + 1e-9, ub - 1e-9),
                                       bounds=(lb, ub), method="trf")
    return GFit(sol.x[:nbump], np.exp(sol.x[nbump:]))


def _polys(fit: GFit) -> tuple[FloatArray, FloatArray]:
    """Coefficients (ascending in s) of ``s a(-s^2)`` and ``b(-s^2)``."""
    b = np.array([1.0])
    for p in fit.p:
        b = npoly.polymul(b, [1.0, 0.0, -1.0 / p**2])  # 1 - s^2 / p^2
    num = np.array([0.0])
    for k, (c, p) in enumerate(zip(fit.c, fit.p, strict=True)):
        term = np.array([0.0, c / p])  # c s / p
        for m, q in enumerate(fit.p):
            if m != k:
                term = npoly.polymul(term, [1.0, 0.0, -1.0 / q**2])
        num = npoly.polyadd(num, term)
    return num, b


def g_systems(fit: GFit) -> tuple[control.StateSpace, control.StateSpace]:
    """``(G_s, G_h)`` of one real channel (module docstring), stable and proper."""
    num, b = _polys(fit)
    q = npoly.polysub(npoly.polymul(b, b), npoly.polymul(num, num))  # b^2 - (s a)^2
    roots = npoly.polyroots(q)
    stable = roots[roots.real < 0]
    lead = float(np.sqrt(abs(q[-1])))
    c = np.real(npoly.polyfromroots(stable)) * lead
    den = c[::-1]  # descending for control.tf
    gs = control.ss(control.tf(num[::-1] if np.any(num) else [0.0], den))
    gh = control.ss(control.tf(b[::-1], den))
    return gs, gh
