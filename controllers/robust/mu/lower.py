"""Certified lower bound of the structured singular value by power iteration.

Packard & Doyle (1993) for complex scalar and full blocks; real scalars by a vertex (sign)
rule in the spirit of Young & Doyle's mixed iteration. The iteration runs for all frequencies
and restarts at once, then a second pass starts from the neighbouring frequencies' vectors,
and an eigenvalue refinement (phase Newton step for mixed problems, sign-flip vertex search
for all-real ones) certifies every bound: it returns ``Delta`` with ``det(I - M Delta) = 0``
to rounding and ``||Delta|| = 1 / lower``. Used by :func:`controllers.robust.mu.mussv.mussv`; see
``docs/robust-mu.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controllers.robust._types import BoolArray, ComplexArray, FloatArray, IntArray
from controllers.robust.structure.block_structure import BlockStructure

__all__ = ["lower_bound"]

_NEWTON_STEPS = 6  # phase-refinement steps of the mixed lower-bound certificate
_REAL_EIG_TOL = 1e-9  # |Im lambda| <= tol |lambda|: the eigenvalue counts as real


def lower_bound(zpad: ComplexArray, structure: BlockStructure, *, restarts: int, max_iter: int,
                seed: int | np.random.Generator) -> tuple[FloatArray, ComplexArray]:
    """Certified lower bounds of mu and the achieving Delta at every frequency.

    Parameters
    ----------
    zpad : ndarray of complex, shape (nfreq, N, N)
        ``M`` padded by :meth:`BlockStructure.pad`.
    structure : BlockStructure
        The structure of Delta (repeated scalars are kept repeated).
    restarts : int
        Random restarts of the power iteration (the SVD start is always run).
    max_iter : int
        Power-iteration cap per pass.
    seed : int or numpy.random.Generator
        Seed of the restarts.

    Returns
    -------
    lower : ndarray, shape (nfreq,)
        ``1 / ||Delta||_2`` (0 where no Delta was found).
    delta : ndarray of complex, shape (nfreq, sum r, sum c)
        Structured Delta with ``det(I - M Delta) ~= 0`` (zeros where ``lower == 0``).

    """
    rng = np.random.default_rng(seed)
    low, dpad = _padded_lower_bound(zpad, structure, restarts=restarts, max_iter=max_iter,
                                    rng=rng)
    delta = structure.unpad_delta(dpad)
    norms = np.linalg.norm(delta, 2, axis=(-2, -1))
    low = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 0.0)
    return low, delta


@dataclass(frozen=True)
class _Layout:
    """Padded-coordinate layout of the (unsplit) structure for the vectorized iteration."""

    starts: IntArray  # first coordinate of each block
    owner: IntArray  # block of each coordinate
    real: BoolArray  # coordinate belongs to a real scalar block
    full: BoolArray  # coordinate belongs to a full block
    full2d: BoolArray  # (N, N): entry inside a full diagonal block
    has_real: bool
    has_complex: bool

    @classmethod
    def of(cls, structure: BlockStructure) -> _Layout:
        sizes = np.array([b.size for b in structure.blocks])
        owner = np.repeat(np.arange(sizes.size), sizes)
        kinds = np.array([b.kind for b in structure.blocks])[owner]
        full = kinds == "full"
        real = kinds == "real"
        full2d = (owner[:, None] == owner[None, :]) & full[:, None] & full[None, :]
        return cls(np.concatenate([[0], np.cumsum(sizes)[:-1]]), owner, real, full, full2d,
                   bool(real.any()), bool((~real).any()))


def _blocksum(x: ComplexArray, lay: _Layout) -> ComplexArray:
    """Sum of ``x`` over each block's coordinates (last axis)."""
    return np.add.reduceat(x, lay.starts, axis=-1)


