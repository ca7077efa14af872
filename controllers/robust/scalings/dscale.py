"""D scalings of the D-K iteration: channel layout, magnitude fits and the scaled plant.

AB13MD returns one positive D per scaling column at every grid frequency. Each column but the
last (the performance block, ``D = 1``) is fitted by a stable minimum-phase SISO system
(SLICOT ``sb10yd``), with the order raised until the fitted scalings reproduce the exact
ones within ``fit_tol``; the fits then scale the plant, ``D_L P D_R``. Used by
:func:`controllers.robust.synthesis.musyn.musyn`; see ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import control
import numpy as np
import slycot
from numpy.typing import NDArray

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.errors import SynthesisError
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.statespace.hygiene import (
    balance_minimize,
    is_discrete,
    is_stable,
    validate_ss,
)
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["ChannelLayout", "channel_layout", "fit_scalings", "scaled_plant"]


@dataclass(frozen=True)
class ChannelLayout:
    """Channels of M scaled by each AB13MD scaling column."""

    outs: tuple[tuple[int, ...], ...]
    ins: tuple[tuple[int, ...], ...]


def channel_layout(structure: BlockStructure) -> ChannelLayout:
    """Which outputs and inputs of ``M`` each AB13MD scaling column scales.

    A full block or complex/real scalar owns one column (all its channels); a repeated
    scalar split by AB13MD owns one column per copy.
    """
    _, _, owner = structure.ab13md_structure()
    outs: list[tuple[int, ...]] = []
    ins: list[tuple[int, ...]] = []
    o_off = i_off = 0
    for b, blk in enumerate(structure.blocks):
        ncol = int(np.count_nonzero(owner == b))
        if ncol > 1:  # split repeated scalar: one scaling per copy
            outs += [(o_off + t,) for t in range(ncol)]
            ins += [(i_off + t,) for t in range(ncol)]
        else:
            outs.append(tuple(range(o_off, o_off + blk.cols)))
            ins.append(tuple(range(i_off, i_off + blk.rows)))
        o_off += blk.cols
        i_off += blk.rows
    return ChannelLayout(tuple(outs), tuple(ins))


def _channel_scales(layout: ChannelLayout, dvals: NDArray[Any], n_out: int, n_in: int) -> tuple[
    NDArray[Any], NDArray[Any]
]:
    """Per-channel scale arrays ``(..., n_out)`` and ``(..., n_in)`` from per-column values."""
    lead = dvals.shape[:-1]
    left = np.ones(lead + (n_out,), dtype=dvals.dtype)
    right = np.ones(lead + (n_in,), dtype=dvals.dtype)
    for j, (o, i) in enumerate(zip(layout.outs, layout.ins, strict=True)):
        left[..., list(o)] = dvals[..., j : j + 1]
        right[..., list(i)] = dvals[..., j : j + 1]
    return left, right


def _scaled_sigma(m: ComplexArray, left: NDArray[Any], right: NDArray[Any]) -> FloatArray:
    """``sigma_max(diag(left) M diag(right)^-1)`` at every frequency."""
    scaled = left[:, :, None] * m / right[:, None, :]
    return np.linalg.svd(scaled, compute_uv=False)[:, 0]


def _fit_one(mag: FloatArray, w: FloatArray, order: int, discrete: bool,
             dt: float) -> control.StateSpace | None:
    """Stable minimum-phase SISO fit of ``|D(jw)| = mag`` by ``sb10yd`` (None on failure)."""
    if order > w.size - 1 or not np.all(np.isfinite(mag)) or np.any(mag <= 0):
        return None
    # continuous: fit on omega / w0 (w0 the geometric centre) and undo the time scaling,
    # which keeps sb10yd well conditioned on grids spanning many decades
    w0 = 1.0 if discrete else float(np.sqrt(w[0] * w[-1]))
    wf = w * dt if discrete else w / w0
    try:
        n, a, b, c, d = slycot.sb10yd(
            int(discrete), 1, w.size, np.array(mag, dtype=float), np.zeros(w.size),
            np.array(wf, dtype=float), int(order), 0.0,
        )
    except slycot.exceptions.SlycotError:
        return None
    a, b, c = w0 * np.asarray(a)[:n, :n], w0 * np.asarray(b)[:n, :1], np.asarray(c)[:1, :n]
    d = np.asarray(d).reshape(1, 1)
    if abs(d[0, 0]) < 1e-12 * max(1.0, float(np.max(mag))) or not np.all(np.isfinite(a)):
        return None
    sys = control.StateSpace(a, b, c, d, dt) if discrete else control.StateSpace(a, b, c, d)
    return sys if is_stable(sys) else None


def fit_scalings(
    bounds_d: FloatArray, m: ComplexArray, w: FloatArray,
    layout: ChannelLayout, fit_order: int | Literal["auto"], max_order: int, fit_tol: float,
    discrete: bool, dt: float,
) -> tuple[list[control.StateSpace], tuple[int, ...], float]:
    """Fit every scaling column but the last (performance, D = 1).

    Long only because of its parameter docs (the body is 25 lines).

    Parameters
    ----------
    bounds_d : ndarray, shape (nfreq, nscal)
        Exact D per scaling column (``MuBounds.d``, last column 1).
    m : ndarray of complex, shape (nfreq, p, q)
        Closed-loop responses on ``w``.
    w : ndarray, shape (nfreq,)
        Grid [rad/s].
    layout : ChannelLayout
        Channels of each column.
    fit_order, max_order, fit_tol
        Order of every fit, or "auto": orders 0..max_order until the fitted-D
        ``sigma_max`` exceeds the exact-D one by at most ``fit_tol`` times its peak.
    discrete : bool
        Fit discrete-time systems.
    dt : float
        Sample time [s] (ignored in continuous time).

    Returns
    -------
    fits : list of control.StateSpace
        Stable minimum-phase SISO fits, one per column but the last.
    orders : tuple of int
        Their orders.
    mu_fit : float
        Peak over ``w`` of ``sigma_max(D_fit M D_fit^-1)``.

    Raises
    ------
    SynthesisError
        When no order gave a stable minimum-phase fit of every column.

    """
    n_out, n_in = m.shape[1], m.shape[2]
    exact_l, exact_r = _channel_scales(layout, bounds_d, n_out, n_in)
    exact = _scaled_sigma(m, exact_l, exact_r)
    peak = float(np.max(exact))
    orders = range(max_order + 1) if fit_order == "auto" else [int(fit_order)]
    best: tuple[float, list[control.StateSpace], FloatArray] | None = None
    for order in orders:
        fits = [_fit_one(bounds_d[:, j], w, order, discrete, dt)
                for j in range(bounds_d.shape[1] - 1)]
        if any(f is None for f in fits):
            continue
        good = [f for f in fits if f is not None]
        mags = np.column_stack([np.abs(freqresp_batch(f, w)[:, 0, 0]) for f in good]
                               + [np.ones(w.size)])
        fl, fr = _channel_scales(layout, mags, n_out, n_in)
        sig = _scaled_sigma(m, fl, fr)
        excess = float(np.max(sig - exact))
        if best is None or excess < best[0]:
            best = (excess, good, sig)
        if excess <= fit_tol * peak:
            break
    if best is None:
        raise SynthesisError(f"musyn: sb10yd could not fit the D scalings (orders {list(orders)})")
    _, fits, sig = best
    return fits, tuple(f.nstates for f in fits), float(np.max(sig))


def scaled_plant(p: control.StateSpace, fits: list[control.StateSpace] | None,
                 layout: ChannelLayout) -> control.StateSpace:
    """``D_L P D_R``: ``D_L = diag(D_j I)`` on outputs, ``D_R = diag(D_j^-1 I)`` on inputs.

    Channels outside ``layout`` (measurements, controls) are not scaled; no fits (None or
    empty) means ``D = I``. The result is balanced and minimal (:func:`balance_minimize`).
    """
    if not fits:
        return balance_minimize(p)
    one = control.StateSpace([], [], [], [[1.0]], p.dt) if is_discrete(p) else control.ss(
        [], [], [], [[1.0]])
    left = [one] * p.noutputs
    right = [one] * p.ninputs
    for j, f in enumerate(fits):
        finv = _inverse(f)
        for ch in layout.outs[j]:
            left[ch] = f
        for ch in layout.ins[j]:
            right[ch] = finv
    dl, dr = control.append(*left), control.append(*right)
    return balance_minimize(dl * p * dr)


def _inverse(f: control.StateSpace) -> control.StateSpace:
    """Inverse of a biproper SISO system (stable when ``f`` is minimum phase)."""
    a, b, c, d = validate_ss(f)
    di = 1.0 / d[0, 0]
    ai, bi, ci = a - b @ c * di, b * di, -c * di
    return control.StateSpace(ai, bi, ci, [[di]], f.dt) if is_discrete(f) else control.StateSpace(
        ai, bi, ci, [[di]])
