"""Upper bound of the structured singular value: SLICOT AB13MD through slycot.

The Fan, Tits & Doyle (1991) D-G scaling bound on the padded, split structure of
:meth:`BlockStructure.ab13md_structure`, warm-started across frequencies with the previous
frequency's ``X``. Used by :func:`controllers.robust.mu.mussv.mussv`; see ``docs/robust-mu.md``.
"""

from __future__ import annotations

import numpy as np
import slycot

from controllers.robust._types import ComplexArray, FloatArray, IntArray
from controllers.robust.errors import RobustControlError, SynthesisError
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["ab13md_bound", "upper_bounds"]

_WARM_BOX = 4.0  # a warm AB13MD call whose D^2 moved by more than this factor is redone cold


def _check_ab13md_args(z: ComplexArray, nblock: IntArray,
                       itype: IntArray, x: FloatArray | None) -> None:
    """Everything AB13MD checks, checked first (a SLICOT parameter error kills the process)."""
    n = z.shape[0]
    if z.ndim != 2 or z.shape != (n, n) or n < 1:
        raise RobustControlError(f"AB13MD needs a square non-empty matrix, got {z.shape}")
    if not np.all(np.isfinite(z)):
        raise RobustControlError("M has NaN or infinite entries")
    if nblock.size < 1 or np.any(nblock < 1) or int(nblock.sum()) != n:
        raise RobustControlError(f"AB13MD blocks {nblock.tolist()} must be >= 1 and sum to {n}")
    if np.any((itype != 1) & (itype != 2)) or np.any((itype == 1) & (nblock != 1)):
        raise RobustControlError(f"AB13MD types {itype.tolist()}: 1 (real, size 1) or 2")
    mr = int(np.count_nonzero(itype == 1))
    if x is not None and x.shape != (nblock.size + mr - 1,):
        raise RobustControlError(f"AB13MD X must have length {nblock.size + mr - 1}")


def _warm_x(x: FloatArray | None, itype: IntArray) -> FloatArray | None:
    """Sanitize a previous AB13MD ``X`` for a warm start (None: start cold).

    ``X = [d_2^2 .. d_m^2, g_1 .. g_mr]``. AB13MD divides the G part by the warm D^2 and runs
    a barrier method from there: a G far outside its barrier box makes the line search loop
    forever (seen on a 10x10 sweep), so the scaled G is clipped to [-1, 1].
    """
    if x is None or not np.all(np.isfinite(x)):
        return None
    m = itype.size
    dsq = x[: m - 1]
    if np.any(dsq <= 0):
        return None
    out = x.copy()
    d2_real = np.concatenate([[1.0], dsq])[itype == 1]
    out[m - 1 :] = np.clip(x[m - 1 :] / d2_real, -1.0, 1.0) * d2_real
    return out


def ab13md_bound(
    z: ComplexArray,
    nblock: IntArray,
    itype: IntArray,
    x: FloatArray | None = None,
) -> tuple[float, FloatArray, FloatArray, FloatArray | None]:
    """One validated AB13MD call on a square (padded, split) problem.

    Parameters
    ----------
    z : ndarray of complex, shape (N, N)
        The (padded) matrix.
    nblock, itype : ndarray of int
        AB13MD's NBLOCK and ITYPE (see :meth:`BlockStructure.ab13md_structure`).
    x : ndarray, optional
        A previous call's ``X`` for a warm start. AB13MD keeps the warm D^2 within a factor
        100 of the start (its barrier box), which can leave the bound far from optimal when
        D moves; when the returned D^2 moved by more than ``_WARM_BOX`` the call is redone
        cold. A failed warm call is also redone cold.

    Returns
    -------
    bound : float
    d, g : ndarray, shape (N,)
        Per-channel D (not squared; first block 1, as SLICOT returns it) and G.
    x_out : ndarray or None
        ``X`` for the next call (None for a single block).

    """
    _check_ab13md_args(z, nblock, itype, x)
    n = z.shape[0]
    if nblock.size == 1:
        if itype[0] == 1:  # AB13MD returns 0 for any 1x1 real problem: do it ourselves.
            return float(abs(z[0, 0])), np.ones(1), np.zeros(1), None
        return float(np.linalg.norm(z, 2)), np.ones(n), np.zeros(n), None
    z = np.asfortranarray(z, dtype=complex)
    xw = _warm_x(x, itype)
    try:
        bound, d, g, xo = slycot.ab13md(z, nblock, itype, xw)
    except slycot.exceptions.SlycotError as exc:
        if xw is None:
            raise SynthesisError(f"AB13MD failed on a {n}x{n} matrix: {exc}") from exc
        return ab13md_bound(z, nblock, itype, None)
    bad = not np.isfinite(bound) or np.any(~np.isfinite(d)) or np.any(d <= 0)
    if xw is not None:
        moved = xo[: nblock.size - 1] / xw[: nblock.size - 1]
        if bad or np.any(moved < 1 / _WARM_BOX) or np.any(moved > _WARM_BOX):
            return ab13md_bound(z, nblock, itype, None)
    if bad:
        raise SynthesisError(f"AB13MD returned a non-finite bound or scaling ({bound})")
    return float(bound), d, g, xo


def upper_bounds(zpad: ComplexArray, structure: BlockStructure, warm_start: bool) -> tuple[
    FloatArray, FloatArray, FloatArray, IntArray
]:
    """AB13MD bounds and scalings at every frequency of a padded stack.

    Parameters
    ----------
    zpad : ndarray of complex, shape (nfreq, N, N)
        ``M`` padded by :meth:`BlockStructure.pad`.
    structure : BlockStructure
        The structure of Delta.
    warm_start : bool
        Start AB13MD at each frequency from the previous frequency's ``X``.

    Returns
    -------
    upper : ndarray, shape (nfreq,)
    d, g : ndarray, shape (nfreq, nscal)
        D (last block 1) and G per AB13MD block, as in
        :class:`~controllers.robust.mu.mussv.MuBounds`.
    owner : ndarray of int, shape (nscal,)
        BLK row of each column of ``d``/``g``.

    """
    nblock, itype, owner = structure.ab13md_structure()
    starts = np.concatenate([[0], np.cumsum(nblock)[:-1]])
    nf = zpad.shape[0]
    upper = np.empty(nf)
    d = np.empty((nf, nblock.size))
    g = np.zeros((nf, nblock.size))
    x: FloatArray | None = None
    for k in range(nf):
        bound, dk, gk, xk = ab13md_bound(zpad[k], nblock, itype, x if warm_start else None)
        x = xk
        upper[k] = bound
        dblk = dk[starts]
        d[k] = dblk / dblk[-1]
        g[k] = gk[starts] / dblk[-1] ** 2
    return upper, d, g, owner