def _align(a: ComplexArray, z: ComplexArray, lay: _Layout) -> tuple[
    ComplexArray, ComplexArray, ComplexArray, FloatArray, FloatArray
]:
    """One structured alignment step: ``b = Q a``, ``w = Q^H z`` with the best Q for (a, z).

    Complex scalars: ``q = conj(z_i^H a_i) / |z_i^H a_i|``; full blocks:
    ``Q_i = z_i a_i^H / (|z_i| |a_i|)``; real scalars: ``q = sign Re(z_i^H a_i)``.
    Returns ``(b, w, q, |a_i|, |z_i|)`` with ``q`` the scalar of each scalar block.
    """
    c = _blocksum(z.conj() * a, lay)
    na = np.sqrt(_blocksum(np.abs(a) ** 2, lay).real) + 1e-300
    nz = np.sqrt(_blocksum(np.abs(z) ** 2, lay).real) + 1e-300
    absc = np.abs(c)
    qc = np.where(absc > 0, c.conj() / np.where(absc > 0, absc, 1.0), 1.0)
    qr = np.where(c.real >= 0, 1.0, -1.0)
    q = np.where(lay.real[lay.starts], qr, qc)
    qo, ratio = q[..., lay.owner], (na / nz)[..., lay.owner]
    b = np.where(lay.full, z * ratio, qo * a)
    w = np.where(lay.full, a / ratio, np.where(lay.real, qo, qo.conj()) * z)
    b /= np.linalg.norm(b, axis=-1, keepdims=True) + 1e-300
    w /= np.linalg.norm(w, axis=-1, keepdims=True) + 1e-300
    return b, w, q, na, nz


def _power(zz: ComplexArray, b: ComplexArray, w: ComplexArray, lay: _Layout,
           max_iter: int) -> tuple[ComplexArray, ComplexArray, FloatArray]:
    """Run the power iteration on a batch; returns the final ``(a, z)`` and ``beta``."""
    zh = zz.conj().swapaxes(-1, -2)
    beta_old = np.zeros(zz.shape[0])
    for _ in range(max_iter):
        a = (zz @ b[:, :, None])[:, :, 0]
        beta = np.linalg.norm(a, axis=-1)
        a /= beta[:, None] + 1e-300
        z = (zh @ w[:, :, None])[:, :, 0]
        z /= np.linalg.norm(z, axis=-1, keepdims=True) + 1e-300
        b, w, *_ = _align(a, z, lay)
        if np.all(np.abs(beta - beta_old) <= 1e-9 * np.maximum(beta, 1e-300)):
            break
        beta_old = beta
    return a, z, beta


def _q_matrix(a: ComplexArray, z: ComplexArray, lay: _Layout) -> tuple[ComplexArray, ComplexArray]:
    """The structured ``Q`` (``||Q_i|| <= 1``) aligned with ``(a, z)``, split (real, complex)."""
    _, _, q, na, nz = _align(a, z, lay)
    zu, au = z / nz[:, lay.owner], a / na[:, lay.owner]
    outer = zu[:, :, None] * au.conj()[:, None, :]
    qfull = np.where(lay.full2d, outer, 0.0)
    diag = np.where(lay.full, 0.0, q[:, lay.owner])
    n = a.shape[1]
    qr = np.zeros_like(qfull)
    qr[:, np.arange(n), np.arange(n)] = np.where(lay.real, diag, 0.0)
    qc = qfull
    qc[:, np.arange(n), np.arange(n)] += np.where(lay.real, 0.0, diag)
    return qr, qc


def _pick(lam: NDArray[np.complexfloating], ref: ComplexArray | None) -> IntArray:
    """Index of the eigenvalue of largest modulus, or of the one closest to ``ref``."""
    if ref is None:
        return np.argmax(np.abs(lam), axis=-1)
    return np.argmin(np.abs(lam - ref[:, None]), axis=-1)


