"""Log-magnitude D-scaling fits of the D-K iteration (the ``fit_method="log"`` path of musyn).

Each scaling column ``j`` is a stable, minimum-phase, biproper SISO system

``D_j(s) = g prod_k (s^2/wz_k^2 + 2 zz_k s/wz_k + 1) / (s^2/wp_k^2 + 2 zp_k s/wp_k + 1)``

(one first-order factor ``(s/wz + 1)/(s/wp + 1)`` more for an odd order), parameterized by
``x = [log g, (log wz, log zz, log wp, log zp) per section, (log wz, log wp)]``: every
parameter value is stable and minimum phase, so no fit needs a stability check. Only
``|D_j(j w)|`` matters to the scaled norm (a phase is a unitary similarity).

Two fits (see ``docs/robust-synthesis.md``):

* :func:`initial_fit`: least squares of ``log |D_j(j w)| - log d_j(w)`` on the raw AB13MD
  scalings, the order grown one step at a time with the new factor placed at the worst
  frequency (each step warm-started from the last);
* :func:`refine`: least squares of ``log sigma_max(D_fit M D_fit^-1)(w) - log mu(w)`` (the
  excess that the next K step inherits), plus ``_REG`` times the log error against the raw D,
  with the analytic gradient of ``sigma_max``. Warm-started from the previous iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize

from controllers.robust._types import ComplexArray, FloatArray, IntArray
from controllers.robust.scalings.dscale import ChannelLayout
from controllers.robust.statespace.hygiene import balance_minimize

__all__ = ["DFit", "initial_fit", "refine", "to_systems"]

_REG = 0.05  # weight of the raw-D log error beside the sigma excess in refine
_ZETA = (0.05, 20.0)  # damping range of a section (20: two real roots 1600 apart)
_W_MARGIN = 0.0  # corner frequencies stay within the grid (log units beyond its ends)


@dataclass(frozen=True)
class DFit:
    """Fitted D scalings: every column's parameters at one order.

    Attributes
    ----------
    x : ndarray, shape (ncol, nparam(order))
        Parameters of each column (module docstring), corner frequencies in log rad/s.
    order : int
        States of each column's ``D_j``.

    """

    x: FloatArray
    order: int


def nparam(order: int) -> int:
    """Number of parameters of one column of the given order."""
    nsec, nfirst = divmod(order, 2)
    return 1 + 4 * nsec + 2 * nfirst


def _section(lw0: float, lz: float, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``log |1 - r^2 + 2j zeta r|``, ``r = w / w0``, and its derivatives in log w0, log zeta."""
    r = w / np.exp(lw0)
    z = np.exp(lz)
    re, im = 1.0 - r**2, 2.0 * z * r
    q = re**2 + im**2
    return 0.5 * np.log(q), (2.0 * re * r**2 - 2.0 * im * z * r) / q, 2.0 * im * z * r / q


