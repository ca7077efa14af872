"""The task-space tracking cost of ``mpc_task``: the position error weighted along the path.

``mpc`` weights the joint error, ||q_j - q_d||^2_Q with Q = w I. Its cheapest way around the
obstacle is then the joint-space one: the obstacle row's gradient grad h = J^T n moves the
end-effector along J J^T n, mostly along the ring, and the error becomes a lag. ``mpc_task``
weights the task-space error instead,

    ||T_k (q_j - q_d,k+j)||^2,  T_k = diag(s) J_task(q_d,k),  Q_k = w T_k^T T_k,

with J_task the Jacobian of (x, y, tool angle) at the reference configuration of step k and
s = (2, 2, 1) [1/m, 1/m, 1/rad] (``dsa_mu_task``'s scaling): a metre of end-effector error costs
the same in every direction, whatever the joint motion behind it. T_k is held over the 20 ms
horizon (the reference turns by 1.2 degrees in that time). Every run of a batch shares the
reference, so Q_k, and with it the Hessian of step k, is shared too; only the gradient is per
run. The Hessian changes from step to step, so each QP is updated with it (``MPC.load_qp``).
"""

from __future__ import annotations

import numpy as np

from testbed.arm.kinematics import task_jacobian
from testbed.arm.types import Array

#: diag of T over (x, y, tool angle) [1/m, 1/m, 1/rad].
DEFAULT_TASK_SCALE: tuple[float, float, float] = (2.0, 2.0, 1.0)
#: w [1/(scaled unit)^2]: the Q of a metre of scaled error; with s = 2 1/m and J about 0.5 m
#: per rad, w = 1e4 gives the joint design's Q = 1e4 1/rad^2 in size.
DEFAULT_TASK_WEIGHT = 1e4


def task_weights(ref_q: Array, scale: tuple[float, float, float], weight: float) -> Array:
    """Q_k = w T_k^T T_k for every reference sample, (K, 3, 3) [1/rad^2].

    Parameters
    ----------
    ref_q : array (K, 3)
        Reference configurations [rad] (padded like ``Design.ref_q``).
    scale : (3,)
        diag of T over (x, y, tool angle) [1/m, 1/m, 1/rad].
    weight : float
        w > 0.

    """
    t = np.asarray(scale, dtype=float)[:, None] * task_jacobian(np.asarray(ref_q, dtype=float))
    return weight * np.einsum("kai,kaj->kij", t, t)


def hessian_basis(g3: Array) -> Array:
    """H_ab = sum_j G_j[a]^T G_j[b], (3, 3, n, n), the Hessian basis of the position cost.

    The position part of the Hessian is 2 sum_ab Q_ab H_ab for a weight Q held over the horizon.

    Parameters
    ----------
    g3 : array (Np, 3, n)
        The prediction's input matrix per step (``Design.g3``) [rad per rad/s].

    """
    return np.einsum("jan,jbm->abnm", g3, g3)


def task_step(q_weight: Array, basis: Array, rest: Array, g3: Array, error: Array
              ) -> tuple[Array, Array]:
    """The Hessian and the position part of the gradient of one step, for B runs.

    Parameters
    ----------
    q_weight : array (3, 3)
        Q_k of this step [1/rad^2].
    basis : array (3, 3, n, n)
        :func:`hessian_basis`.
    rest : array (n, n)
        The input part of the Hessian (R and S terms).
    g3 : array (Np, 3, n)
        The prediction's input matrix per step.
    error : array (B, Np, 3)
        The free response minus the reference, q_j(U = 0) - q_d,k+j [rad].

    Returns
    -------
    hess : array (n, n)
        ``rest + 2 sum_ab Q_ab H_ab``.
    g_q : array (B, n)
        ``2 sum_j G_j^T Q error_j``.

    """
    hess = rest + 2.0 * np.einsum("ab,abnm->nm", q_weight, basis)
    n_b, n_p = error.shape[:2]  # sum_j G_j^T Q e_j as one product (a 3-operand einsum: 30x)
    g_q = 2.0 * ((error @ q_weight.T).reshape(n_b, 3 * n_p) @ g3.reshape(3 * n_p, -1))
    return hess, g_q
