"""The MPC's fallbacks when its hard QP fails: the soft QP, then the previous plan shifted.

The soft QP (:class:`SoftQP`) adds one slack s >= 0 to every unit-norm obstacle row (s in the
row's rad/s units) and charges it with the exact L-inf penalty rho_s s: it returns the hard
solution whenever that exists and rho_s exceeds the sum of its multipliers, and the plan of
least violation otherwise. When it fails too, :func:`shifted_plan` keeps the previous plan,
shifted by one step and clipped to the command range and the torque deviation.
"""

from __future__ import annotations

import numpy as np
from proxsuite import proxqp

from controllers.mpc.model import QP_MU_IN, ROW_UPPER, Design, dense_qp, rows_bind
from testbed.arm.types import Array

#: Weight of s^2 in the soft QP's Hessian (keeps it positive definite).
SLACK_CURVATURE = 1e-6


class SoftQP:
    """The soft QP of one hard QP: its rows, one slack on the obstacle rows, warm-started duals.

    Parameters
    ----------
    hess : array (n, n)
        The hard QP's Hessian.
    cmat, lower, upper : arrays
        The hard QP's rows (n_in, n) and bounds (n_in,); rows ``[m_obs, n_in)`` are obstacle
        rows.
    m_obs : int
        Index of the first obstacle row.

    """

    def __init__(self, hess: Array, cmat: Array, lower: Array, upper: Array, m_obs: int) -> None:
        n, n_in = hess.shape[0], len(lower)
        self.n, self.m_obs = n, m_obs
        h_soft = np.zeros((n + 1, n + 1))
        h_soft[:n, :n], h_soft[n, n] = hess, SLACK_CURVATURE
        self._c = np.zeros((n_in + 1, n + 1))
        self._c[:n_in, :n], self._c[m_obs:, n] = cmat, 1.0
        self._l, self._u = np.append(lower, 0.0), np.append(upper, ROW_UPPER)
        self.qp = dense_qp(h_soft, self._c, self._l, self._u)
        self.z = np.zeros(n_in + 1)

    def solve(self, cmat: Array, lower: Array, upper: Array, hess: Array | None, g: Array,
              shifted: Array, penalty: float) -> tuple[Array | None, int, bool]:
        """The soft plan for the hard QP's current data, warm-started at ``shifted``.

        Parameters
        ----------
        cmat, lower, upper : arrays
            The hard QP's rows and bounds of this step.
        hess : array (n, n) or None
            The step's Hessian when it changes with k (a task-space cost), else None.
        g : array (n,)
            The cost gradient.
        shifted : array (n,)
            The warm start (the previous plan shifted) [rad/s].
        penalty : float
            rho_s, the exact-penalty weight.

        Returns
        -------
        plan : array (n,) or None
            The plan [rad/s] (a view of the solver's result), None when the solve failed.
        iterations : int
            ProxQP's iterations.
        binds : bool
            Whether an obstacle row binds in the plan (``rows_bind`` of their multipliers).

        """
        n, n_in = self.n, len(lower)
        self._c[:n_in, :n] = cmat
        self._l[:n_in], self._u[:n_in] = lower, upper
        h_soft = None
        if hess is not None:  # the step's Hessian, as the hard QP had it
            h_soft = np.zeros((n + 1, n + 1))
            h_soft[:n, :n], h_soft[n, n] = hess, SLACK_CURVATURE
        qp = self.qp
        qp.update(H=h_soft, g=np.append(g, penalty), C=self._c, l=self._l, u=self._u,
                  update_preconditioner=False, mu_in=QP_MU_IN)
        qp.solve(np.append(shifted, 0.0), None, self.z)
        iterations = int(qp.results.info.iter)
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None, iterations, False
        self.z = qp.results.z.copy()
        return np.asarray(qp.results.x[:n]), iterations, rows_bind(self.z[self.m_obs : n_in])


def shifted_plan(d: Design, shifted: Array, qdot: Array) -> Array:
    """The previous plan shifted, clipped to the command range and u_0 to qdot +- dev [rad/s]."""
    vlim = np.tile(d.vlim, d.n_c)
    plan = np.clip(shifted, -vlim, vlim)
    plan[:3] = np.clip(plan[:3], qdot - d.dev, qdot + d.dev)
    return plan