def _certify(zz: ComplexArray, qr: ComplexArray, qc: ComplexArray, lay: _Layout, *,
             complex_only: bool = False) -> tuple[FloatArray, ComplexArray]:
    """Turn a structured Q into a certified ``(lambda, Delta)``: ``det(I - M Delta) = 0``.

    ``Delta = Q(theta) / lambda`` with ``lambda`` a real eigenvalue of ``M Q(theta)`` and
    ``Q(theta) = Q_real + exp(j theta) Q_complex``; theta is found by Newton's method on
    ``Im lambda(theta) = 0``, using ``d lambda / d theta = j y^H M Q_complex(theta) x`` (theta
    = 0 and a complex lambda when there are no real blocks). Candidates that do not certify
    return ``lambda = 0``. Newton steps only re-solve the candidates not yet converged.
    ``complex_only``: ignore ``qr`` (real blocks at 0), so the phase is absorbed directly.
    """
    f = zz.shape[0]
    if complex_only or not lay.has_real:
        lam = np.linalg.eigvals(zz @ qc)
        lk = lam[np.arange(f), _pick(lam, None)]
        ok = np.abs(lk) > 0
        return np.abs(lk), qc / np.where(ok, lk, 1.0)[:, None, None] * ok[:, None, None]
    mqr, mqc = zz @ qr, zz @ qc
    theta = np.zeros(f)
    lk = np.zeros(f, dtype=complex)
    active = np.arange(f)
    ref: ComplexArray | None = None
    for _ in range(_NEWTON_STEPS if lay.has_complex else 1):
        rot = np.exp(1j * theta[active])[:, None, None]
        lam, v = np.linalg.eig(mqr[active] + rot * mqc[active])
        rows = np.arange(active.size)
        idx = _pick(lam, ref)
        lk[active] = lam[rows, idx]
        conv = np.abs(lk[active].imag) <= _REAL_EIG_TOL * np.abs(lk[active])
        if not lay.has_complex or np.all(conv):
            break
        keep = ~conv
        vinv = np.linalg.inv(v[keep])
        rows_k, idx_k = np.arange(int(keep.sum())), idx[keep]
        deriv = 1j * np.einsum("fi,fij,fj->f", vinv[rows_k, idx_k, :], (rot * mqc[active])[keep],
                               v[keep][rows_k, :, idx_k])
        di = np.where(np.abs(deriv.imag) > 1e-300, deriv.imag, np.inf)
        active = active[keep]
        theta[active] -= np.clip(lk[active].imag / di, -0.5, 0.5)
        ref = lk[active]
    ok = (np.abs(lk.imag) <= _REAL_EIG_TOL * np.abs(lk)) & (np.abs(lk) > 0)
    qt = qr + np.exp(1j * theta)[:, None, None] * qc
    lreal = np.where(ok, lk.real, 1.0)
    return np.where(ok, np.abs(lk.real), 0.0), qt / lreal[:, None, None] * ok[:, None, None]


def _real_eig(mq: ComplexArray) -> FloatArray:
    """Signed real eigenvalue of largest magnitude of each matrix (0 when none is real)."""
    lam = np.linalg.eigvals(mq)
    real = np.abs(lam.imag) <= _REAL_EIG_TOL * np.abs(lam)
    mag = np.where(real, np.abs(lam), -1.0)
    idx = np.argmax(mag, axis=-1)
    pick = np.take_along_axis(lam, idx[..., None], axis=-1)[..., 0]
    return np.where(np.take_along_axis(mag, idx[..., None], axis=-1)[..., 0] > 0, pick.real, 0.0)


