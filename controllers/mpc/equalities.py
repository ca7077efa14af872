"""Working sets held as equalities: rows in slots, their Gram matrices, the equality optimum.

The batched dual active-set method (:mod:`controllers.mpc.active_set`) keeps, per run, a working
set W of rows held at one bound, in >= form (a lower bound l <= F_i w as F_i w >= l, an upper
one as -F_i w >= -u). With W's rows A and bounds b, the optimum of 0.5 |w - w*|^2 with W held
as equalities is w = w* + A^T lambda, A A^T lambda = b - A w*.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from testbed.arm.types import Array

#: A Gram matrix of W with cond above this (estimated) is singular: the warm W is dropped.
SINGULAR = 1e12


class Rows(NamedTuple):
    """W per run in K slots: rows in >= form (B, K, n), bounds, row ids, signs, occupied."""

    a: Array
    b: Array
    ids: np.ndarray
    sign: Array
    valid: np.ndarray


def slots(f: Array, lower: Array, upper: Array, side: np.ndarray) -> Rows:
    """The rows of W = {side != 0} in >= form, K = max |W| slots per run (padding zero)."""
    on = side != 0
    k = int(on.sum(axis=1).max(initial=0))
    ids = np.argsort(~on, axis=1, kind="stable")[:, :k]
    at = np.arange(len(side))[:, None]
    valid = on[at, ids]
    lower_side = side[at, ids] < 0
    sign = np.where(lower_side, 1.0, -1.0) * valid  # -F w >= -u at an upper bound
    a = f[at, ids] * sign[:, :, None]
    b = np.where(lower_side, lower[at, ids], -upper[at, ids]) * valid
    return Rows(a, b, ids, sign, valid)


def gram_solve(a: Array, valid: np.ndarray, rhs: Array) -> Array:
    """(A A^T)^-1 rhs per run over the occupied slots (padding: identity, result 0).

    NaN where a run's A A^T is singular (the caller treats such a W as failed).
    """
    try:
        return np.asarray(np.linalg.solve(gram(a, valid), rhs[..., None])[..., 0] * valid)
    except np.linalg.LinAlgError:  # an exactly singular W: the whole batch fails the check
        return np.full(rhs.shape, np.nan)


def equality_optimum(f: Array, lower: Array, upper: Array, w_free: Array, side: np.ndarray
                     ) -> tuple[Rows, Array, Array]:
    """W's rows, multipliers lambda_W (B, K) and the optimum w (B, n) with W held as equalities.

    w = w* + A^T lambda with A A^T lambda = b - A w*: the projection of w* onto {A w = b}.
    """
    rows = slots(f, lower, upper, side)
    lam = gram_solve(rows.a, rows.valid, rows.b - np.matvec(rows.a, w_free))
    return rows, lam, w_free + np.vecmat(np.nan_to_num(lam), rows.a)


def gram(a: Array, valid: np.ndarray) -> Array:
    """A A^T per run, the identity on the padding slots."""
    out = a @ a.transpose(0, 2, 1)
    out[:, np.arange(a.shape[1]), np.arange(a.shape[1])] += ~valid
    return out


def inverse(a: Array, valid: np.ndarray) -> tuple[Array, np.ndarray]:
    """(A A^T)^-1 on the valid slots (zero elsewhere) per run, and which runs' are singular."""
    g = gram(a, valid)
    try:
        inv = np.linalg.inv(g)
    except np.linalg.LinAlgError:  # an exactly singular W: the whole batch starts cold
        inv = np.full(g.shape, np.nan)
    size = np.max(np.abs(g), axis=(1, 2)) * np.max(np.abs(inv), axis=(1, 2))
    singular = ~(size < SINGULAR)  # cond estimate; NaN too
    inv = np.where(singular[:, None, None], 0.0, inv)
    return inv * (valid[:, :, None] & valid[:, None, :]), singular
