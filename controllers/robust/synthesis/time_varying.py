"""D-K against time-varying blocks: the D scalings held constant over frequency on chosen blocks.

The ``constant_blocks=`` option of :func:`controllers.robust.synthesis.musyn.musyn`. Each
iteration: (K) verified H-inf synthesis on ``D_L P D_R``, whose scalings are static gains on the
constant blocks and fitted SISO ``D_j(s)`` on the others; (D) the scaled small-gain bound of
``F_l(P, K)`` with constant D on the chosen blocks and on the performance block (last, ``D = 1``)
and frequency-dependent D on the rest (:func:`controllers.robust.mu.constant.constant_d_bound`);
its constant scalings become static gains (order 0, exact), its free ones are fitted as on the
sb10yd path (:func:`controllers.robust.scalings.dscale.fit_scalings`, on the loop already scaled
by the constants). The K step is tried again with the constant scalings moved on along their
last step (``_STEPS``), kept while gamma falls. The iteration with the lowest bound is kept, and
musyn's certificate (``ab13dd`` of the scaled loop) is then a certificate of that bound at every
frequency: robust stability and performance (as an induced L2 gain) against time-varying
constant-D blocks.
``mu_upper`` of each record stays the LTI mu (``mussv``); ``mu_fit`` is the fitted bound, ``step``
the extrapolation the iteration's own K step used. See ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import control
import numpy as np

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.mu.constant import ConstantDBound, constant_d_bound
from controllers.robust.mu.mussv import MuBounds
from controllers.robust.scalings.dscale import ChannelLayout, fit_scalings
from controllers.robust.synthesis.closed_loop import analyze
from controllers.robust.synthesis.hinf import HinfResult
from controllers.robust.synthesis.records import DKBest, DKProblem, MusynIteration, report

__all__ = ["constant_d_step", "iterate_constant"]

_STEPS = (2.0, 5.0)  # extrapolations of the constant scalings tried after the plain K step
KStep = Callable[[DKProblem, list[control.StateSpace] | None, list[MusynIteration], int],
                 HinfResult | None]


def constant_d_step(prob: DKProblem, m: ComplexArray, w: FloatArray, constant: tuple[int, ...],
                    mu: MuBounds | None = None) -> tuple[list[control.StateSpace],
                                                         tuple[int, ...], float, ConstantDBound]:
    """The D step: the bound on ``m`` (responses on ``w`` [rad/s]) and its scalings as systems.

    ``mu``: ``mussv`` of ``m`` on ``w`` when the mu step computed it (it starts the search).

    Returns the scalings (one per scaling column but the last: a static gain on a constant
    block, a fitted ``D_j(s)`` on a free one), their orders, the peak of the fitted bound on
    ``w`` and the bound itself (constant D on ``constant`` and on the last block).
    """
    held = tuple(sorted(set(constant) | {prob.structure.nblocks - 1}))
    res = constant_d_bound(m, prob.structure, w, constant=held, confirm=False, mu=mu)
    owner = prob.structure.ab13md_structure()[2]
    dcol = res.d[:, owner]  # one column per scaling column of the layout
    left, right = np.ones(m.shape[1]), np.ones(m.shape[2])
    free = [j for j in range(owner.size - 1) if owner[j] not in held]
    for j in range(owner.size - 1):
        if owner[j] in held:
            left[list(prob.layout.outs[j])] = dcol[0, j]
            right[list(prob.layout.ins[j])] = dcol[0, j]
    pre = left[None, :, None] * m / right[None, None, :]
    sub = ChannelLayout(tuple(prob.layout.outs[j] for j in free) + ((),),
                        tuple(prob.layout.ins[j] for j in free) + ((),))
    fitted, orders, mu_fit = fit_scalings(
        np.column_stack([dcol[:, free], np.ones(w.size)]), pre, w, sub, prob.fit_order,
        prob.max_fit_order, prob.fit_tol, prob.discrete, prob.dt or 1.0)
    fits: list[control.StateSpace] = []
    out_orders: list[int] = []
    for j in range(owner.size - 1):
        if owner[j] in held:
            fits.append(control.ss([], [], [], [[float(dcol[0, j])]], prob.dt or 0))
            out_orders.append(0)
        else:
            fits.append(fitted[free.index(j)])
            out_orders.append(orders[free.index(j)])
    return fits, tuple(out_orders), mu_fit, res


def _extrapolate(new: list[control.StateSpace], old: list[control.StateSpace], beta: float,
                 dt: float | None) -> list[control.StateSpace]:
    """The constant scalings moved on along their last step, ``d (d / d_old)^beta``."""
    out = []
    for f_new, f_old in zip(new, old, strict=True):
        if f_new.nstates == 0 and f_old.nstates == 0:
            d_new, d_old = float(f_new.D[0, 0]), float(f_old.D[0, 0])
            f_new = control.ss([], [], [], [[d_new * (d_new / d_old) ** beta]], dt or 0)
        out.append(f_new)
    return out


def _k_steps(prob: DKProblem, fits: list[control.StateSpace] | None,
             used: list[control.StateSpace] | None, history: list[MusynIteration], it: int,
             k_step: KStep) -> tuple[HinfResult | None, list[control.StateSpace] | None, float]:
    """The K step on the fitted scalings, then on extrapolated ones while gamma keeps falling.

    Plain D-K creeps when the constant scalings drift slowly (about 1 % a step on the arm);
    moving them on along their last step (``_STEPS``) lets the K step follow the drift. Returns
    the K step kept, the scalings it used and the extrapolation (0: the plain fits).
    """
    hres = k_step(prob, fits, history, it)
    chosen, step = fits, 0.0
    if hres is None or fits is None or used is None:
        return hres, chosen, step
    for beta in _STEPS:
        trial = _extrapolate(fits, used, beta, prob.dt)
        cand = k_step(prob, trial, history, it)
        if cand is None or cand.gamma >= hres.gamma:
            break
        hres, chosen, step = cand, trial, beta
    return hres, chosen, step


def iterate_constant(prob: DKProblem, w: FloatArray, max_iter: int, tol: float, *,
                     constant: tuple[int, ...], k_step: KStep) -> tuple[
                         list[MusynIteration], DKBest, FloatArray]:
    """Run the D-K iterations against the constant-D bound; history, best iteration, grid.

    ``k_step`` is musyn's K step (None ends the loop); the stopping rule is musyn's on the
    bound: less than ``tol`` relative improvement of the best bound over two iterations.
    """
    fits: list[control.StateSpace] | None = None  # from the last D step
    used: list[control.StateSpace] | None = None  # what the last K step was synthesized with
    history: list[MusynIteration] = []
    bests: list[float] = []
    best: DKBest | None = None
    for it in range(1, max_iter + 1):
        t0 = time.perf_counter()
        hres, used, step = _k_steps(prob, fits, used, history, it, k_step)
        if hres is None:
            break
        cl = prob.P.lft(hres.K, nu=prob.ncon, ny=prob.nmeas)
        bounds, m, w = analyze(cl, prob.structure, w, prob.dt)
        fits, orders, mu_fit, res = constant_d_step(prob, m, w, constant, bounds)
        rec = MusynIteration(it, hres.gamma, bounds.peak, bounds.peak_lower, mu_fit, orders,
                             hres.K.nstates, time.perf_counter() - t0, step=step)
        history.append(rec)
        report(rec, prob.verbose)
        if best is None or res.bound < best.mu:
            best = DKBest(res.bound, hres.K, it, used, fits, hres.gamma)
        bests.append(best.mu)
        if len(bests) >= 3 and bests[-3] - bests[-1] < tol * bests[-3]:
            break
    assert best is not None
    return history, best, w
