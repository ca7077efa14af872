"""Mixed-mu synthesis by D-G-K iteration (Young 1996), for structures with real scalar blocks.

Complex D-K (:func:`controllers.robust.synthesis.musyn.musyn`) scales real blocks with D only, as if
they were complex. Here each iteration: (mu) the mixed bound of ``F_l(P, K)`` with its AB13MD
scalings ``D`` and ``G``; (D, G) log-magnitude fits of ``D``
(:mod:`controllers.robust.scalings.dfit`) and odd-bump fits of Young's ``G`` per real channel
(:mod:`controllers.robust.scalings.gscale`); (K) a bisection on ``beta``: the H-inf problem ``||
(D_L F_l(P, K) D_R^-1 / beta - G_s) G_h || <= 1`` (:func:`scaled_mixed_plant`), whose verified
solution certifies ``mu <= beta`` at every frequency. It starts from the complex D-K controller
(iteration 1), keeps the best iterate, and returns the mixed mu of the final closed loop certified
by the full-scaling upper bound (:func:`controllers.robust.mu.mussv.mussv` with ``scalings="full"``
near the peak).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike

from controllers.robust._types import FloatArray
from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.mu.mussv import MuBounds, mussv
from controllers.robust.scalings.dfit import DFit, initial_fit, to_systems
from controllers.robust.scalings.dscale import ChannelLayout, channel_layout
from controllers.robust.scalings.dscale import _inverse as inverse_siso
from controllers.robust.scalings.gscale import GFit, fit_g, g_systems, young_g
from controllers.robust.statespace.freqresp import check_omega, freqresp_batch
from controllers.robust.statespace.hygiene import balance_minimize, hinf_norm, is_discrete
from controllers.robust.structure.block_structure import BlockStructure
from controllers.robust.synthesis.closed_loop import default_omega
from controllers.robust.synthesis.hinf import HinfResult, hinfsyn_verified
from controllers.robust.synthesis.musyn import musyn
from controllers.robust.synthesis.records import HEADER, MusynIteration, MusynResult, report

__all__ = ["certified_mixed_mu", "dgk", "scaled_mixed_plant"]

_PEAK_WEIGHT = 8.0  # G fit weight (mu / peak)^this: the G scaling matters near the peak
_BETA_STEPS = 7  # bisection steps on beta per K step
_MAX_BUMPS = 2  # G fits tried with 1.._MAX_BUMPS bumps per real channel
_BETA_RAISES = 3  # tries of beta = 1.02, 1.07, 1.12 times the peak until one is feasible
_FULL_BAND = 0.9  # full scalings where the split bound is within this factor of its peak
_INF_OMEGA = 1e12  # the label of the w = inf point (the loop's D) [rad/s]


def dgk(P: control.StateSpace, nmeas: int, ncon: int, blk: BlockStructure | ArrayLike,
        omega: ArrayLike | None = None, max_iter: int = 5, *, fit_order: int = 2,
        verbose: bool = False, hinf_options: Mapping[str, Any] | None = None,
        start: MusynResult | control.StateSpace | None = None) -> MusynResult:
    """Mixed-mu synthesis by D-G-K iteration (module docstring).

    Long only because of its parameter docs (the body is 33 lines).

    Parameters
    ----------
    P : control.StateSpace
        Continuous generalized plant, channels as in :func:`musyn`.
    nmeas, ncon : int
        Numbers of measurements and controls.
    blk : BlockStructure or array_like
        BLK rows with at least one real scalar ``[-k, 0]``, the performance block last.
    omega : array_like, optional
        Grid [rad/s]; default as in :func:`musyn`.
    max_iter : int
        Iterations, the first being the complex D-K controller.
    fit_order : int
        Largest order of the D fits (orders 1..fit_order are tried with 1 and 2 G bumps;
        the pair that best reproduces the current loop's scaled norm is kept).
    verbose : bool
        Print the progress table (``gamma`` column: the certified ``beta`` of each K).
    hinf_options : mapping, optional
        Extra keyword arguments of :func:`hinfsyn_verified`.
    start : MusynResult or control.StateSpace, optional
        The complex D-K design to start from (default: :func:`musyn` on the structure with
        every real block made complex, on ``omega``), or a stabilizing controller K (its
        certificate is then unknown: ``gamma`` nan if it stays the best iterate).

    Returns
    -------
    MusynResult
        ``mu_peak``: the mixed mu upper bound of the best closed loop on the grid, with full
        scalings near the peak; ``gamma``: its frequency-wise certificate (the K step's
        ``beta``, or the complex D-K certificate for the first iterate).

    """
    structure = BlockStructure.from_blk(blk)  # type: ignore[arg-type]
    if not structure.has_real or is_discrete(P) or max_iter < 1:
        raise RobustControlError("dgk: needs a continuous plant, a real scalar block and "
                                 f"max_iter >= 1; got BLK {structure.as_blk.tolist()}, "
                                 f"dt={P.dt}, max_iter={max_iter}")
    w = check_omega(omega if omega is not None else default_omega(P))
    cplx = [[abs(r[0]), 0] if r[1] == 0 else list(r) for r in structure.as_blk.tolist()]
    if start is None:
        start = musyn(P, nmeas, ncon, cplx, omega=w, verbose=False, hinf_options=hinf_options)
    layout = channel_layout(structure)
    hopts = {"backoff": 1.0, **dict(hinf_options or {})}
    k, cert = (start, math.nan) if isinstance(start, control.StateSpace) else (start.K,
                                                                              start.gamma)
    history: list[MusynIteration] = []
    best: tuple[float, control.StateSpace, int, float] | None = None
    if verbose:
        print(HEADER)
    for it in range(1, max_iter + 1):
        t0 = time.perf_counter()
        cl = P.lft(k, nu=ncon, ny=nmeas)
        bounds = mussv(freqresp_batch(cl, w), structure, w, scalings="split")
        if best is None or bounds.peak < best[0]:
            best = (bounds.peak, k, it, cert)
        nxt = None if it == max_iter else _k_step(P, k, nmeas, ncon, structure, layout,
                                                  bounds, w, fit_order, hopts)
        rec = MusynIteration(it, cert, bounds.peak, bounds.peak_lower,
                             math.nan if nxt is None else nxt[3],
                             () if nxt is None else nxt[2], k.nstates, time.perf_counter() - t0)
        history.append(rec)
        report(rec, verbose)
        if nxt is None:
            break
        k, cert = nxt[0], nxt[1]
    assert best is not None
    mu, cl_bounds = certified_mixed_mu(P.lft(best[1], nu=ncon, ny=nmeas), structure, w)
    return MusynResult(K=best[1], mu_peak=mu, gamma=best[3], history=history,
                       best_iteration=best[2], omega=w, bounds=cl_bounds)


def certified_mixed_mu(cl: control.StateSpace, structure: BlockStructure,
                       w: FloatArray) -> tuple[float, MuBounds]:
    """Mixed mu peak of ``cl`` on ``w`` [rad/s] and at w = inf: split bound, full near its peak.

    At every grid point the smaller of the two upper bounds (both valid) counts; the full
    LMI runs only where the split bound is within ``_FULL_BAND`` of its peak. The loop's
    feedthrough D is the response at infinite frequency, where a grid never reaches: a
    structure whose parameters can cancel the plant's gain has its mu set there (the arm's
    masses at delta = -5: mu 0.2 at every controller, docs/robust-synthesis.md).
    """
    bounds = mussv(freqresp_batch(cl, w), structure, w, scalings="split")
    near = np.flatnonzero(np.asarray(bounds.upper) >= _FULL_BAND * bounds.peak)
    full = mussv(freqresp_batch(cl, w[near]), structure, w[near], scalings="full")
    upper = np.array(bounds.upper, dtype=float)
    upper[near] = np.minimum(upper[near], np.asarray(full.upper))
    static = np.asarray(cl.D, dtype=complex)[None]
    at_inf = min(float(mussv(static, structure, np.array([_INF_OMEGA]), scalings=kind).peak)
                 for kind in ("split", "full"))
    return max(float(np.max(upper)), at_inf), bounds


def scaled_mixed_plant(p: control.StateSpace, dfits: list[control.StateSpace],
                       gsys: dict[int, tuple[control.StateSpace, control.StateSpace]],
                       layout: ChannelLayout, beta: float) -> control.StateSpace:
    """``P~`` with ``F_l(P~, K) = (D_L F_l(P, K) D_R^-1 / beta - G_s) G_h`` (gscale docstring).

    ``dfits``: one D per scaling column but the last; ``gsys[j] = (G_s, G_h)`` of real column
    ``j`` (a single channel). Channels outside the layout (measurements, controls) pass.
    """
    one = control.ss([], [], [], [[1.0]])
    left, right = [one] * p.noutputs, [one] * p.ninputs
    for j, f in enumerate(dfits):
        finv = inverse_siso(f)
        for ch in layout.outs[j]:
            left[ch] = f * (1.0 / beta)
        for ch in layout.ins[j]:
            right[ch] = finv * gsys[j][1] if j in gsys else finv
    for ch in layout.outs[-1]:
        left[ch] = one * (1.0 / beta)
    scaled = control.append(*left) * p * control.append(*right)
    for j, (gs, _) in gsys.items():
        o, i = layout.outs[j][0], layout.ins[j][0]
        sel_o = np.zeros((p.noutputs, 1))
        sel_o[o, 0] = 1.0
        sel_i = np.zeros((1, p.ninputs))
        sel_i[0, i] = 1.0
        scaled = scaled - control.ss([], [], [], sel_o) * gs * control.ss([], [], [], sel_i)
    return balance_minimize(scaled)


def _fits(p: control.StateSpace, k: control.StateSpace, structure: BlockStructure,
          layout: ChannelLayout, bounds: MuBounds, w: FloatArray, max_order: int) -> tuple[
    list[control.StateSpace], dict[int, GFit], float
]:
    """D and G fits checked on the current loop; the best ``(D systems, G fits, nu)``.

    Every D order 1..``max_order`` and 1..``_MAX_BUMPS`` bumps are tried; ``nu`` is the H-inf
    norm of the current ``K`` on the scaled plant at ``beta`` = the mu peak (1 for exact
    scalings; the K step then starts its bisection at ``nu`` times the peak).
    """
    d, g, upper = np.asarray(bounds.d), np.asarray(bounds.g), np.asarray(bounds.upper)
    peak = bounds.peak
    weight = (upper / peak) ** _PEAK_WEIGHT
    _, _, owner = structure.ab13md_structure()
    real_cols = [j for j in range(d.shape[1] - 1)
                 if structure.blocks[int(owner[j])].kind == "real"]
    best: tuple[list[control.StateSpace], dict[int, GFit], float] | None = None
    for order in range(1, max(max_order, 1) + 1):
        dsys = to_systems(DFit(np.stack([initial_fit(np.log(d[:, j]), w, order)
                                         for j in range(d.shape[1] - 1)]), order))
        for nb in range(1, _MAX_BUMPS + 1):
            gfits = {j: fit_g(young_g(d[:, j], g[:, j], peak), w, weight, nb) for j in real_cols}
            gsys = {j: g_systems(f) for j, f in gfits.items()}
            nu = hinf_norm(scaled_mixed_plant(p, dsys, gsys, layout, peak).lft(
                k, nu=k.noutputs, ny=k.ninputs))[0]  # nu: K outputs (controls)
            if best is None or nu < best[2]:
                best = (dsys, gfits, nu)
    assert best is not None
    return best


def _k_step(p: control.StateSpace, k: control.StateSpace, nmeas: int, ncon: int,
            structure: BlockStructure, layout: ChannelLayout, bounds: MuBounds, w: FloatArray,
            fit_order: int, hopts: dict[str, Any]) -> tuple[
    control.StateSpace, float, tuple[int, ...], float
] | None:
    """D and G fits (:func:`_fits`), then the smallest verified ``beta``.

    Returns ``(K, beta, D orders, nu * peak)`` (the fitted scaled peak of the current K).
    """
    peak = bounds.peak
    dsys, gfits, nu = _fits(p, k, structure, layout, bounds, w, fit_order)
    if not np.isfinite(nu):
        return None

    def attempt(beta: float) -> HinfResult | None:
        gsys = {j: g_systems(f.scaled(peak / beta)) for j, f in gfits.items()}
        ps = scaled_mixed_plant(p, dsys, gsys, layout, beta)
        try:
            return hinfsyn_verified(ps, nmeas, ncon, **{**hopts, "gamma_max": 1.0,
                                                        "gamma_min": 0.9, "raise_gamma": False})
        except (SynthesisError, RobustControlError):
            return None

    lo, hi, found = 0.7 * peak, 1.02 * max(nu, 1.0) * peak, None
    for _ in range(_BETA_RAISES):  # a feasible beta first (the fits cost a little)
        found = attempt(hi)
        if found is not None:
            break
        lo, hi = hi, hi * 1.05
    if found is None:
        return None
    for _ in range(_BETA_STEPS):
        mid = float(np.sqrt(lo * hi))
        cand = attempt(mid)
        if cand is None:
            lo = mid
        else:
            hi, found = mid, cand
    return found.K, hi, tuple(f.nstates for f in dsys), nu * peak
