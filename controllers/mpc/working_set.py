"""The iterations of the batched dual active-set method: working sets in slots, adds and drops.

:mod:`controllers.mpc.active_set` states the method; this module holds its state for the runs of
a batch (whitened rows F, bounds, the iterate w, the working set W in slots, in >= form as
:mod:`controllers.mpc.equalities` keeps it) and its moves. A run that finishes (optimal,
infeasible, at a cap) stops moving and the arrays drop it a few at a time.
"""

from __future__ import annotations

import numpy as np

from controllers.mpc.equalities import inverse, slots
from testbed.arm.types import Array

#: A row holds when it is violated by at most this [its units: rad/s for the MPC's rows].
PRIMAL_TOL = 1e-9
#: A multiplier of W has its sign when it is >= -DUAL_TOL (relative to the largest, at least 1).
DUAL_TOL = 1e-9
#: Row p is in the span of W when its part outside it has ||z||^2 <= DEPENDENT_TOL ||a_p||^2.
DEPENDENT_TOL = 1e-12
#: Warm-start rounds of dropping the most wrong-signed multiplier before starting cold.
WARM_ROUNDS = 4
CONVERGED, INFEASIBLE, NOT_CONVERGED = 0, 1, 2


#: The state arrays of :class:`WorkingSet`, one row per run still in the arrays.
_STATE = ("f", "norm", "lower", "upper", "w_free", "a", "b", "ids", "sign", "lam", "occ",
          "count", "ginv", "on", "w", "fw", "proj", "p", "sp", "lam_p", "its", "moved", "pos",
          "live")


