"""The MPC's parts: the predictions of the outer-loop model u -> q, the cost, the QP data.

The model is identified on the nominal arm at synthesis and stored beside the synthesized
controllers (``controllers/mpc/store.py``); the MPC reads it, it never re-identifies.

The per-step arithmetic (:func:`step_terms`, :func:`start_state`, :func:`advance_servo`) works
on B runs at once (leading axis B): the single :class:`controllers.mpc.controller.MPC` calls it with
B = 1,
:class:`controllers.mpc.batched.BatchedMPC` with B = N, so both build their QPs with one formula.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from proxsuite import proxqp

from controllers.base import ControllerContext
from controllers.mpc.task import hessian_basis, task_step, task_weights
from testbed.arm.kinematics import Barrier
from testbed.arm.types import Array

QP_EPS_ABS = 1e-7
#: Initial proximal step of the inequality multipliers: ProxQP's default (0.1) costs ~4
#: BCL mu updates per warm-started active step, 1e-4 one (measured: 21 -> 11 iterations).
QP_MU_IN = 1e-4
#: ProxQP outer / inner iteration caps: bound the time of a hopeless (infeasible) step.
QP_MAX_ITER, QP_MAX_ITER_IN = 15, 50
#: Upper bound of the obstacle rows (unit-norm rows: |row . U| <= 3 sqrt(3 Nc) < this).
ROW_UPPER = 1e3
#: |multiplier| above which a row binds: on `paper` the obstacle rows' are >= 5e-2 where they
#: bind and 0 or below 1e-57 elsewhere (ProxQP's projection zeroes inactive rows; measured).
ACTIVE_DUAL_TOL = 1e-6


def prediction_matrices(a: Array, b: Array, c: Array, n_p: int, n_c: int) -> tuple[Array, Array]:
    """(Phi, G) with Q = Phi x0 + G U the stacked outputs q_1..q_Np, inputs held after Nc.

    Shapes: Phi (ny Np, nx), G (ny Np, nu Nc).
    """
    nx, nu = b.shape
    ny = c.shape[0]
    phi = np.zeros((ny * n_p, nx))
    gam = np.zeros((ny * n_p, nu * n_c))
    a_pow = np.eye(nx)
    impulse = [c @ np.linalg.matrix_power(a, i) @ b for i in range(n_p)]  # C A^i B
    for j in range(1, n_p + 1):
        a_pow = a @ a_pow
        phi[ny * (j - 1) : ny * j] = c @ a_pow
        for i in range(j):  # u_i acts on q_j through C A^(j-1-i) B
            col = min(i, n_c - 1)
            gam[ny * (j - 1) : ny * j, nu * col : nu * (col + 1)] += impulse[j - 1 - i]
    return phi, gam


def cost_matrices(phi: Array, gmat: Array, n_p: int, n_c: int,
                  weights: tuple[float, float, float]) -> tuple[Array, ...]:
    """The MPC cost as a QP: Hessian and the gradient's coefficient matrices.

    With U the Nc held inputs, the gradient is ``g = Kx x0 - Kr r - Kv v - Kp u_prev`` for the
    stacked reference positions r [rad], velocities v [rad/s] and the last command u_prev.

    Returns
    -------
    hess, kx, kr, kv, kp : arrays
        ``2 (G^T Q G + R M^T M + S D^T D)`` and the four coefficient matrices.

    """
    n = 3 * n_c
    hold = np.zeros((3 * n_p, n))  # M: held inputs u_0..u_{Np-1} from U
    for j in range(n_p):
        hold[3 * j : 3 * j + 3, 3 * min(j, n_c - 1) : 3 * min(j, n_c - 1) + 3] = np.eye(3)
    diff = np.eye(n) - np.eye(n, k=-3)  # rows u_j - u_{j-1}; u_{-1} enters g
    qw, rw, sw = weights
    gq = qw * gmat.T
    hess = 2.0 * (gq @ gmat + rw * hold.T @ hold + sw * diff.T @ diff)
    return hess, 2.0 * gq @ phi, 2.0 * gq, 2.0 * rw * hold.T, 2.0 * sw * diff.T[:, :3]


def dense_qp(h: Array, c: Array, lo: Array, up: Array) -> Any:
    """A dense ProxQP with inequality rows only (no box: its duals cannot be warm-started)."""
    qp = proxqp.dense.QP(h.shape[0], 0, c.shape[0], False, proxqp.dense.HessianType.Dense,
                         proxqp.dense.DenseBackend.PrimalDualLDLT)
    qp.settings.eps_abs, qp.settings.eps_rel = QP_EPS_ABS, 0.0
    qp.settings.check_duality_gap = True
    qp.settings.eps_duality_gap_abs, qp.settings.eps_duality_gap_rel = 1e-6, 0.0
    qp.settings.max_iter, qp.settings.max_iter_in = QP_MAX_ITER, QP_MAX_ITER_IN
    qp.settings.initial_guess = proxqp.InitialGuess.WARM_START
    qp.settings.verbose, qp.settings.compute_timings = False, False
    qp.init(h, np.zeros(h.shape[0]), None, None, c, lo, up, True, None, None, QP_MU_IN)
    return qp


def rows_bind(duals: Array) -> bool:
    """Whether a row binds: some multiplier of ``duals`` above :data:`ACTIVE_DUAL_TOL`."""
    return bool(np.max(np.abs(duals)) > ACTIVE_DUAL_TOL)


@dataclass(frozen=True)
class Design:
    """The fixed matrices of one MPC on one context (every run of a batch shares them).

    Attributes
    ----------
    n_p, n_c : int
        Np and Nc [steps].
    a_s, b_s, xs_ss : arrays (3, 3)
        Servo modes x_s+ = A_s x_s + B_s u, and x_s per unit steady u.
    phi, gmat, g3 : arrays
        q_1..q_Np = Phi x0 + G U: (3 Np, 6), (3 Np, n) and G as (Np, 3, n), n = 3 Nc.
    hess, hess_inv, kx, kr, kv, kp : arrays
        The cost (:func:`cost_matrices`) and ``hess``'s inverse (the unconstrained optima).
    cmat, lower, upper : arrays
        Input rows (deviation, then box of u_1..u_{Nc-1}), (2n - 3, n), and their bounds
        (deviation rows about zero) [rad/s]; ``tdev`` (n, 6) gives their centres from x0.
    dev, vlim : arrays (3,)
        Deviation bound rho tau_max / kv and command range v_max [rad/s].
    ref_q, ref_v : arrays
        Reference q [rad] and qdot [rad/s], padded with Np + 1 copies of the last sample.
    margin, path : float, bool
        d_m [m]; linearize h along the shifted previous plan (else at the current q).
    task_q, task_basis, hess_rest : arrays or None
        A task-space cost (``controllers/mpc/task.py``): Q_k per reference sample (K, 3, 3),
        the Hessian basis (3, 3, n, n) and its input part (n, n); None: Q = w I (``hess``).

    """

    n_p: int
    n_c: int
    a_s: Array
    b_s: Array
    xs_ss: Array
    phi: Array
    gmat: Array
    g3: Array
    hess: Array
    hess_inv: Array
    kx: Array
    kr: Array
    kv: Array
    kp: Array
    cmat: Array
    lower: Array
    upper: Array
    tdev: Array
    dev: Array
    vlim: Array
    ref_q: Array
    ref_v: Array
    margin: float
    path: bool
    task_q: Array | None = None
    task_basis: Array | None = None
    hess_rest: Array | None = None


def design(abc: tuple[Array, Array, Array], context: ControllerContext, n_p: int, n_c: int,
           weights: tuple[float, float, float], torque_fraction: float, margin: float,
           path: bool, task_scale: tuple[float, float, float] | None = None) -> Design:
    """The :class:`Design` of model ``abc`` = (A, B, C) on ``context`` (limits, reference).

    With ``task_scale`` the position weight is the task-space Q_k of ``controllers/mpc/task.py``
    (w = ``weights[0]``), else w I.
    """
    a, b, c = abc
    n, dt = 3 * n_c, context.dt
    a_s, b_s = a[:3, :3].copy(), b[:3].copy()
    phi, gmat = prediction_matrices(a, b, c, n_p, n_c)
    hess, kx, kr, kv, kp = cost_matrices(phi, gmat, n_p, n_c, weights)
    # Deviation rows: u_0, and u_{j+1} - (q_{j+1} - q_j)/dt for j < Nc - 1.
    q_rows = np.vstack([c, phi])  # q_0..q_Np from x0
    g_rows = np.vstack([np.zeros((3, n)), gmat])  # ... and from U
    cdev = np.eye(n) - np.vstack([np.zeros((3, n)), (g_rows[3:n] - g_rows[: n - 3]) / dt])
    tdev = np.vstack([np.zeros((3, 6)), (q_rows[3:n] - q_rows[: n - 3]) / dt])
    dev = torque_fraction * np.asarray(context.torque_limits) / np.asarray(
        context.nominal.servo_gain)
    vlim = np.asarray(context.velocity_limits, dtype=float)
    dev_n, box = np.tile(dev, n_c), np.tile(vlim, n_c - 1)
    traj, pad = context.reference, n_p + 1
    xs_ss = np.linalg.solve(np.eye(3) - a_s, b_s).astype(float)  # x_s per unit steady u
    ref_q = np.vstack([traj.q, np.repeat(traj.q[-1:], pad, axis=0)])
    task: dict[str, Array] = {}
    if task_scale is not None:
        rest = hess - cost_matrices(phi, gmat, n_p, n_c, (weights[0], 0.0, 0.0))[0]
        task = dict(task_q=task_weights(ref_q, task_scale, weights[0]),
                    task_basis=hessian_basis(gmat.reshape(n_p, 3, n)), hess_rest=rest)
        hess = task_step(task["task_q"][0], task["task_basis"], rest, gmat.reshape(n_p, 3, n),
                         np.zeros((1, n_p, 3)))[0]
    return Design(
        n_p=n_p, n_c=n_c, a_s=a_s, b_s=b_s, xs_ss=xs_ss, phi=phi, gmat=gmat,
        g3=gmat.reshape(n_p, 3, n), hess=hess,
        hess_inv=np.asarray(np.linalg.inv(hess), dtype=float), kx=kx, kr=kr, kv=kv, kp=kp,
        cmat=np.vstack([cdev, np.eye(n)[3:]]), lower=np.concatenate([-dev_n, -box]),
        upper=np.concatenate([dev_n, box]), tdev=tdev, dev=dev, vlim=vlim,
        ref_q=ref_q, ref_v=np.vstack([traj.qdot, np.repeat(traj.qdot[-1:], pad, axis=0)]),
        margin=float(margin), path=bool(path), **task,
    )


class StepTerms(NamedTuple):
    """The QP data of one step for B runs (leading axis B).

    ``shifted`` (B, n) is the warm start; ``lin_q`` (B, Np, 3) [rad], ``h_bar`` (B, Np) [m] and
    ``grad`` (B, Np, 3) [m/rad] the barrier linearization; ``rows`` (B, Np, n) the unit-norm
    obstacle rows, ``scale`` (B, Np) their norms, ``lower_obs`` (B, Np) their lower bounds;
    ``lower_dev``, ``upper_dev`` (B, n) the bounds of the deviation rows [rad/s]; ``g`` (B, n)
    the cost gradient; ``x0`` (B, 6) the prediction's initial state; ``hess`` (n, n) the
    step's Hessian when it changes with k (a task-space cost), else None.
    """

    x0: Array
    shifted: Array
    lin_q: Array
    h_bar: Array
    grad: Array
    rows: Array
    scale: Array
    lower_obs: Array
    lower_dev: Array
    upper_dev: Array
    g: Array
    hess: Array | None = None

    def record(self, plan: Array, unconstrained: bool) -> dict[str, Any]:
        """Run 0 of this step as ``MPC.last`` keeps it: x0, plan, linearization, obstacle rows."""
        scale = self.scale[0]
        return {"x0": self.x0[0], "plan": plan.copy(), "g": self.g[0], "terms": self,
                "unconstrained": unconstrained, "lin_q": self.lin_q[0], "h_bar": self.h_bar[0],
                "grad": self.grad[0], "rows": self.rows[0] * scale[:, None],
                "lower": self.lower_obs[0] * scale}


def obstacle_rows(d: Design, grad: Array) -> tuple[Array, Array]:
    """Unit-norm rows grad_j^T G_j / s_j (B, Np, n) and their norms s_j [m per rad/s]."""
    rows = np.matmul(grad.transpose(1, 0, 2), d.g3).transpose(1, 0, 2)  # Np products (B, 3)(3, n)
    scale = np.sqrt(np.einsum("...jn,...jn->...j", rows, rows))
    return rows / scale[..., None], scale


def start_state(d: Design, qdot: Array) -> tuple[Array, Array, Array]:
    """(x_s, u_prev, plan) at k = 0 from the measured qdot (B, 3): steady servo, held qdot."""
    return qdot @ d.xs_ss.T, np.array(qdot, dtype=float), np.tile(qdot, (1, d.n_c))


def advance_servo(d: Design, x_s: Array, u0: Array) -> Array:
    """The servo modes after the command u0 (B, 3): x_s+ = A_s x_s + B_s u0."""
    return x_s @ d.a_s.T + u0 @ d.b_s.T


def step_terms(d: Design, barrier: Barrier, k: int, x_s: Array, q: Array, qdot: Array,
               plan: Array, u_prev: Array) -> StepTerms:
    """The QP data of step k for B runs: prediction, obstacle rows, input bounds, gradient.

    Parameters
    ----------
    d : Design
        The shared matrices.
    barrier : Barrier
        Evaluated on the (B Np, 3) linearization points at once: one run's barrier, or one
        whose centre is a pair of (B Np,) arrays, each run's believed centre repeated Np times.
    k : int
        Control step.
    x_s, q, qdot, plan, u_prev : arrays
        Per run: servo modes (B, 3), measured q [rad] and qdot [rad/s] (B, 3), the previous
        plan (B, n) and command (B, 3) [rad/s].

    """
    n_b, n_p = q.shape[0], d.n_p
    x0 = np.concatenate([x_s, q], axis=1)
    shifted = np.concatenate([plan[:, 3:], plan[:, -3:]], axis=1)
    free = (x0 @ d.phi.T).reshape(n_b, n_p, 3)  # q_j with U = 0
    if d.path:
        lin_q = free + (shifted @ d.gmat.T).reshape(n_b, n_p, 3)
    else:
        lin_q = np.repeat(q[:, None], n_p, axis=1)
    h_flat, g_flat = barrier.value_and_gradient(lin_q.reshape(-1, 3))
    h_bar, grad = h_flat.reshape(n_b, n_p), g_flat.reshape(n_b, n_p, 3)
    rows, scale = obstacle_rows(d, grad)
    # h_bar + grad . (free_j + G_j U - lin_q_j) >= d_m, each row divided by its norm
    offset = np.einsum("bjk,bjk->bj", grad, lin_q - free)
    lower_obs = (d.margin - h_bar + offset) / scale
    centre = x0 @ d.tdev.T
    centre[:, :3] = qdot
    lo, up = centre - d.upper[: 3 * d.n_c], centre + d.upper[: 3 * d.n_c]
    np.maximum(lo[:, :3], -d.vlim, out=lo[:, :3])
    np.minimum(up[:, :3], d.vlim, out=up[:, :3])
    r = d.ref_q[k + 1 : k + 1 + n_p].ravel()
    v = d.ref_v[k : k + n_p].ravel()
    hess = None
    if d.task_q is not None and d.task_basis is not None and d.hess_rest is not None:
        hess, g = task_step(d.task_q[k], d.task_basis, d.hess_rest, d.g3,
                            free - r.reshape(n_p, 3))
        g = g - d.kv @ v - u_prev @ d.kp.T
    else:
        g = x0 @ d.kx.T - d.kr @ r - d.kv @ v - u_prev @ d.kp.T
    return StepTerms(x0, shifted, lin_q, h_bar, grad, rows, scale, lower_obs, lo, up, g, hess)