def _flip_search(zpad: ComplexArray, delta: ComplexArray, lay: _Layout,
                 best: FloatArray) -> tuple[FloatArray, ComplexArray]:
    """Greedy vertex search for all-real structures: flip one real scalar's sign at a time.

    For real scalars ``det(I - t M Q)`` is multi-affine in Q, so the worst Q sits on a
    vertex; the power iteration's vertex is improved by single flips while that helps.
    """
    nf, n, _ = zpad.shape
    nb = lay.starts.size
    diag = np.real(np.diagonal(delta, axis1=1, axis2=2))[:, lay.starts]
    signs = np.where(diag < 0, -1.0, 1.0)
    cur = best.copy()
    flips = 1.0 - 2.0 * np.eye(nb)
    for _ in range(nb):
        cand = signs[:, None, :] * flips[None]  # (nf, nb, nb)
        mq = zpad[:, None] * cand[:, :, lay.owner][:, :, None, :]  # M diag(q): scale columns
        val = np.abs(_real_eig(mq))
        j = np.argmax(val, axis=1)
        gain = val[np.arange(nf), j] > cur * (1 + 1e-12)
        if not gain.any():
            break
        signs[gain] = cand[np.arange(nf), j][gain]
        cur[gain] = val[np.arange(nf), j][gain]
    improved = cur > best
    if improved.any():
        q = signs[improved][:, lay.owner]
        lam = _real_eig(zpad[improved] * q[:, None, :])
        ok = lam != 0
        idx = np.flatnonzero(improved)[ok]
        new = np.zeros((idx.size, n, n), dtype=complex)
        new[:, np.arange(n), np.arange(n)] = q[ok] / lam[ok, None]
        delta = delta.copy()
        delta[idx] = new
        best = best.copy()
        best[idx] = np.abs(lam[ok])
    return best, delta


def _padded_lower_bound(zpad: ComplexArray, structure: BlockStructure, *, restarts: int,
                        max_iter: int, rng: np.random.Generator) -> tuple[FloatArray, ComplexArray]:
    """Certified lower bounds and achieving Delta (padded) at every frequency.

    Sweep 1 runs the SVD start and ``restarts`` random starts; sweep 2 starts every
    frequency from its neighbours' best vectors. Every candidate is certified (eigenvalue
    refinement) and the best certified one per frequency kept.
    """
    lay = _Layout.of(structure)
    nf, n, _ = zpad.shape
    u, _, vh = np.linalg.svd(zpad)
    starts_b = [vh[:, 0, :].conj()]
    starts_w = [u[:, :, 0]]
    for _ in range(restarts):
        starts_b.append(rng.standard_normal((nf, n)) + 1j * rng.standard_normal((nf, n)))
        starts_w.append(rng.standard_normal((nf, n)) + 1j * rng.standard_normal((nf, n)))
    best = np.zeros(nf)
    best_delta = np.zeros_like(zpad)
    best_b, best_w = starts_b[0].copy(), starts_w[0].copy()
    cols = np.arange(nf)
    for sweep in range(2):
        if sweep == 1:  # warm start from the neighbouring frequencies' best vectors
            if nf == 1:
                break
            left, right = np.r_[0, np.arange(nf - 1)], np.r_[np.arange(1, nf), nf - 1]
            starts_b, starts_w = [best_b[left], best_b[right]], [best_w[left], best_w[right]]
        r = len(starts_b)
        zz = np.broadcast_to(zpad[None], (r, nf, n, n)).reshape(r * nf, n, n)
        a, z, _ = _power(zz, np.concatenate(starts_b), np.concatenate(starts_w), lay, max_iter)
        qr, qc = _q_matrix(a, z, lay)
        lam, delta = _certify(zz, qr, qc, lay)
        if lay.has_real and lay.has_complex:  # complex-only fallback is always certifiable
            lam_c, delta_c = _certify(zz, qr, qc, lay, complex_only=True)
            use = lam_c > lam
            lam[use], delta[use] = lam_c[use], delta_c[use]
        pick = np.argmax(lam.reshape(r, nf), axis=0)
        lam, delta = lam.reshape(r, nf)[pick, cols], delta.reshape(r, nf, n, n)[pick, cols]
        a, z = a.reshape(r, nf, n)[pick, cols], z.reshape(r, nf, n)[pick, cols]
        b_end, w_end, *_ = _align(a, z, lay)
        better = lam > best
        best = np.where(better, lam, best)
        best_delta[better] = delta[better]
        best_b[better] = b_end[better]
        best_w[better] = w_end[better]
    if lay.has_real and not lay.has_complex:
        best, best_delta = _flip_search(zpad, best_delta, lay, best)
    return best, best_delta
