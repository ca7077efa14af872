"""The D-K loop with log-magnitude D fits and an extrapolating line search (musyn's default).

Each iteration: (mu) ``mussv`` of ``F_l(P, K)``; (D) the scalings of
:mod:`controllers.robust.scalings.dfit`, refined on the scaled-norm excess from the D the last K
step used (warm start), the order raised by one while the fitted ``sigma_max`` peak exceeds the mu
peak by more than ``fit_tol``; (K) a line search over the extrapolated scalings ``x_fit + beta
(x_fit - x_used)``, ``beta`` in ``_STEPS`` (tried in order while they keep lowering gamma), one
verified H-inf synthesis each, and the lowest gamma kept. Plain D-K (``beta = 0``) moves slowly on
problems whose optimal closed loop is flat in frequency (each K step gains what the D step freed,
and the D step frees little); the extrapolation follows the direction the scalings are drifting
in. Every K step runs on the conditioned plant and bisects a failed gamma up to the previous
K's scaled norm (:mod:`controllers.robust.synthesis.k_step`); after the loop, the direct D
search (:mod:`controllers.robust.synthesis.d_search`, ``DKProblem.search`` evaluations) starts
from the best iterate's fits and makes one more row. Continuous time only. See
``docs/robust-synthesis.md``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.mu.mussv import MuBounds, mussv
from controllers.robust.scalings.dfit import (
    DFit,
    extrapolate,
    fit_error,
    grow,
    initial_fit,
    logmag,
    refine,
    scaled_sigma,
    to_systems,
)
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.synthesis.closed_loop import analyze
from controllers.robust.synthesis.d_search import search_scalings
from controllers.robust.synthesis.hinf import HinfResult
from controllers.robust.synthesis.k_step import k_step
from controllers.robust.synthesis.records import (
    DKBest,
    DKProblem,
    MusynIteration,
    converged,
    report,
)

__all__ = ["iterate_log"]

_LOG = logging.getLogger("controllers.robust.synthesis.musyn")
_STEPS = (0.0, 1.0, 3.0, 6.0)  # extrapolation steps of the line search, tried in this order
_PEAK_BAND = 0.05  # fit_error is checked where mu >= (1 - band) * peak
_WIDE_NFEV = 40  # evaluations of the certificate's refinement
_CANDIDATE_EVALS = 14  # SLICOT calls allowed to an extrapolated K step (bisection needs ~10)
_WIDEN = np.logspace(0.05, 3.0, 40)  # fit points above the grid (factors of its top)


def iterate_log(prob: DKProblem, w: FloatArray, max_iter: int, tol: float) -> tuple[
    list[MusynIteration], DKBest, FloatArray
]:
    """Run the D-K iterations; returns the history, the best iteration and the last grid [rad/s].

    Raises
    ------
    SynthesisError
        When the first K step (unscaled plant) fails.

    """
    history: list[MusynIteration] = []
    best: DKBest | None = None
    used: DFit | None = None  # the scalings the current K was synthesized with
    t0 = time.perf_counter()
    hres = _k_step(prob, None, None)
    assert hres is not None
    for it in range(1, max_iter + 1):
        cl = prob.P.lft(hres.K, nu=prob.ncon, ny=prob.nmeas)
        bounds, m, w = analyze(cl, prob.structure, w, prob.dt)
        fit, mu_fit = _d_step(prob, _FitData(w, m, np.asarray(bounds.upper),
                                              np.asarray(bounds.d)[:, :-1], bounds.peak), used)
        fits_after = to_systems(fit)
        if best is None or bounds.peak < best.mu:
            best = DKBest(bounds.peak, hres.K, it, None if used is None else to_systems(used),
                          fits_after, hres.gamma)
            best_data = (cl, bounds, m, w, fit)
        nxt = None
        stop = it == max_iter or converged(history + [_record(it, hres, bounds, fit, mu_fit,
                                                                fits_after, w, 0.0, t0)], tol)
        if not stop:
            nxt = _line_search(prob, fit, used, mu_fit, w, hres.K)
        rec = _record(it, hres, bounds, fit, mu_fit, fits_after, w,
                      math.nan if nxt is None else nxt[2], t0)
        history.append(rec)
        report(rec, prob.verbose)
        if nxt is None:
            if not stop and prob.verbose:
                print(f"{it + 1:5d}  every K step failed on the scaled plants, stopping")
            break
        hres, used, _ = nxt
        t0 = time.perf_counter()
    assert best is not None
    if prob.search > 0 and best_data[4].x.size:
        found = _search(prob, best, best_data, len(history) + 1, history[best.it - 1].mu_fit)
        history.append(found[2])
        if found[0].mu < best.mu:
            best, best_data = found[0], found[1]
    return history, dataclasses.replace(best, fits_wide=_wide_fits(prob, *best_data)), w


def _search(prob: DKProblem, best: DKBest, data: tuple[Any, ...], it: int,
            ref: float) -> tuple[DKBest, tuple[Any, ...], MusynIteration]:
    """The direct D search from the best iterate's fits, its verified K step and mu step.

    Returns the search's iterate (as :class:`DKBest`, for the caller to keep when its mu is
    lower), its analysis data and its progress row (``ref``: the best iterate's fitted peak).
    """
    t0 = time.perf_counter()
    cl, bounds, m, w, fit = data
    box = np.concatenate([w, w[-1] * _WIDEN])
    found = search_scalings(prob.P, prob.layout, prob.nmeas, prob.ncon, fit, box,
                            prob.search, ref)
    hres = _k_step(prob, found.fit, found.gamma, None, best.K)
    if hres is None:  # not even the best K on the found scalings: report the start again
        hres = _k_step(prob, fit, ref, None, best.K)
    assert hres is not None
    cl = prob.P.lft(hres.K, nu=prob.ncon, ny=prob.nmeas)
    bounds, m, w = analyze(cl, prob.structure, w, prob.dt)
    after, mu_fit = _d_step(prob, _FitData(w, m, np.asarray(bounds.upper),
                                            np.asarray(bounds.d)[:, :-1], bounds.peak), found.fit)
    rec = dataclasses.replace(_record(it, hres, bounds, after, mu_fit, to_systems(after), w,
                                      math.nan, t0), evals=found.evals)
    report(rec, prob.verbose)
    iterate = DKBest(bounds.peak, hres.K, it, to_systems(found.fit), to_systems(after),
                     hres.gamma)
    return iterate, (cl, bounds, m, w, after), rec


def _wide_fits(prob: DKProblem, cl: control.StateSpace, bounds: MuBounds, m: ComplexArray,
               w: FloatArray, fit: DFit) -> list[control.StateSpace]:
    """The best iterate's scalings refined on the grid widened by ``_WIDEN`` (certificate).

    The loop fits on the grid only (widening it there slowed the iteration down on the
    distillation problem); the certificate (``ab13dd`` of the scaled loop) sees every
    frequency, where a fit left free above the grid can peak.
    """
    data = _FitData.of(cl, prob, bounds, m, w)
    wide = refine(DFit(fit.x, fit.order), data.m, data.w, data.mu, data.raw, prob.layout,
                  max_nfev=_WIDE_NFEV, floor=(1.0 - _PEAK_BAND) * data.peak)
    return to_systems(wide)


def _record(it: int, hres: HinfResult, bounds: MuBounds, fit: DFit, mu_fit: float,
            fits: list[control.StateSpace], w: FloatArray, step: float,
            t0: float) -> MusynIteration:
    """The progress-table row of one iteration (``t0``: its start, ``time.perf_counter()``)."""
    upper = np.asarray(bounds.upper)
    band = (upper >= (1.0 - _PEAK_BAND) * bounds.peak).astype(float)
    err = fit_error(fit, w, np.asarray(bounds.d)[:, :-1], band)
    return MusynIteration(it, hres.gamma, bounds.peak, bounds.peak_lower, mu_fit,
                          tuple(f.nstates for f in fits), hres.K.nstates,
                          time.perf_counter() - t0, err, step)


@dataclass(frozen=True)
class _FitData:
    """What the D step fits: the grid [rad/s] widened by ``_WIDEN``, M, mu and the raw D there."""

    w: FloatArray
    m: ComplexArray
    mu: FloatArray
    raw: FloatArray  # (nfreq, ncol) raw AB13MD scalings of the fitted columns
    peak: float

    @classmethod
    def of(cls, cl: control.StateSpace, prob: DKProblem, bounds: MuBounds, m: ComplexArray,
           w: FloatArray) -> _FitData:
        """The mu step's data plus a few points above the grid.

        Below the grid the fits are flat (their corners stay inside the grid), like M; above
        it they must follow the raw D as it falls with the loop's roll-off.
        """
        wx = w[-1] * _WIDEN
        ext = mussv(freqresp_batch(cl, wx), prob.structure, wx, lower=False)
        order = np.argsort(np.concatenate([w, wx]))
        mx = freqresp_batch(cl, wx)
        return cls(np.concatenate([w, wx])[order], np.concatenate([m, mx])[order],
                   np.concatenate([np.asarray(bounds.upper), np.asarray(ext.upper)])[order],
                   np.concatenate([np.asarray(bounds.d), np.asarray(ext.d)])[order][:, :-1],
                   max(bounds.peak, ext.peak))


def _d_step(prob: DKProblem, data: _FitData, used: DFit | None) -> tuple[DFit, float]:
    """Fitted scalings for the next K step and their ``sigma_max`` peak on the data's grid.

    From scratch (``used`` None): orders 0, 1, ... (``fit_order`` fixes it) until the excess
    over the mu peak is at most ``fit_tol``. Warm: refine ``used``, then one order more while
    the excess is too large (up to ``max_fit_order``).
    """
    raw, mu, peak, m, w = data.raw, data.mu, data.peak, data.m, data.w
    if raw.shape[1] == 0:  # a single block: D = I, nothing to fit
        return DFit(np.zeros((0, 1)), 0), peak
    fixed = prob.fit_order != "auto"
    top = int(prob.fit_order) if fixed else prob.max_fit_order

    def attempt(start: DFit) -> tuple[DFit, float]:
        fit = refine(start, m, w, mu, raw, prob.layout)
        return fit, float(np.max(scaled_sigma(fit, m, w, prob.layout)))

    if used is None:
        orders = [top] if fixed else list(range(top + 1))
        best: tuple[DFit, float] | None = None
        for order in orders:
            start = DFit(np.stack([initial_fit(np.log(raw[:, j]), w, order)
                                   for j in range(raw.shape[1])]), order)
            cand = attempt(start)
            if best is None or cand[1] < best[1]:
                best = cand
            if cand[1] <= (1.0 + prob.fit_tol) * peak:
                break
        assert best is not None
        return best
    best = attempt(used)
    while best[1] > (1.0 + prob.fit_tol) * peak and best[0].order < top:
        order = best[0].order
        lw = np.log(w)
        rows = []
        for j, row in enumerate(best[0].x):
            err = np.abs(logmag(row, w, order)[0] - np.log(raw[:, j]))
            rows.append(grow(row, order, float(lw[int(np.argmax(err))])))
        cand = attempt(DFit(np.stack(rows), order + 1))
        if cand[1] >= best[1]:
            break
        best = cand
    return best


def _line_search(prob: DKProblem, fit: DFit, used: DFit | None, mu_fit: float,
                 w: FloatArray, k_prev: control.StateSpace) -> tuple[HinfResult, DFit,
                                                                     float] | None:
    """K steps on the extrapolated scalings; the lowest gamma's ``(K step, scalings, beta)``.

    ``beta = 0`` and 1 are always tried (when ``used`` has the order of ``fit``), larger steps
    only while they keep lowering gamma. None when every K step failed.
    """
    best: tuple[HinfResult, DFit, float] | None = None
    for beta in _STEPS:
        if beta > 0 and (used is None or used.order != fit.order or fit.x.size == 0):
            break
        cand = fit if beta == 0 else extrapolate(fit, used, beta, w)  # type: ignore[arg-type]
        hres = _k_step(prob, cand, mu_fit, None if beta == 0 else _CANDIDATE_EVALS, k_prev)
        if hres is None:
            continue
        if best is not None and hres.gamma >= best[0].gamma and beta > 1.0:
            break
        if best is None or hres.gamma < best[0].gamma:
            best = (hres, cand, beta)
    return best


def _k_step(prob: DKProblem, fit: DFit | None, ref: float | None,
            max_evals: int | None = None,
            k_prev: control.StateSpace | None = None) -> HinfResult | None:
    """Verified H-inf synthesis on the conditioned ``D_L P D_R`` (:func:`k_step`).

    ``ref``: the fitted peak of the scalings, which brackets gamma (the previous K reaches
    about ``ref`` on this plant); a failed bracket is bisected up to ``k_prev``'s scaled norm,
    and ``k_prev`` is the outcome when nothing below verifies. ``max_evals`` caps the SLICOT
    calls of the bracket (an extrapolated candidate that needs more is not worth them). The
    unscaled first step re-raises; None when a later one fails with no ``k_prev``.
    """
    fits = None if fit is None else to_systems(fit)
    try:
        return k_step(prob.P, fits, prob.layout, prob.nmeas, prob.ncon, prob.hopts, ref,
                      k_prev, max_evals)
    except (SynthesisError, RobustControlError) as exc:
        if fit is None:
            raise
        _LOG.warning("musyn: a K step failed on a D-scaled plant: %s", exc)
        return None
