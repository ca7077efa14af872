"""Closed-loop analysis steps of the D-K iteration: default grid, refined mu, certificate.

:func:`analyze` is the mu step (``mussv`` of ``F_l(P, K)`` on the grid, refined near the
peak); :func:`certify` is the final ``ab13dd`` bound on the D-scaled closed loop;
:func:`reduce_to_tolerance` is the balanced truncation of the final controller. Used by
:func:`controllers.robust.synthesis.musyn.musyn`; see ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

import math

import control
import numpy as np

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.mu.mussv import MuBounds, mussv
from controllers.robust.scalings.dscale import ChannelLayout, scaled_plant
from controllers.robust.statespace.freqresp import default_grid, freqresp_batch
from controllers.robust.statespace.hygiene import balred, hinf_norm, is_stable
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["analyze", "certify", "default_omega", "reduce_to_tolerance"]

_DEFAULT_NFREQ = 100
_REFINE_POINTS = 8
_MAX_DECADES = 6.0


def _refine(w: FloatArray, k: int, dt: float | None) -> FloatArray:
    """Extra log-spaced points between the neighbours of grid point ``k`` (peak)."""
    lo = w[max(k - 1, 0)] if k > 0 else w[0] / 2.0
    hi = w[min(k + 1, w.size - 1)] if k < w.size - 1 else w[-1] * 2.0
    if dt is not None:
        hi = min(hi, 0.999 * math.pi / dt)
    extra = np.logspace(np.log10(lo), np.log10(hi), _REFINE_POINTS + 2)[1:-1]
    return extra[~np.isin(extra, w)]


def analyze(cl: control.StateSpace, structure: BlockStructure, w: FloatArray,
            dt: float | None) -> tuple[MuBounds, ComplexArray, FloatArray]:
    """Mussv of ``cl`` on ``w`` refined near the peak; returns bounds, responses and grid.

    ``w`` [rad/s]; ``dt`` [s] caps the refinement below the Nyquist frequency (None:
    continuous). The returned grid is ``w`` plus the refinement points, sorted.
    """
    m = freqresp_batch(cl, w)
    bounds = mussv(m, structure, w)
    extra = _refine(w, int(np.argmax(bounds.upper)), dt)
    if extra.size:
        w = np.sort(np.concatenate([w, extra]))
        m = freqresp_batch(cl, w)
        bounds = mussv(m, structure, w)
    return bounds, m, w


def default_omega(p: control.StateSpace) -> FloatArray:
    """:func:`default_grid` one decade beyond the dynamics, at most ``_MAX_DECADES`` wide.

    ``sb10yd`` fits poorly when the data span many decades (a slow weight pole, e.g. the
    near-integrator of a performance weight, would stretch the grid), so the low end is cut.
    """
    w = default_grid(p, _DEFAULT_NFREQ, decades=1.0)
    lo = max(float(w[0]), float(w[-1]) * 10.0**-_MAX_DECADES)
    return np.logspace(np.log10(lo), np.log10(float(w[-1])), _DEFAULT_NFREQ)


def certify(p: control.StateSpace, k: control.StateSpace, nmeas: int, ncon: int,
            fits: list[control.StateSpace] | None, layout: ChannelLayout) -> float:
    """``ab13dd`` norm of the D-scaled closed loop ``D_L F_l(P, K) D_R^-1`` (a bound on mu).

    Formed as ``F_l(D_L P D_R, K)``, the plant scaled before the loop is closed (as the K
    step verifies it): scaling the closed loop instead stacks the D states onto the loop's
    near-cancelling slow modes, and that realization's gain near DC loses digits.
    """
    return hinf_norm(scaled_plant(p, fits, layout).lft(k, nu=ncon, ny=nmeas))[0]


def reduce_to_tolerance(p: control.StateSpace, k: control.StateSpace, nmeas: int, ncon: int,
                        structure: BlockStructure, w: FloatArray, dt: float | None,
                        tol: float) -> control.StateSpace:
    """The lowest-order balanced truncation of ``k`` that keeps mu within ``tol``.

    Bisection on the order: an order passes when ``F_l(P, K_r)`` is stable and its mu peak
    (:func:`analyze` on ``w`` [rad/s]) is at most ``(1 + tol)`` times the full ``K``'s. The
    returned controller passed that check (``k`` itself when no lower order does).
    """
    full = analyze(p.lft(k, nu=ncon, ny=nmeas), structure, w, dt)[0].peak

    def passes(order: int) -> control.StateSpace | None:
        try:
            kr = balred(k, order)
        except Exception:  # noqa: BLE001 - a failed truncation is a failed order
            return None
        cl = p.lft(kr, nu=ncon, ny=nmeas)
        if not is_stable(cl):
            return None
        return kr if analyze(cl, structure, w, dt)[0].peak <= (1.0 + tol) * full else None

    lo, hi, best = -1, k.nstates, k
    while hi - lo > 1:
        mid = (lo + hi) // 2
        cand = passes(mid)
        if cand is None:
            lo = mid
        else:
            hi, best = mid, cand
    return best