class WorkingSet:
    """The iterates of a batch: W in slots, w, the row p being added; outputs by batch position.

    Per run: n slots ``a`` (rows in >= form), ``b``, ``ids``, ``sign``, ``lam`` (multipliers),
    ``occ`` (occupied; an empty slot is all zero), ``count`` and ``ginv``, the inverse of the
    Gram matrix A A^T on the occupied slots, zero elsewhere (inverted at the warm start, then
    bordered on an add and downdated by rank one on a drop); ``on`` (m,) marks W's rows; ``w``
    and ``fw`` = F w; ``proj`` the squared norms of the rows' parts outside W's span; p the
    row being added (-1: none), ``sp`` its sign, ``lam_p`` its multiplier so far; ``moved``
    whether W changed after the warm start; ``live`` False once the run finished. Outputs, by
    batch position: :attr:`side` (the final W), :attr:`status`, :attr:`iterations`,
    :attr:`w_out`, :attr:`z_out` (the multipliers, ProxQP's signs) and :attr:`moved_out`.
    """

    def __init__(self, f: Array, lower: Array, upper: Array, w_free: Array) -> None:
        n_b, m, n = f.shape
        self.f, self.lower, self.upper, self.w_free = f, lower, upper, w_free
        self.norm = np.sqrt(np.vecdot(f, f))
        self.side = np.zeros((n_b, m), dtype=np.int8)
        self.status = np.full(n_b, NOT_CONVERGED)
        self.iterations = np.zeros(n_b, dtype=int)
        self.w_out, self.z_out = w_free.copy(), np.zeros((n_b, m))
        self.moved_out = np.zeros(n_b, dtype=bool)
        self.pos, self.live = np.arange(n_b), np.ones(n_b, dtype=bool)
        self.a, self.b = np.zeros((n_b, n, n)), np.zeros((n_b, n))
        self.ids, self.sign = np.zeros((n_b, n), dtype=int), np.zeros((n_b, n))
        self.lam, self.count = np.zeros((n_b, n)), np.zeros(n_b, dtype=int)
        self.occ = np.zeros((n_b, n), dtype=bool)
        self.ginv = np.zeros((n_b, n, n))
        self.on = np.zeros((n_b, m), dtype=bool)
        self.w = w_free.copy()
        self.fw, self.proj = np.matvec(f, w_free), self.norm**2
        self.p, self.sp, self.lam_p = np.full(n_b, -1), np.zeros(n_b), np.zeros(n_b)
        self.its, self.moved = np.zeros(n_b, dtype=int), np.zeros(n_b, dtype=bool)

    def warm(self, side: np.ndarray) -> None:
        """Start at ``side``'s W made dual feasible: wrong-signed rows dropped, else cold.

        W's Gram matrix is inverted once; each round drops the row of the most negative
        multiplier by the rank-one downdate and solves again (one product), up to
        :data:`WARM_ROUNDS` rounds; a singular W, or one still not dual feasible, starts cold.
        """
        n = self.f.shape[2]
        side[np.cumsum(side != 0, axis=1) > n] = 0  # an independent W has at most n rows
        todo = np.flatnonzero(np.any(side != 0, axis=1))
        if not len(todo):
            return
        rows = slots(self.f[todo], self.lower[todo], self.upper[todo], side[todo])
        k = rows.a.shape[1]
        self.a[todo, :k], self.b[todo, :k], self.ids[todo, :k] = rows.a, rows.b, rows.ids
        self.sign[todo, :k], self.occ[todo, :k] = rows.sign, rows.valid
        self.count[todo], self.on[todo] = rows.valid.sum(axis=1), side[todo] != 0
        self.ginv[todo, :k, :k], singular = inverse(rows.a, rows.valid)
        self._cold(todo[singular])
        todo = todo[~singular]
        for _ in range(WARM_ROUNDS + 1):
            free = self.w_free[todo]
            self.lam[todo] = np.matvec(self.ginv[todo], self.b[todo]
                                       - np.matvec(self.a[todo], free))
            self.its[todo] += 1
            lam = np.where(self.occ[todo], self.lam[todo], np.inf)
            scale = np.maximum(1.0, np.max(np.abs(self.lam[todo]), axis=1))
            bad = np.min(lam, axis=1) < -DUAL_TOL * scale
            if not bad.any():
                break
            todo, j = todo[bad], np.argmin(lam[bad], axis=1)
            self._drop(todo, j)
            self.moved[todo] = True  # its W is not the one inverted: polished from scratch
        else:
            self._cold(todo)  # a row dropped in the last round, not solved again: cold
        held = np.flatnonzero(self.count > 0)
        self.lam[held] = np.maximum(self.lam[held], 0.0)
        self.w[held] = self.w_free[held] + np.vecmat(self.lam[held], self.a[held])
        self.fw[held] = np.matvec(self.f[held], self.w[held])
        span = self.a[held].transpose(0, 2, 1) @ self.ginv[held] @ self.a[held]
        self.proj[held] = self.norm[held] ** 2 - np.vecdot(self.f[held] @ span, self.f[held])

    def _cold(self, i: np.ndarray) -> None:
        """Runs ``i`` start cold: W empty, w = w*."""
        for arr in (self.a, self.b, self.sign, self.lam, self.ginv):
            arr[i] = 0.0
        self.occ[i], self.on[i], self.count[i] = False, False, 0

    def iterate(self, max_iter: int, tail_iter: int, tail: int) -> None:
        """Add and drop rows until every run is optimal, infeasible or at the cap.

        After ``tail_iter`` rounds the last ``tail`` runs or fewer stop too (NOT_CONVERGED):
        each round costs the same fixed overhead however few runs are left.
        """
        rounds = 0
        while True:
            self._choose()
            live = np.count_nonzero(self.live)
            if live == 0:
                return
            if rounds >= tail_iter and live <= tail:
                self._finish(self.live.copy(), NOT_CONVERGED)
                return
            self._step()
            self.its += self.live
            rounds += 1
            over = self.live & (self.its >= max_iter)
            if over.any():
                self._finish(over, NOT_CONVERGED)
            if len(self.live) >= 8 and 4 * np.count_nonzero(self.live) <= 3 * len(self.live):
                for name in _STATE:  # a quarter finished: drop them from the arrays
                    setattr(self, name, getattr(self, name)[self.live])

    def _choose(self) -> None:
        """The violated row farthest from w within W's face, per live run without one.

        Distance within the face: the violation over the norm of the row's part outside the
        span of W (``proj``, its square), so that of a chain of near-parallel rows the one W
        leaves most violated comes first. No violated row: the run is optimal.
        """
        need = self.live & (self.p < 0)
        if not need.any():
            return
        below, above = self.lower - self.fw, self.fw - self.upper
        raw = np.maximum(below, above)
        raw[self.on] = -np.inf
        optimal = need & (np.max(raw, axis=1) <= PRIMAL_TOL)
        new = need & ~optimal
        floor = DEPENDENT_TOL * self.norm**2
        j = np.argmax(raw / np.sqrt(np.maximum(self.proj, floor)), axis=1)
        at = np.arange(len(j))
        self.p[new] = j[new]
        self.sp[new] = np.where(below[at, j] >= above[at, j], 1.0, -1.0)[new]
        self.lam_p[new] = 0.0
        if optimal.any():
            self._finish(optimal, CONVERGED)

    def _step(self) -> None:
        """One add or drop per live run: the dual step on p, cut where a multiplier hits 0."""
        n_w, n = self.w.shape
        at, p, go = np.arange(n_w), self.p, self.live
        a = self.f[at, p] * self.sp[:, None]
        b = np.where(self.sp > 0, self.lower[at, p], -self.upper[at, p])
        r = np.matvec(self.ginv, np.matvec(self.a, a))  # empty slots: r = 0
        z = a - np.vecmat(r, self.a)
        pos = r > 0.0
        ratio = np.where(pos, self.lam / np.where(pos, r, 1.0), np.inf)
        j = np.argmin(ratio, axis=1)
        t1 = ratio[at, j]
        zz = np.vecdot(z, z)
        dependent = (zz <= DEPENDENT_TOL * self.norm[at, p] ** 2) | (self.count >= n)
        t2 = np.where(dependent, np.inf, (b - np.vecdot(a, self.w)) / np.where(dependent, 1, zz))
        t = np.minimum(t1, t2)
        infeasible = go & ~np.isfinite(t)
        t[~go | infeasible] = 0.0
        add = go & ~infeasible & (t2 <= t1)
        u = np.vecmat(self.ginv[at, j], self.a)  # the direction W regains if slot j leaves
        fz = self.f @ np.stack([z, u], axis=2)
        moved = np.where(dependent, 0.0, t)
        self.w += moved[:, None] * z
        self.fw += moved[:, None] * fz[:, :, 0]
        self.lam -= t[:, None] * r
        self.lam_p += t
        self.proj -= np.where(add, 1.0 / np.where(add, zz, 1.0), 0.0)[:, None] * fz[:, :, 0] ** 2
        drop = go & ~infeasible & ~add
        uu = np.vecdot(u, u)
        self.proj += np.where(drop, 1.0 / np.where(drop, uu, 1.0), 0.0)[:, None] * fz[:, :, 1] ** 2
        self._add(np.flatnonzero(add), a, b, r, zz)
        i = np.flatnonzero(drop)
        self._drop(i, j[i])
        self.moved |= go & ~infeasible
        if infeasible.any():
            self._finish(infeasible, INFEASIBLE)

    def _add(self, i: np.ndarray, a: Array, b: Array, r: Array, zz: Array) -> None:
        """Row p joins W in runs ``i`` in a free slot; the Gram inverse bordered.

        With v = A a_p, r = G^-1 v and s = ||z||^2 = a_p^T a_p - v^T r (the Schur complement),
        the new inverse is [[G^-1 + r r^T / s, -r / s], [-r^T / s, 1 / s]].
        """
        slot, p = np.argmin(self.occ[i], axis=1), self.p[i]
        ri, s = r[i], zz[i]
        g = self.ginv[i] + ri[:, :, None] * ri[:, None, :] / s[:, None, None]
        at = np.arange(len(i))
        g[at, :, slot], g[at, slot, :] = -ri / s[:, None], -ri / s[:, None]
        g[at, slot, slot] = 1.0 / s
        self.ginv[i] = g
        self.a[i, slot], self.b[i, slot], self.ids[i, slot] = a[i], b[i], p
        self.sign[i, slot], self.lam[i, slot] = self.sp[i], self.lam_p[i]
        self.occ[i, slot], self.on[i, p] = True, True
        self.count[i] += 1
        self.p[i] = -1

    def _drop(self, i: np.ndarray, j: np.ndarray) -> None:
        """Slot ``j[k]`` of run ``i[k]`` leaves W (emptied); the inverse downdated by its column c.

        The inverse of the Gram matrix without slot j is G^-1 - c c^T / c_j on the others.
        """
        at = np.arange(len(i))
        self.on[i, self.ids[i, j]] = False
        g = self.ginv[i]
        col = g[at, :, j]
        g -= col[:, :, None] * col[:, None, :] / col[at, j][:, None, None]
        g[at, j], g[at, :, j] = 0.0, 0.0
        self.ginv[i] = g
        self.a[i, j], self.b[i, j], self.sign[i, j], self.lam[i, j] = 0.0, 0.0, 0.0, 0.0
        self.occ[i, j] = False
        self.count[i] -= 1

    def _finish(self, done: np.ndarray, status: int) -> None:
        """Runs ``done`` stop with ``status``: W, status and iterations written out."""
        i = np.flatnonzero(done)
        pos = self.pos[i]
        self.status[pos], self.iterations[pos] = status, self.its[i]
        held = self.occ[i]
        runs, rows = np.broadcast_to(pos[:, None], held.shape)[held], self.ids[i][held]
        self.side[runs, rows] = np.where(self.sign[i][held] > 0, -1, 1)
        self.z_out[runs, rows] = -(self.sign[i] * self.lam[i])[held]
        self.w_out[pos], self.moved_out[pos] = self.w[i], self.moved[i]
        self.live[i], self.p[i] = False, -1
