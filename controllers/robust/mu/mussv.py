"""Structured singular value bounds, like MATLAB's ``mussv``.

``mu(M) = 1 / min{ ||Delta|| : Delta structured, det(I - M Delta) = 0 }`` (0 if no such Delta).

* **Upper bound**: SLICOT AB13MD (Fan, Tits & Doyle 1991 D-G scaling bound) through slycot,
  warm-started across frequencies with the previous frequency's ``X``. Non-square full blocks
  are padded (exact), repeated scalars split into independent ones (a valid, possibly
  conservative bound); see :mod:`controllers.robust.structure.block_structure`.
* **Full scalings** (``scalings="full"``, the default ``"auto"`` when a repeated scalar block
  is present, where the split bound is conservative): the D-G bound with full Hermitian D and
  G per repeated block, one LMI per frequency solved by cvxpy with Clarabel and certified
  from the solver's scalings (:mod:`controllers.robust.mu.full`); about 0.1 s per frequency
  against AB13MD's milliseconds.
* **Lower bound**: a power iteration (Packard & Doyle 1993 for complex scalar and full blocks;
  real scalars by a vertex (sign) rule in the spirit of Young & Doyle's mixed iteration), run
  for all frequencies and restarts at once, then a second pass started from the neighbouring
  frequencies' vectors, and an eigenvalue refinement (phase Newton step for mixed problems,
  sign-flip vertex search for all-real ones) that certifies every bound: it returns ``Delta`` with
  ``det(I - M Delta) = 0`` to rounding and ``||Delta|| = 1 / lower``. All-real structures add
  an exhaustive vertex and edge (gain) search (:mod:`controllers.robust.mu.real`), which finds
  the real Delta that the power iteration misses; mixed ones a vertex (gain) search near the
  peak (:mod:`controllers.robust.mu.mixed`). See ``docs/robust-mu.md``.

The bounds live in :mod:`controllers.robust.mu.upper` and :mod:`controllers.robust.mu.lower`;
this module assembles them into :class:`MuBounds`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import control
import numpy as np
from numpy.typing import ArrayLike

from controllers.robust._types import ComplexArray, FloatArray, IntArray
from controllers.robust.errors import RobustControlError
from controllers.robust.mu.full import full_upper_bounds
from controllers.robust.mu.lower import lower_bound
from controllers.robust.mu.mixed import MAX_VERTEX_BLOCKS, mixed_vertex_search
from controllers.robust.mu.real import real_search
from controllers.robust.mu.upper import ab13md_bound, upper_bounds
from controllers.robust.statespace.freqresp import check_omega, default_grid, freqresp_batch
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["MuBounds", "mussv", "ab13md_bound"]

_DEFAULT_RESTARTS = 2  # random restarts of the lower-bound power iteration (plus one SVD start)
_DEFAULT_MAX_ITER = 30  # power-iteration cap per pass


@dataclass(frozen=True)
class MuBounds:
    """Bounds on mu over a frequency grid (or for one matrix).

    Attributes
    ----------
    upper, lower : ndarray, shape (nfreq,), or float
        Upper (AB13MD) and certified lower bounds; floats when one matrix was given.
    omega : ndarray, shape (nfreq,), or None
        The grid [rad/s]; None for a matrix or a stack given without one.
    delta : ndarray of complex, shape (nfreq, sum r, sum c) or (sum r, sum c)
        A structured Delta with ``det(I - M Delta) ~= 0`` and ``||Delta||_2 = 1 / lower``
        (all zeros where ``lower == 0``).
    d : ndarray, shape (nfreq, nscal) or (nscal,)
        AB13MD's D scaling, one positive real magnitude per AB13MD block (``nscal ==
        nblocks`` unless repeated scalars were split; ``scaling_owner`` maps columns to BLK
        rows). ``d[k, i]`` is D itself (not D^2): ``D_k = diag(d[k, i] I)``, normalized so the
        LAST block has ``d = 1``. Then ``||D_out M D_in^{-1}|| <= upper`` when ``g == 0``,
        with ``D_out = diag(d_i I_{c_i})`` on M's rows and ``D_in = diag(d_i I_{r_i})``.
    g : ndarray, same shape as ``d``
        AB13MD's G scaling of the real scalars (0 for complex blocks), scaled consistently
        with ``d`` (the certificate is homogeneous in (D^2, G)).
    peak : float
        Largest upper bound.
    peak_omega : float or None
        Frequency [rad/s] of ``peak`` (None without a grid).
    peak_lower : float
        Largest lower bound.
    scaling_owner : ndarray of int, shape (nscal,)
        BLK row of each column of ``d``/``g``.
    split_upper : ndarray, shape (nfreq,), or float, or None
        The split (AB13MD) bound where ``upper`` used full scalings (None otherwise).
    d_full, g_full : ndarray of complex, shape (nfreq, N, N), or None
        The full scalings certifying ``upper`` on the padded problem (NaN at frequencies
        where the LMI did not improve on the split bound); None without full scalings.

    """

    upper: FloatArray | float
    lower: FloatArray | float
    omega: FloatArray | None
    delta: ComplexArray
    d: FloatArray
    g: FloatArray
    peak: float
    peak_omega: float | None
    peak_lower: float
    scaling_owner: IntArray = field(repr=False)
    blk: BlockStructure = field(repr=False)
    split_upper: FloatArray | float | None = field(default=None, repr=False)
    d_full: ComplexArray | None = field(default=None, repr=False)
    g_full: ComplexArray | None = field(default=None, repr=False)



def _as_stack(
    m: ArrayLike | control.StateSpace, omega: ArrayLike | None
) -> tuple[ComplexArray, FloatArray | None, bool]:
    """``M`` as a ``(nfreq, p, q)`` stack, its grid [rad/s] (or None), and "one matrix given"."""
    if isinstance(m, control.StateSpace):
        wss = default_grid(m) if omega is None else check_omega(omega)
        return freqresp_batch(m, wss), wss, False
    if isinstance(m, (control.TransferFunction, control.LTI)):
        raise RobustControlError("convert transfer functions with control.ss() first")
    arr = np.asarray(m, dtype=complex)
    if arr.ndim == 2:
        if omega is not None:
            raise RobustControlError("omega is meaningless for a single constant matrix")
        return arr[None], None, True
    if arr.ndim != 3:
        raise RobustControlError(
            f"M must be a matrix, a (nfreq, p, q) stack or a StateSpace, got shape {arr.shape}"
        )
    if omega is None:
        return arr, None, False
    grid = check_omega(omega)
    if grid.size != arr.shape[0]:
        raise RobustControlError(f"omega has {grid.size} points but M has {arr.shape[0]}")
    return arr, grid, False


_MIXED_BAND = 0.9  # mixed vertex search where upper >= band * peak and lower < band * upper


def _real_searches(zpad: ComplexArray, structure: BlockStructure, upper: FloatArray,
                   low: FloatArray, delta: ComplexArray,
                   seed: int | np.random.Generator) -> tuple[FloatArray, ComplexArray]:
    """Improve the power iteration's bound where real blocks defeat it (better one kept).

    All-real structures: vertex and edge search everywhere. Mixed ones (at most
    ``MAX_VERTEX_BLOCKS`` real blocks): vertex search where the upper bound is near its peak
    and the gap is large (it costs a few dozen complex lower bounds per frequency).
    """
    kinds = [b.kind for b in structure.blocks]
    if all(k == "real" for k in kinds):
        low_r, delta_r = real_search(zpad, structure, upper)
    elif "real" in kinds and kinds.count("real") <= MAX_VERTEX_BLOCKS:
        where = np.flatnonzero((upper >= _MIXED_BAND * np.max(upper))
                               & (low < _MIXED_BAND * upper))
        low_r, delta_r = np.zeros_like(low), np.zeros_like(delta)
        if where.size:
            lo_m, d_m = mixed_vertex_search(
                zpad[where], structure, upper[where],
                lambda s, st: lower_bound(s, st, restarts=1, max_iter=20, seed=seed))
            low_r[where], delta_r[where] = lo_m, structure.unpad_delta(d_m)
    else:
        return low, delta
    better = low_r > low
    return np.where(better, low_r, low), np.where(better[:, None, None], delta_r, delta)


def mussv(
    m: ArrayLike | control.StateSpace,
    blk: BlockStructure | ArrayLike,
    omega: ArrayLike | None = None,
    *,
    lower: bool = True,
    warm_start: bool = True,
    restarts: int = _DEFAULT_RESTARTS,
    max_iter: int = _DEFAULT_MAX_ITER,
    seed: int | np.random.Generator = 0,
    scalings: Literal["auto", "split", "full"] = "auto",
) -> MuBounds:
    """Upper and lower bounds on the structured singular value, like MATLAB's ``mussv``.

    Long only because of its parameter docs (the body is 45 lines).

    Parameters
    ----------
    m : array_like or control.StateSpace
        A complex ``(sum c_i, sum r_i)`` matrix, a stack ``(nfreq, sum c_i, sum r_i)``, or a
        StateSpace evaluated on ``omega`` (default :func:`default_grid`).
    blk : BlockStructure or array_like
        MATLAB BLK rows (see :mod:`controllers.robust.structure.block_structure`).
    omega : array_like, optional
        Frequencies [rad/s], finite and > 0; required length ``nfreq`` for a stack.
    lower : bool
        Compute the lower bound and its Delta (False: ``lower`` is all zeros).
    warm_start : bool
        Start AB13MD at each frequency from the previous frequency's solution.
    restarts : int
        Random restarts of the power iteration (the SVD start is always run).
    max_iter : int
        Power-iteration cap per pass.
    seed : int or numpy.random.Generator
        Seed of the restarts (same seed, same result).
    scalings : {"auto", "split", "full"}
        Upper bound: "split" AB13MD on the split structure; "full" the full D-G LMI
        (module docstring); "auto" full only when a repeated scalar block makes the split
        bound conservative (it is the same bound otherwise).

    Returns
    -------
    MuBounds

    """
    structure = BlockStructure.from_blk(blk)  # type: ignore[arg-type]
    stack, w, single = _as_stack(m, omega)
    structure.check_m_shape(stack.shape)
    if restarts < 0 or max_iter < 1:
        raise RobustControlError(
            f"need restarts >= 0 and max_iter >= 1, got {restarts} and {max_iter}"
        )
    if scalings not in ("auto", "split", "full"):
        raise RobustControlError(f"scalings must be 'auto', 'split' or 'full', got {scalings!r}")
    repeated = any(b.is_scalar and b.rows > 1 for b in structure.blocks)
    full = scalings == "full" or (scalings == "auto" and repeated)
    zpad = structure.pad(stack)
    upper, d, g, owner = upper_bounds(zpad, structure, warm_start)
    nf = stack.shape[0]
    if lower:
        low, delta = lower_bound(zpad, structure, restarts=restarts, max_iter=max_iter, seed=seed)
        low, delta = _real_searches(zpad, structure, upper, low, delta, seed)
    else:
        low = np.zeros(nf)
        delta = np.zeros((nf,) + structure.delta_shape, dtype=complex)
    split, d_full, g_full = None, None, None
    if full:
        split = upper
        upper, d_full, g_full = full_upper_bounds(zpad, structure, split, low)
        for arr in (split, d_full, g_full):
            arr.setflags(write=False)
    for arr in (upper, low, delta, d, g):
        arr.setflags(write=False)
    kpk = int(np.argmax(upper))
    return MuBounds(
        upper=float(upper[0]) if single else upper,
        lower=float(low[0]) if single else low,
        omega=w,
        delta=delta[0] if single else delta,
        d=d[0] if single else d,
        g=g[0] if single else g,
        peak=float(upper[kpk]),
        peak_omega=None if w is None else float(w[kpk]),
        peak_lower=float(np.max(low)),
        scaling_owner=owner,
        blk=structure,
        split_upper=None if split is None else (float(split[0]) if single else split),
        d_full=None if d_full is None else (d_full[0] if single else d_full),
        g_full=None if g_full is None else (g_full[0] if single else g_full),
    )