def _first(lw0: float, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``log |1 + j w / w0|`` and its derivative in log w0."""
    r2 = (w / np.exp(lw0)) ** 2
    return 0.5 * np.log1p(r2), -r2 / (1.0 + r2)


def logmag(x: FloatArray, w: FloatArray, order: int) -> tuple[FloatArray, FloatArray]:
    """``log |D(j w)|`` of one column and its Jacobian ``(nfreq, nparam)`` (w [rad/s])."""
    nsec, nfirst = divmod(order, 2)
    val = np.full(w.size, x[0])
    jac = np.zeros((w.size, x.size))
    jac[:, 0] = 1.0
    for k in range(nsec):
        i = 1 + 4 * k
        for off, sign in ((0, 1.0), (2, -1.0)):
            v, dw, dz = _section(x[i + off], x[i + off + 1], w)
            val += sign * v
            jac[:, i + off], jac[:, i + off + 1] = sign * dw, sign * dz
    if nfirst:
        i = 1 + 4 * nsec
        for off, sign in ((0, 1.0), (1, -1.0)):
            v, dw = _first(x[i + off], w)
            val += sign * v
            jac[:, i + off] = sign * dw
    return val, jac


def bounds(order: int, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Box of the parameters: corners near the grid ``w`` [rad/s], damping in ``_ZETA``."""
    nsec, nfirst = divmod(order, 2)
    lo, hi = float(np.log(w[0])) - _W_MARGIN, float(np.log(w[-1])) + _W_MARGIN
    zl, zh = np.log(_ZETA[0]), np.log(_ZETA[1])
    lb = [-np.inf] + [lo, zl, lo, zl] * nsec + [lo, lo] * nfirst
    ub = [np.inf] + [hi, zh, hi, zh] * nsec + [hi, hi] * nfirst
    return np.array(lb), np.array(ub)


def _clip(x: FloatArray, order: int, w: FloatArray) -> FloatArray:
    lb, ub = bounds(order, w)
    span = np.where(np.isfinite(ub - lb), ub - lb, 1.0)
    return np.clip(x, lb + 1e-6 * span, ub - 1e-6 * span)


def grow(x: FloatArray, order: int, lw_at: float) -> FloatArray:
    """Parameters of order ``order + 1`` equal to ``x`` but for a new factor near ``lw_at``.

    An even order gains a first-order pair (zero at ``lw_at``, pole just above); an odd one
    turns its first-order pair into a critically damped section at the same corners.
    """
    if order % 2 == 0:
        return np.concatenate([x, [lw_at, lw_at + 0.05]])
    lwz, lwp = x[-2:]
    return np.concatenate([x[:-2], [lwz, 0.0, lwp, 0.0]])


def initial_fit(target: FloatArray, w: FloatArray, order: int) -> FloatArray:
    """Least-squares fit of ``log |D(j w)|`` to ``target = log d(w)``, orders 0..order.

    Returns the parameters of one column (``nparam(order)``).
    """
    x = np.array([float(np.mean(target))])
    lw = np.log(w)
    for o in range(order):
        val, _ = logmag(x, w, o)
        x = _clip(grow(x, o, float(lw[int(np.argmax(np.abs(val - target)))])), o + 1, w)
        lb, ub = bounds(o + 1, w)
        sol = scipy.optimize.least_squares(
            lambda y, n=o + 1: logmag(y, w, n)[0] - target, x,
            jac=lambda y, n=o + 1: logmag(y, w, n)[1], bounds=(lb, ub), method="trf")
        x = sol.x
    return x


def _owners(layout: ChannelLayout, n_out: int, n_in: int) -> tuple[IntArray, IntArray]:
    """Scaling column of every output and input channel of M (-1: not scaled)."""
    oo, oi = np.full(n_out, -1), np.full(n_in, -1)
    for j in range(len(layout.outs) - 1):
        oo[list(layout.outs[j])] = j
        oi[list(layout.ins[j])] = j
    return oo, oi


def scaled_sigma(fit: DFit, m: ComplexArray, w: FloatArray, layout: ChannelLayout) -> FloatArray:
    """``sigma_max(D_fit M D_fit^-1)`` at every frequency of ``w`` [rad/s]."""
    s, _ = _sigma_grad(fit.x.ravel(), fit.order, m, w, layout, with_grad=False)
    return s


def _sigma_grad(xall: FloatArray, order: int, m: ComplexArray, w: FloatArray,
                layout: ChannelLayout, with_grad: bool = True) -> tuple[FloatArray, FloatArray]:
    """``sigma_max`` of the fitted scaling and its Jacobian in the stacked parameters."""
    npj = nparam(order)
    ncol = xall.size // npj
    oo, oi = _owners(layout, m.shape[1], m.shape[2])
    vals, jacs = zip(*[logmag(xall[j * npj:(j + 1) * npj], w, order) for j in range(ncol)],
                     strict=True) if ncol else ((), ())
    lo, li = np.zeros((w.size, m.shape[1])), np.zeros((w.size, m.shape[2]))
    for j in range(ncol):
        lo[:, oo == j] = vals[j][:, None]
        li[:, oi == j] = vals[j][:, None]
    scaled = np.exp(lo)[:, :, None] * m * np.exp(-li)[:, None, :]
    if not with_grad:
        return np.asarray(np.linalg.svd(scaled, compute_uv=False)[:, 0], dtype=float), np.zeros(0)
    u, sv, vh = np.linalg.svd(scaled)
    u1, v1 = np.abs(u[:, :, 0]) ** 2, np.abs(vh[:, 0, :]) ** 2
    grad = [sv[:, 0] * (u1[:, oo == j].sum(1) - v1[:, oi == j].sum(1)) for j in range(ncol)]
    jac = np.hstack([g[:, None] * jac_j for g, jac_j in zip(grad, jacs, strict=True)])
    return sv[:, 0], jac


def refine(fit: DFit, m: ComplexArray, w: FloatArray, mu: FloatArray, raw_d: FloatArray,
           layout: ChannelLayout, max_nfev: int = 40, floor: float | None = None) -> DFit:
    """Fit the scalings to the excess ``log sigma_fit - log mu`` (module docstring).

    ``m`` (nfreq, p, q) is the closed loop on ``w`` [rad/s], ``mu`` its mu upper bound,
    ``raw_d`` (nfreq, ncol) the raw AB13MD scalings of the fitted columns. With ``floor``
    only the excess over ``max(mu, floor)`` counts (one-sided: a certificate needs the
    scaled norm below the peak, not equal to mu everywhere), and the raw D only where mu
    reaches ``floor`` (elsewhere AB13MD's D is far from unique).
    """
    ncol, npj = fit.x.shape
    if ncol == 0:
        return fit
    target = np.log(raw_d)
    level = mu if floor is None else np.maximum(mu, floor)
    reg_w = _REG * (np.ones(w.size) if floor is None else (mu >= floor).astype(float))

    def residual(xall: FloatArray) -> tuple[FloatArray, FloatArray]:
        s, jac = _sigma_grad(xall, fit.order, m, w, layout)
        excess = np.log(s / level)
        jex = jac / s[:, None]
        if floor is not None:
            jex = np.where((excess > 0)[:, None], jex, 0.0)
            excess = np.maximum(excess, 0.0)
        vals, jacs = zip(*[logmag(xall[j * npj:(j + 1) * npj], w, fit.order)
                           for j in range(ncol)], strict=True)
        reg = np.concatenate([reg_w * (v - target[:, j]) for j, v in enumerate(vals)])
        jreg = np.zeros((w.size * ncol, xall.size))
        for j, jj in enumerate(jacs):
            jreg[j * w.size:(j + 1) * w.size, j * npj:(j + 1) * npj] = reg_w[:, None] * jj
        return np.concatenate([excess, reg]), np.vstack([jex, jreg])

    lb, ub = bounds(fit.order, w)
    x0 = np.concatenate([_clip(row, fit.order, w) for row in fit.x])
    sol = scipy.optimize.least_squares(
        lambda y: residual(y)[0], x0, jac=lambda y: residual(y)[1],
        bounds=(np.tile(lb, ncol), np.tile(ub, ncol)), method="trf", max_nfev=max_nfev)
    return DFit(sol.x.reshape(ncol, npj), fit.order)


def extrapolate(new: DFit, old: DFit, beta: float, w: FloatArray) -> DFit:
    """``new + beta (new - old)`` in parameter space (same order), clipped to the box."""
    x = new.x + beta * (new.x - old.x)
    return DFit(np.stack([_clip(row, new.order, w) for row in x]), new.order)


def fit_error(fit: DFit, w: FloatArray, raw_d: FloatArray, mask: FloatArray) -> float:
    """Largest ``|log |D_fit| - log d_raw|`` over the frequencies where ``mask`` holds."""
    err = [np.abs(logmag(row, w, fit.order)[0] - np.log(raw_d[:, j]))[mask > 0]
           for j, row in enumerate(fit.x)]
    return float(max((float(e.max()) for e in err if e.size), default=0.0))


def to_systems(fit: DFit) -> list[control.StateSpace]:
    """One continuous StateSpace per column (balanced, minimal), ``D_j(s)`` of the docstring."""
    nsec, nfirst = divmod(fit.order, 2)
    out = []
    for row in fit.x:
        sys = control.ss([], [], [], [[float(np.exp(row[0]))]])
        for k in range(nsec):
            i = 1 + 4 * k
            num = _quad(row[i], row[i + 1])
            den = _quad(row[i + 2], row[i + 3])
            sys = sys * control.ss(control.tf(num, den))
        if nfirst:
            i = 1 + 4 * nsec
            sys = sys * control.ss(control.tf([np.exp(-row[i]), 1.0], [np.exp(-row[i + 1]), 1.0]))
        out.append(balance_minimize(sys))
    return out


def _quad(lw0: float, lz: float) -> list[float]:
    """Coefficients of ``s^2 / w0^2 + 2 zeta s / w0 + 1``."""
    w0, z = float(np.exp(lw0)), float(np.exp(lz))
    return [1.0 / w0**2, 2.0 * z / w0, 1.0]
