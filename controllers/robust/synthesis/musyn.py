"""Mu-synthesis by D-K iteration, like MATLAB's ``musyn``.

Each iteration: (K) verified H-inf synthesis on the D-scaled plant ``D_L P D_R``; (mu)
``mussv`` of ``F_l(P, K)`` on the grid, refined near the peak; (D) a stable minimum-phase fit
of every D scaling. ``fit_method="log"`` (the default for ``fit_order="auto"`` in continuous
time): log-magnitude fits, an extrapolating line search, K steps on the conditioned plant that
bisect a failed gamma (:mod:`~controllers.robust.synthesis.log_fit`,
:mod:`~controllers.robust.synthesis.k_step`), then a direct search of the D that minimizes the
scaled H-inf optimum (``d_search``, :mod:`~controllers.robust.synthesis.d_search`).
``fit_method="sb10yd"`` (a fixed ``fit_order`` or a discrete plant, so fixed-order designs
keep their results): SLICOT ``sb10yd`` fits, the order raised until they reproduce the exact
D within ``fit_tol``. ``constant_blocks=``: D held constant on time-varying blocks
(:mod:`~controllers.robust.synthesis.time_varying`). The best iterate (lowest mu peak) is
returned, certified by ``ab13dd`` on the D-scaled closed loop, optionally reduced by balanced
truncation (``reduce_order``, ``reduce_tol``). The mu step and the certificate live in
:mod:`~controllers.robust.synthesis.closed_loop`, the records in
:mod:`~controllers.robust.synthesis.records`; this module runs the sb10yd loop and dispatches.
See ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import control
import numpy as np
from numpy.typing import ArrayLike

from controllers.robust._types import FloatArray
from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.mu.mussv import MuBounds
from controllers.robust.scalings.dscale import channel_layout, fit_scalings, scaled_plant
from controllers.robust.statespace.freqresp import check_omega
from controllers.robust.statespace.hygiene import balred, is_discrete, is_stable, validate_ss
from controllers.robust.structure.block_structure import BlockStructure
from controllers.robust.synthesis.closed_loop import (
    analyze,
    certify,
    default_omega,
    reduce_to_tolerance,
)
from controllers.robust.synthesis.d_search import search_budget
from controllers.robust.synthesis.hinf import HinfResult, hinfsyn_verified
from controllers.robust.synthesis.log_fit import iterate_log
from controllers.robust.synthesis.records import (
    HEADER,
    DKBest,
    DKProblem,
    MusynIteration,
    MusynResult,
    converged,
    report,
)
from controllers.robust.synthesis.time_varying import iterate_constant

_LOG = logging.getLogger(__name__)
_DEFAULT_FIT_TOL = {"sb10yd": 0.01, "log": 0.002}  # relative fit tolerance per fit method
_DEFAULT_MAX_FIT_ORDER = 6
_DEFAULT_K_BACKOFF = 1.0  # K step at the smallest verified gamma (bisection tol 1e-3)
FitMethod = Literal["auto", "log", "sb10yd"]

__all__ = ["MusynIteration", "MusynResult", "musyn"]


def musyn(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    blk: BlockStructure | ArrayLike,
    omega: ArrayLike | None = None,
    max_iter: int = 10,
    tol: float = 0.01,
    fit_order: int | Literal["auto"] = "auto",
    reduce_order: int | None = None,
    *,
    max_fit_order: int = _DEFAULT_MAX_FIT_ORDER,
    fit_tol: float | None = None,
    verbose: bool = True,
    hinf_options: Mapping[str, Any] | None = None,
    fit_method: FitMethod = "auto",
    reduce_tol: float | None = None,
    constant_blocks: Sequence[int] | None = None,
    d_search: int | None = None,
) -> MusynResult:
    """Mu-synthesis by D-K iteration.

    Long only because of its parameter docs (the body is 17 lines).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant. Inputs ``[w_Delta (blk order); w_perf; u]``, outputs
        ``[z_Delta; z_perf; y]``; the last ``ncon`` inputs are controls, the last ``nmeas``
        outputs measurements.
    nmeas, ncon : int
        Numbers of measurements and controls.
    blk : BlockStructure or array_like
        MATLAB BLK rows: the uncertainty blocks, then the performance block (a full block
        from the performance outputs to the performance inputs), e.g. ``[[1, 0], [1, 0],
        [2, 2]]``.
    omega : array_like, optional
        Frequency grid [rad/s], > 0; default: 100 points from :func:`default_grid`.
    max_iter : int
        Maximum number of D-K iterations.
    tol : float
        Stop when the best mu peak improved by less than ``tol`` (relative) over the last
        two iterations.
    fit_order : int or "auto"
        Order of every D fit; "auto" raises it from 0 until the fit meets ``fit_tol``.
    reduce_order : int, optional
        Reduce the final controller to this order by balanced truncation; mu is re-checked.
    max_fit_order : int
        Largest order tried by "auto".
    fit_tol : float, optional
        Relative fit tolerance. "log": the fitted scaled-norm peak may exceed the mu peak by
        ``fit_tol`` times it (default 0.002); "sb10yd": the fitted-D mu may exceed the exact-D
        mu by ``fit_tol`` times its peak at every grid point (default 0.01).
    verbose : bool
        Print one progress line per iteration (also logged at INFO level).
    hinf_options : mapping, optional
        Extra keyword arguments of :func:`hinfsyn_verified`.
    fit_method : {"auto", "log", "sb10yd"}
        The D step (module docstring); "auto" is "log" for ``fit_order="auto"`` on a
        continuous plant and "sb10yd" otherwise. "log" needs a continuous plant.
    reduce_tol : float, optional
        Reduce the final controller by balanced truncation to the lowest order whose
        closed loop is stable with a mu peak at most ``(1 + reduce_tol)`` times the full
        controller's (re-verified on the refined grid); exclusive with ``reduce_order``.
    constant_blocks : sequence of int, optional
        BLK rows (0-based) whose D is constant (time-varying blocks), the performance block
        (last) then too; sb10yd fits. ``gamma`` certifies that bound, ``mu_peak`` is LTI mu.
    d_search : int, optional
        Evaluations of the direct D search after the loop ("log" path only;
        :mod:`controllers.robust.synthesis.d_search`): the H-inf optimum of the scaled plant
        minimized over the D fits' parameters, its K verified, its mu one more history row.
        Default :data:`~controllers.robust.synthesis.d_search.DEFAULT_BUDGET` on the "log"
        path; 0 switches it off.

    Returns
    -------
    MusynResult

    Raises
    ------
    RobustControlError
        Bad plant, structure or arguments.
    SynthesisError
        A K step or D fit failed, or the reduced controller does not stabilize.

    """
    discrete = is_discrete(P) if isinstance(P, control.StateSpace) else False
    method = _pick_method(fit_method, fit_order, discrete, constant_blocks is not None)
    tol_fit = _DEFAULT_FIT_TOL[method] if fit_tol is None else float(fit_tol)
    structure = _check_args(P, nmeas, ncon, blk, max_iter, tol, fit_order, max_fit_order,
                            tol_fit, (reduce_order, reduce_tol))
    dt = float(P.dt) if discrete else None
    w = check_omega(omega if omega is not None else default_omega(P), dt)
    hopts: dict[str, Any] = {"backoff": _DEFAULT_K_BACKOFF}
    hopts.update(hinf_options or {})
    prob = DKProblem(P, nmeas, ncon, structure, channel_layout(structure), discrete, dt,
                     fit_order, max_fit_order, tol_fit, hopts, verbose,
                     search_budget(d_search, method))
    if verbose:
        print(HEADER)
    loop = _iterate if method == "sb10yd" else iterate_log
    if constant_blocks is not None:  # D-K against time-varying blocks
        loop = functools.partial(iterate_constant, k_step=_k_step,
                                 constant=tuple(int(i) for i in constant_blocks))
    history, best, w = loop(prob, w, max_iter, tol)
    return _finish(prob, history, best, w, reduce_order, reduce_tol)


def _pick_method(fit_method: str, fit_order: int | Literal["auto"],
                 discrete: bool, held: bool) -> Literal["log", "sb10yd"]:
    """The D step that ``fit_method`` names for this order, time base and constant blocks."""
    if held and fit_method == "log":
        raise RobustControlError("musyn: constant_blocks uses the sb10yd fits, not 'log'")
    if fit_method == "auto":
        return "log" if fit_order == "auto" and not discrete and not held else "sb10yd"
    if fit_method not in ("log", "sb10yd") or (fit_method == "log" and discrete):
        raise RobustControlError(f"musyn: fit_method must be 'auto', 'log' or 'sb10yd' ('log' "
                                 f"needs a continuous plant), got {fit_method!r}")
    return fit_method  # type: ignore[return-value]


def _check_args(P: control.StateSpace, nmeas: int, ncon: int, blk: BlockStructure | ArrayLike,
                max_iter: int, tol: float, fit_order: int | Literal["auto"],
                max_fit_order: int, fit_tol: float,
                reduce: tuple[int | None, float | None]) -> BlockStructure:
    """Validate the arguments of :func:`musyn`; returns the parsed structure."""
    validate_ss(P, "musyn: P")
    structure = BlockStructure.from_blk(blk)  # type: ignore[arg-type]
    p_m, q_m = structure.m_shape
    if P.noutputs != p_m + nmeas or P.ninputs != q_m + ncon:
        raise RobustControlError(
            f"musyn: P has {P.noutputs} outputs and {P.ninputs} inputs; BLK "
            f"{structure.as_blk.tolist()} needs {p_m} + nmeas={nmeas} outputs and "
            f"{q_m} + ncon={ncon} inputs"
        )
    if max_iter < 1 or not 0.0 <= tol < 1.0 or max_fit_order < 0 or fit_tol <= 0:
        raise RobustControlError(
            f"musyn: need max_iter >= 1, 0 <= tol < 1, max_fit_order >= 0, fit_tol > 0; got "
            f"{max_iter}, {tol}, {max_fit_order}, {fit_tol}"
        )
    if fit_order != "auto" and (not isinstance(fit_order, int) or fit_order < 0):
        raise RobustControlError(f"musyn: fit_order must be 'auto' or an int >= 0: {fit_order!r}")
    if (reduce[0] is not None and reduce[1] is not None) or not (reduce[1] or 0) >= 0:
        raise RobustControlError(f"musyn: give reduce_order or reduce_tol (>= 0), not both; "
                                 f"got {reduce}")
    return structure


def _iterate(prob: DKProblem, w: FloatArray, max_iter: int, tol: float) -> tuple[
    list[MusynIteration], DKBest, FloatArray
]:
    """Run the sb10yd D-K iterations; returns the history, the best iteration and the grid."""
    fits: list[control.StateSpace] | None = None
    history: list[MusynIteration] = []
    best: DKBest | None = None
    for it in range(1, max_iter + 1):
        t0 = time.perf_counter()
        hres = _k_step(prob, fits, history, it)
        if hres is None:
            break
        bounds, w, new_fits, rec = _mu_d_step(prob, hres, w, it, t0)
        history.append(rec)
        report(rec, prob.verbose)
        if best is None or bounds.peak < best.mu:
            best = DKBest(bounds.peak, hres.K, it, fits, new_fits, hres.gamma)
        fits = new_fits
        if converged(history, tol):
            break
    assert best is not None
    return history, best, w


def _k_step(prob: DKProblem, fits: list[control.StateSpace] | None,
            history: list[MusynIteration], it: int) -> HinfResult | None:
    """K step: verified H-inf synthesis on ``D_L P D_R`` (None: a later step failed, stop)."""
    ps = scaled_plant(prob.P, fits, prob.layout)
    kopts = dict(prob.hopts)
    if history and "gamma_max" not in prob.hopts:  # the previous K gives ~mu_fit on this plant
        kopts.update(gamma_max=1.05 * history[-1].mu_fit, gamma_min=0.8 * history[-1].mu_fit)
    try:
        return hinfsyn_verified(ps, prob.nmeas, prob.ncon, **kopts)
    except (SynthesisError, RobustControlError) as exc:
        if not history:
            raise
        # a later step can fail (a fitted D pole at the origin): keep the best, stop
        _LOG.warning("musyn: stopping at iteration %d, K step failed: %s", it, exc)
        if prob.verbose:
            print(f"{it:5d}  K step failed on the scaled plant, stopping: {exc}")
        return None


def _mu_d_step(prob: DKProblem, hres: HinfResult, w: FloatArray, it: int, t0: float) -> tuple[
    MuBounds, FloatArray, list[control.StateSpace], MusynIteration
]:
    """Mu step on ``F_l(P, K)`` and D step; returns bounds, grid [rad/s], fits and the record.

    ``t0`` is the iteration's start (``time.perf_counter()``) for the record's wall time.
    """
    k = hres.K
    cl = prob.P.lft(k, nu=prob.ncon, ny=prob.nmeas)
    bounds, m, w = analyze(cl, prob.structure, w, prob.dt)
    new_fits, orders, mu_fit = fit_scalings(
        np.asarray(bounds.d), m, w, prob.layout, prob.fit_order, prob.max_fit_order,
        prob.fit_tol, prob.discrete, prob.dt or 1.0,
    )
    rec = MusynIteration(it, hres.gamma, bounds.peak, bounds.peak_lower, mu_fit, orders,
                         k.nstates, time.perf_counter() - t0)
    return bounds, w, new_fits, rec


def _finish(prob: DKProblem, history: list[MusynIteration], best: DKBest, w: FloatArray,
            reduce_order: int | None, reduce_tol: float | None) -> MusynResult:
    """Reduce (optionally) and re-check the best controller, then certify it."""
    k_final: control.StateSpace = best.K
    if reduce_order is not None:
        k_final = balred(k_final, int(reduce_order))
    elif reduce_tol is not None:
        k_final = reduce_to_tolerance(prob.P, k_final, prob.nmeas, prob.ncon, prob.structure,
                                      w, prob.dt, reduce_tol)
    cl = prob.P.lft(k_final, nu=prob.ncon, ny=prob.nmeas)
    if not is_stable(cl):
        raise SynthesisError(
            f"musyn: the {'' if k_final is best.K else 'reduced '}controller of iteration "
            f"{best.it} (order {k_final.nstates}) does not stabilize F_l(P, K)"
        )
    bounds, _, w = analyze(cl, prob.structure, w, prob.dt)
    candidates = [best.fits_used, best.fits_after] + (
        [best.fits_wide] if best.fits_wide is not None else [])
    gamma = min(certify(prob.P, k_final, prob.nmeas, prob.ncon, f, prob.layout)
                for f in candidates)
    return MusynResult(K=k_final, mu_peak=bounds.peak, gamma=gamma, history=history,
                       best_iteration=best.it, omega=w, bounds=bounds)
