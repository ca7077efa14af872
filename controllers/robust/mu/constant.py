"""Scaled small-gain bound with constant D on chosen blocks: a certificate for time-varying Delta.

A mu upper bound with frequency-dependent D scalings certifies robustness against LTI (frozen)
blocks only. For a block that varies in time (a switching activation, a turning normal) or is
nonlinear with a norm bound, the scaled small-gain theorem needs a scaling that commutes with
the block as an operator: a constant ``d_i I``. This module computes

    beta = inf_D max_w sigma_max(D_out(w) N(jw) D_in(w)^-1),

where ``D = diag(d_i I)`` has ``d_i`` constant over frequency on the chosen ``constant`` blocks
and free at every frequency (mu-style) on the others (LTI blocks, e.g. a parametric error).
``beta < 1`` gives robust stability (and, with the performance block held constant, robust
performance as an induced L2 gain) against every structured Delta of norm <= 1 whose constant-D
blocks are arbitrary time-varying operators and whose other blocks are LTI. With every block
constant it is the constant-D bound of Shamma (1994), exact for LTV structured uncertainty.

**Algorithm.** ``log sigma_max(e^X M e^-X)`` is jointly convex in the diagonal ``X`` (Sezginer and
Overton 1990), so the problem is convex in the log-scalings: the constant ones (all but the last,
which is 1) and, at every frequency, the free ones. It is solved by a cutting-plane method with a
trust region (Kelley's LP model of ``max_k log sigma_k``, one exact subgradient cut per frequency
and iterate, from the top singular pair) on an active set of frequencies; every other frequency
gets its free scalings from AB13MD on ``D_c N D_c^-1`` with the constant blocks merged into one
full block, and joins the active set while it exceeds the bound. The start is the frequency-wise
(mu) D at the peak of its bound. The bound returned is ``sigma_max`` evaluated with the returned
D, never a solver's claim. With every block constant and a state-space N, the peak between grid
points is checked by ``ab13dd`` on ``D N D^-1`` (a static scaling); its peak frequency joins the
grid until the two agree, and the certified bound is that H-inf norm; an unstable N has bound inf.

Conservative choices (each still a valid bound): real scalars get D only (no G), a repeated
scalar ``delta I_k`` a scalar ``d I_k``. See ``docs/robust-synthesis.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import control
import numpy as np
from numpy.typing import ArrayLike

from controllers.robust._types import ComplexArray, FloatArray
from controllers.robust.errors import RobustControlError
from controllers.robust.mu.block_scalings import REACH, ScalingProblem, scaled_system
from controllers.robust.mu.convex_search import minimize_max
from controllers.robust.mu.mussv import MuBounds
from controllers.robust.statespace.freqresp import check_omega, default_grid, freqresp_batch
from controllers.robust.statespace.hygiene import hinf_norm, is_stable
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["ConstantDBound", "constant_d_bound", "scaled_system"]

_BAND = 0.3  # frequencies with g_k >= (1 - band) * max join the active set
_CONFIRM_ROUNDS = 4  # ab13dd peaks added to the grid at most this often
_CONFIRM_RTOL = 1e-6


@dataclass(frozen=True)
class ConstantDBound:
    """A scaled small-gain bound with constant D on some blocks (module docstring).

    Attributes
    ----------
    bound : float
        The certified bound: ``max_k sigma_max(D_k N_k D_k^-1)`` with the returned D, or, when
        ``confirmed``, the ``ab13dd`` H-inf norm of the constant-scaled state space (every
        frequency, not only the grid).
    grid_bound : float
        ``max_k sigma[k]`` on the (final) grid.
    peak_omega : float or None
        Frequency of the bound [rad/s] (ab13dd's when confirmed); None for a matrix.
    omega : ndarray or None
        The final grid [rad/s] (the given one plus refinement points); None for a matrix.
    sigma : ndarray, shape (nfreq,)
        ``sigma_max(D N D^-1)`` at each grid frequency.
    d : ndarray, shape (nfreq, nblocks)
        ``d[k, i]``: the scaling of BLK row ``i`` at frequency ``k`` (the same at every ``k`` for
        a constant block), applied as ``diag(d_i I_{c_i})`` on N's outputs and
        ``diag(d_i I_{r_i})`` on its inputs; the last constant block has ``d = 1``.
    constant : tuple of int
        The BLK rows whose scaling is constant over frequency.
    confirmed : bool
        Whether the peak was confirmed on the state-space system by ``ab13dd`` (only when
        every block is constant and N was given as a ``StateSpace``).
    lti_peak : float
        Peak over the grid of the frequency-wise D bound (every block free): a lower bound of
        ``grid_bound`` and, for complex structures, the mu upper bound.

    """

    bound: float
    grid_bound: float
    peak_omega: float | None
    omega: FloatArray | None
    sigma: FloatArray
    d: FloatArray
    constant: tuple[int, ...]
    confirmed: bool
    lti_peak: float
    blk: BlockStructure = field(repr=False)


def _bundle(prob: ScalingProblem, stack: ComplexArray, xv: FloatArray, xf: FloatArray,
            tol: float) -> tuple[FloatArray, FloatArray]:
    """Minimize ``max_k log sigma_k`` over ``(xv, xf)`` on ``stack`` (cutting planes)."""
    nk, nv, nfr = stack.shape[0], len(prob.vary), len(prob.free)
    cols = nv + np.arange(nk)[:, None] * nfr + np.arange(nfr)[None, :]  # x_f(k) in y

    def evaluate(y: FloatArray) -> tuple[FloatArray, FloatArray]:
        phi, grad = prob.cuts(stack, prob.scalings(y[:nv], y[nv:].reshape(nk, nfr)))
        jac = np.zeros((nk, y.size))
        jac[:, :nv] = grad[:, prob.vary]
        jac[np.arange(nk)[:, None], cols] = grad[:, prob.free]
        return phi, jac

    y, _ = minimize_max(evaluate, np.concatenate([xv, xf.reshape(-1)]), tol, reach=REACH)
    return y[:nv], y[nv:].reshape(nk, nfr)


def _start(prob: ScalingProblem, stack: ComplexArray,
           mu: MuBounds | None) -> tuple[FloatArray, FloatArray, float]:
    """Constants from the frequency-wise optimal D at its peak, free ones for them, that peak."""
    if mu is None:
        upper, logd = ScalingProblem(prob.structure, ()).inner(stack, np.zeros(0))
        logd = np.hstack([logd, np.zeros((stack.shape[0], 1))])  # the last block is 1
    else:
        first = [int(np.flatnonzero(mu.scaling_owner == i)[0]) for i in range(prob.nb)]
        upper = np.atleast_1d(np.asarray(mu.upper, dtype=float))
        logd = np.log(np.asarray(mu.d).reshape(upper.size, -1))
        logd = logd[:, first]
    k = int(np.argmax(upper))
    xv = logd[k, prob.vary] - logd[k, prob.ref[-1]]
    return xv, prob.inner(stack, xv)[1], float(upper[k])


def _optimize(prob: ScalingProblem, stack: ComplexArray, xv: FloatArray, xf: FloatArray,
              tol: float) -> tuple[FloatArray, FloatArray]:
    """The bound's scalings: cutting planes on an active set, grown while a frequency exceeds."""
    sig = prob.sigma(stack, prob.scalings(xv, xf))
    active = np.flatnonzero(sig >= (1.0 - _BAND) * sig.max())
    while True:
        xv, xf_a = _bundle(prob, stack[active], xv, xf[active], tol)
        top = float(np.max(prob.sigma(stack[active], prob.scalings(xv, xf_a))))
        g, xf_new = prob.inner(stack, xv)
        xf[active] = xf_a
        better = prob.sigma(stack, prob.scalings(xv, xf_new)) < prob.sigma(
            stack, prob.scalings(xv, xf))
        xf = np.where(better[:, None], xf_new, xf)
        extra = np.setdiff1d(np.flatnonzero(g >= (1.0 - _BAND) * top), active)
        if not np.any(g[extra] > top * (1.0 + tol)):
            return xv, xf
        active = np.union1d(active, extra)


def _stack(m: ArrayLike | control.StateSpace,
           omega: ArrayLike | None) -> tuple[ComplexArray, FloatArray | None]:
    if isinstance(m, control.StateSpace):
        w = default_grid(m) if omega is None else check_omega(omega)
        return freqresp_batch(m, w), w
    arr = np.asarray(m, dtype=complex)
    if arr.ndim == 2 and omega is None:
        return arr[None], None
    if arr.ndim != 3 or omega is None:
        raise RobustControlError("constant_d_bound: give a StateSpace, a matrix, or a "
                                 "(nfreq, p, q) stack with its omega")
    w = check_omega(omega)
    if w.size != arr.shape[0]:
        raise RobustControlError(f"omega has {w.size} points but M has {arr.shape[0]}")
    return arr, w


def constant_d_bound(m: ArrayLike | control.StateSpace, blk: BlockStructure | ArrayLike,
                     omega: ArrayLike | None = None, *, constant: Sequence[int] | None = None,
                     tol: float = 1e-5, confirm: bool = True,
                     mu: MuBounds | None = None) -> ConstantDBound:
    """The scaled small-gain bound with constant D on ``constant`` blocks (module docstring).

    Long only because of its parameter docs (the body is 38 lines).

    Parameters
    ----------
    m : control.StateSpace or array_like
        N as a StateSpace (evaluated on ``omega``, default :func:`default_grid`), one complex
        ``(sum c_i, sum r_i)`` matrix, or a stack ``(nfreq, ...)`` with its ``omega``.
    blk : BlockStructure or array_like
        MATLAB BLK rows.
    omega : array_like, optional
        Frequencies [rad/s], > 0.
    constant : sequence of int, optional
        BLK rows (0-based) whose scaling is constant over frequency (time-varying blocks);
        default every block. ``()``: every block free (the frequency-wise D bound of mu).
    tol : float
        Tolerance of the searches in ``log d``.
    confirm : bool
        With every block constant and a StateSpace ``m``: confirm the peak by ``ab13dd``.
    mu : MuBounds, optional
        ``mussv`` of the same N on the same grid, when already computed: its D starts the
        search and its peak is ``lti_peak`` (otherwise AB13MD is run once more).

    Returns
    -------
    ConstantDBound

    """
    structure = BlockStructure.from_blk(blk)  # type: ignore[arg-type]
    const = tuple(range(structure.nblocks)) if constant is None else tuple(
        sorted({int(i) for i in constant}))
    if any(not 0 <= i < structure.nblocks for i in const) or not tol > 0:
        raise RobustControlError(f"constant_d_bound: constant rows {const} must lie in "
                                 f"0..{structure.nblocks - 1} and tol > 0, got tol={tol}")
    stack, w = _stack(m, omega)
    structure.check_m_shape(stack.shape)
    prob = ScalingProblem(structure, const)
    xv, xf, lti = _start(prob, stack, mu)
    ss = m if isinstance(m, control.StateSpace) and confirm and not prob.free else None
    hinf, fpeak = float("nan"), float("nan")
    for _ in range(_CONFIRM_ROUNDS):
        if prob.vary:
            xv, xf = _optimize(prob, stack, xv, xf, tol)
        else:  # one constant block at most: a common factor, the frequencies decouple
            xf = prob.inner(stack, xv)[1]
        if ss is None or w is None:
            break
        hinf, fpeak = hinf_norm(scaled_system(ss, structure, prob.scalings(xv, xf[:1])[0]))
        sig = prob.sigma(stack, prob.scalings(xv, xf))
        if not (np.isfinite(fpeak) and fpeak > 0) or hinf <= sig.max() * (1 + _CONFIRM_RTOL):
            break
        w = np.append(w, fpeak)
        stack, xf = np.concatenate([stack, freqresp_batch(ss, w[-1:])]), np.vstack([xf, xf[:1]])
    order = np.arange(stack.shape[0]) if w is None else np.argsort(w)
    d = prob.scalings(xv, xf)[order]
    sigma = prob.sigma(stack[order], d)
    k = int(np.argmax(sigma))
    confirmed = ss is not None and np.isfinite(hinf)
    bound, peak = float(sigma[k]), None if w is None else float(w[order][k])
    if confirmed and hinf > bound * (1 + _CONFIRM_RTOL):
        bound, peak = hinf, fpeak
    if isinstance(m, control.StateSpace) and not is_stable(m):
        bound = float("inf")  # a small-gain bound of an unstable loop certifies nothing
    return ConstantDBound(bound=bound, grid_bound=float(sigma[k]), peak_omega=peak,
                          omega=None if w is None else w[order], sigma=sigma, d=d,
                          constant=const, confirmed=confirmed, lti_peak=lti, blk=structure)
