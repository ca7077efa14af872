"""The hard QPs of a batched MPC step: stacked from the step's terms, solved together, counted.

:class:`BatchQPs` builds the hard QPs of the runs that need one (the design's input rows, each
run's obstacle rows, bounds and gradient from ``model.StepTerms``), solves them with
:func:`controllers.mpc.active_set.solve`, each run warm-started at its own working set of the step
before, and keeps each run's multipliers and working set for the next. :class:`BatchCounts`
counts per run what the batch did itself, in ``MPC.stats``' keys.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from controllers.mpc.active_set import CONVERGED, TAIL_ITER, Solution, factor, solve
from controllers.mpc.model import ACTIVE_DUAL_TOL, ROW_UPPER, Design, StepTerms
from testbed.arm.types import Array


class BatchQPs:
    """The hard QPs of N runs of one design, as ``MPC`` builds them, and their warm starts.

    Rows (as ``MPC.reset`` orders them): [0, n) the deviation rows, [n, n_in) the box of
    u_1..u_{Nc-1} (both from ``Design.cmat``), [n_in, n_in + Np) the unit-norm obstacle rows.

    Attributes
    ----------
    z : array (N, m)
        Each run's multipliers of its last hard QP (ProxQP's signs), 0 after a shortcut.
    side : array (N, m) int8
        Each run's working set of its last solved hard QP (-1 lower, +1 upper bound).

    """

    #: :func:`controllers.mpc.active_set.solve`'s ``tail_iter`` (its ``MAX_ITER``: no tail cut).
    tail_iter = TAIL_ITER

    def __init__(self, d: Design, n: int) -> None:
        self._design, self.n_in = d, len(d.lower)
        m = self.n_in + d.n_p
        self.z, self.side = np.zeros((n, m)), np.zeros((n, m), dtype=np.int8)
        self._linv = factor(d.hess)  # the Hessian of every step, unless task-space (per step)

    def clear(self, runs: np.ndarray) -> None:
        """Runs ``runs`` (bool (N,)) took the shortcut: zero multipliers, empty working set."""
        self.z[runs] = 0.0
        self.side[runs] = 0

    def solve(self, qp: np.ndarray, terms: StepTerms) -> Solution:
        """The hard QPs of runs ``qp`` solved together; the converged ones' z and W kept."""
        d, n_in, b = self._design, self.n_in, len(qp)
        n = 3 * d.n_c
        linv = self._linv if terms.hess is None else factor(terms.hess)
        m = self.z.shape[1]
        cmat = np.empty((b, m, n))
        cmat[:, :n_in], cmat[:, n_in:] = d.cmat, terms.rows[qp]
        lower, upper = np.empty((b, m)), np.empty((b, m))
        lower[:, :n], upper[:, :n] = terms.lower_dev[qp], terms.upper_dev[qp]
        lower[:, n:n_in], upper[:, n:n_in] = d.lower[n:], d.upper[n:]
        lower[:, n_in:], upper[:, n_in:] = terms.lower_obs[qp], ROW_UPPER
        sol = solve(linv, terms.g[qp], cmat, lower, upper, self.side[qp],
                    tail_iter=self.tail_iter)
        ok = sol.status == CONVERGED
        self.z[qp[ok]], self.side[qp[ok]] = sol.z[ok], sol.side[ok]
        return sol

    def binds(self, runs: np.ndarray) -> np.ndarray:
        """Whether an obstacle row binds in each of ``runs``' last QP (``model.rows_bind``)."""
        return np.asarray(np.max(np.abs(self.z[runs, self.n_in :]), axis=1) > ACTIVE_DUAL_TOL)

    def take(self, i: int, duals: Array) -> None:
        """Run i's hard QP was ProxQP's: its multipliers, and the rows they hold as W."""
        self.z[i] = duals
        held = np.abs(duals) > ACTIVE_DUAL_TOL
        self.side[i] = np.where(held, np.where(duals < 0, -1, 1), 0)


class BatchCounts:
    """What the batch did itself for each of N runs: shortcuts, its QPs, their iterations."""

    def __init__(self, n: int) -> None:
        self.unconstrained = np.zeros(n, dtype=int)
        self.batched = np.zeros(n, dtype=int)
        self.infeasible = np.zeros(n, dtype=int)
        self.proxqp = np.zeros(n, dtype=int)
        self.iterations = np.zeros(n, dtype=int)

    def solved(self, qp: np.ndarray, ok: np.ndarray, iterations: np.ndarray) -> None:
        """Runs ``qp`` had a batched solve (``ok``: converged) of ``iterations`` each."""
        self.batched[qp[ok]] += 1
        self.iterations[qp] += iterations

    def merged(self, i: int, own: dict[str, Any]) -> dict[str, Any]:
        """Run i's ``MPC.stats``: its own MPC's counts (ProxQP, fallbacks) plus the batch's.

        ``iterations_total`` adds the batched solver's iterations (adds and drops) to ProxQP's;
        ``batched_qp``, ``batched_infeasible`` and ``proxqp_fallback`` count the hard QPs the
        batch solved, certified infeasible (to the fallbacks), and handed to ProxQP.
        """
        stats = copy.deepcopy(own)
        shortcut, batched = int(self.unconstrained[i]), int(self.batched[i])
        stats["steps"] += shortcut + batched + int(self.infeasible[i])
        stats["solved"] += shortcut + batched
        stats["unconstrained"] += shortcut
        stats["iterations_total"] += int(self.iterations[i])
        steps = stats["steps"]
        stats["iterations_mean"] = stats["iterations_total"] / steps if steps else 0.0
        stats["batched_qp"], stats["batched_infeasible"] = batched, int(self.infeasible[i])
        stats["proxqp_fallback"] = int(self.proxqp[i])
        return stats
