"""Linear MPC on the identified outer-loop model, solved with proxsuite's dense ProxQP.

Model (identified on the nominal arm at synthesis, ``outer_loop.model.npz``,
:func:`load_prediction_model`): x = [x_s; q], x+ = A x + B u, q = C x, 1 ms. The servo modes
x_s are propagated open loop (A_s stable, spectral radius ~0.7 per ms, started at the steady
state of the measured velocity); the q part is the measured q at every step. Decision
U = (u_0, ..., u_{Nc-1}); u_j = u_{Nc-1} for j >= Nc.

    min  sum_{j=1..Np} ||q_j - q_d,k+j||^2_Q + sum_{j=0..Np-1} ||u_j - qdot_d,k+j||^2_R
         + sum_{j=0..Nc-1} ||u_j - u_{j-1}||^2_S                    (u_{-1}: last command)
    s.t. |u_j| <= v_max                                              (servo command range, box)
         |u_0 - qdot_k| <= rho tau_max / kv,  |u_j - d_{j-1}| <= rho tau_max / kv,  j < Nc
         h(qbar_j) + grad h(qbar_j) . (q_j - qbar_j) >= d_m,           j = 1..Np

The deviation rows keep the servo torque kv (u - qdot) in its limit (exact at j = 0; for j >= 1
the predicted d_{j-1} = (q_j - q_{j-1})/dt stands in for qdot). qbar: the previous plan's path
shifted by one step (``linearize="path"``) or the current q (``"current"``), every step.

A feasible unconstrained optimum is taken without a solver (it is then exact;
``controllers/mpc/unconstrained.py``). Infeasible or unsolved QP: one slack s >= 0 on the
obstacle rows with the exact penalty rho_s s (the hard solution whenever that exists and rho_s
exceeds its multipliers' sum); then the previous plan shifted and clipped
(``controllers/mpc/fallback.py``). :attr:`MPC.stats`.

N runs in lockstep (``MPC.batched``) solve their hard QPs together and exactly
(``controllers/mpc/active_set.py``); a run that solver leaves comes back to its MPC's ProxQP.

Diagnostics (:mod:`controllers.base`), per step: ``mpc_qp``, a QP was solved (False: the
shortcut); ``safety_active``, the plan rests on its obstacle rows: one of their multipliers
above ``model.ACTIVE_DUAL_TOL`` in the QP that gave the plan, or the shifted plan of a failed
step (``controllers/mpc/fallback.py``).
"""

from __future__ import annotations

from typing import Any, Literal

import control
import numpy as np
from proxsuite import proxqp

from controllers.base import MPC_QP, SAFETY_ACTIVE, Controller, ControllerContext, Observation
from controllers.batched import BatchPolicy
from controllers.mpc.batched import BatchedMPC
from controllers.mpc.fallback import SoftQP, shifted_plan
from controllers.mpc.model import (
    QP_MU_IN,
    ROW_UPPER,
    StepTerms,
    advance_servo,
    dense_qp,
    design,
    obstacle_rows,
    rows_bind,
    start_state,
    step_terms,
)
from controllers.mpc.store import checked_model
from controllers.mpc.unconstrained import unconstrained_plans
from testbed.arm.types import Array
from testbed.errors import ControllerError

DEFAULT_NP, DEFAULT_NC = 20, 5
#: Weights: position error [1/rad^2], deviation from qdot_d [s^2/rad^2], rate [s^2/rad^2].
DEFAULT_Q, DEFAULT_R, DEFAULT_S = 1e4, 5.0, 1.0
#: Fraction rho of the servo's unsaturated range tau_max / kv used as the deviation bound.
DEFAULT_TORQUE_FRACTION = 0.9
#: Distance buffer d_m [m] (the CBF filter's, same reason: obstacle-localization error).
DEFAULT_DISTANCE_MARGIN = 0.01
#: Exact-penalty weight on the obstacle slack [cost per m].
DEFAULT_SLACK_PENALTY = 1e5


class MPC(Controller):
    """Velocity-level linear MPC with input, torque-deviation and obstacle constraints.

    Parameters
    ----------
    model : control.StateSpace
        Discrete outer-loop model u -> q with x = [x_s (3); q (3)]
        (:func:`load_prediction_model`; ``controllers.registry`` hands in the stored one).
    horizon, control_horizon : int
        Np and Nc [steps].
    q_weight, r_weight, s_weight : float
        Q [1/rad^2], R [s^2/rad^2], S [s^2/rad^2] (scalar times identity).
    torque_fraction : float
        rho in (0, 1]: the deviation bound is rho tau_max / kv [rad/s].
    distance_margin : float
        d_m >= 0 [m].
    linearize : {"path", "current"}
        Linearization points of h: the shifted previous plan, or the current q.
    slack_penalty : float
        Exact-penalty weight of the fallback QP.
    task_scale : (3,) or None
        Weight the position error in task space (``controllers/mpc/task.py``): Q_k =
        q_weight T_k^T T_k with T_k = diag(task_scale) J_task(q_d,k) over (x, y, tool angle)
        [1/m, 1/m, 1/rad]; None: Q = q_weight I in joint space.
    name : str
        The controller's name in results.

    """

    command_level = "velocity"
    diagnostics = (SAFETY_ACTIVE, MPC_QP)
    safety_kind = "MPC obstacle rows binding"

    def __init__(
        self,
        model: control.StateSpace,
        *,
        horizon: int = DEFAULT_NP,
        control_horizon: int = DEFAULT_NC,
        q_weight: float = DEFAULT_Q,
        r_weight: float = DEFAULT_R,
        s_weight: float = DEFAULT_S,
        torque_fraction: float = DEFAULT_TORQUE_FRACTION,
        distance_margin: float = DEFAULT_DISTANCE_MARGIN,
        linearize: Literal["path", "current"] = "path",
        slack_penalty: float = DEFAULT_SLACK_PENALTY,
        task_scale: tuple[float, float, float] | None = None,
        name: str = "mpc",
    ) -> None:
        if not (1 <= control_horizon <= horizon):
            raise ControllerError(f"need 1 <= Nc <= Np, got Nc={control_horizon}, Np={horizon}")
        if min(q_weight, r_weight, slack_penalty) <= 0 or s_weight < 0:
            raise ControllerError(f"weights must be positive (S >= 0), got Q={q_weight}, "
                                  f"R={r_weight}, S={s_weight}, slack={slack_penalty}")
        if not 0 < torque_fraction <= 1 or distance_margin < 0:
            raise ControllerError(f"need 0 < torque_fraction <= 1 and distance_margin >= 0, "
                                  f"got {torque_fraction}, {distance_margin}")
        if linearize not in ("path", "current"):
            raise ControllerError(f"linearize must be 'path' or 'current', got {linearize!r}")
        if task_scale is not None and not (len(task_scale) == 3 and min(task_scale) > 0):
            raise ControllerError(f"task_scale must be 3 positive numbers, got {task_scale!r}")
        self.name = name
        self.task_scale: tuple[float, float, float] | None = None
        if task_scale is not None:
            self.task_scale = (float(task_scale[0]), float(task_scale[1]), float(task_scale[2]))
        self._model = model
        self.n_p, self.n_c = horizon, control_horizon
        self.weights = (float(q_weight), float(r_weight), float(s_weight))
        self.torque_fraction, self.distance_margin = torque_fraction, distance_margin
        self.linearize, self.slack_penalty = linearize, slack_penalty
        self.stats: dict[str, Any] = {}
        self.obstacle_active = self.solved_qp = False  # the last step's diagnostics
        self._ctx: ControllerContext | None = None

    def reset(self, context: ControllerContext) -> None:
        """Build the prediction, the cost, both QPs and the padded reference."""
        abc = checked_model(self._model, context.dt)
        self._ctx, n_p, n = context, self.n_p, 3 * self.n_c
        self.design = d = design(abc, context, n_p, self.n_c, self.weights,
                                 self.torque_fraction, self.distance_margin,
                                 self.linearize == "path", self.task_scale)
        # Rows: [0, n) deviation (u_0's bounds meet the box), [n, 2n - 3) box of u_1..u_{Nc-1},
        # [2n - 3, 2n - 3 + Np) obstacle, unit-norm. Soft QP: one more column (s), one more row.
        self._m_obs = m_obs = len(d.lower)
        self._cmat = np.vstack([d.cmat, np.zeros((n_p, n))])
        self._l = np.concatenate([d.lower, np.full(n_p, -ROW_UPPER)])
        self._u = np.concatenate([d.upper, np.full(n_p, ROW_UPPER)])
        # Representative obstacle rows for the preconditioner: the linearization at q_d(0).
        q0 = np.repeat(context.reference.q[:1], n_p, axis=0)
        grad0 = context.barrier.value_and_gradient(q0)[1]
        self._cmat[m_obs:] = obstacle_rows(d, grad0[None])[0][0]
        self._hess = d.hess
        self._build_qps()
        self._plan = np.zeros((1, n))
        self._z = np.zeros(len(self._l))
        self._x_s, self._u_prev = np.zeros((1, 3)), np.zeros((1, 3))
        self.last: dict[str, Any] = {}
        self.obstacle_active = self.solved_qp = False
        self._scale = np.ones(n_p)
        self.stats = {
            "steps": 0, "solved": 0, "unconstrained": 0, "not_solved": 0, "hard_status": {},
            "hard_pri_res_max": 0.0, "soft_fallback": 0, "shift_fallback": 0,
            "violation_max_m": 0.0, "iterations_total": 0, "iterations_mean": 0.0}

    def _build_qps(self) -> None:
        """The hard QP and the soft one (one slack on every obstacle row)."""
        self.qp = dense_qp(self.design.hess, self._cmat, self._l, self._u)
        self._soft = SoftQP(self.design.hess, self._cmat, self._l, self._u, self._m_obs)

    def step(self, obs: Observation) -> Array:
        """Velocity command u_0 [rad/s] of the optimal plan."""
        ctx = self._ctx
        if ctx is None:
            raise ControllerError("MPC.step called before reset")
        d, qdot = self.design, obs.qdot[None]
        if obs.k == 0:
            self._x_s, self._u_prev, self._plan = start_state(d, qdot)
        terms = step_terms(d, ctx.barrier, obs.k, self._x_s, obs.q[None], qdot, self._plan,
                           self._u_prev)
        shortcut = self.plan_one(terms, obs.qdot)
        u0 = self._plan[:, :3]
        self.last = terms.record(self._plan[0], shortcut)
        self._x_s = advance_servo(d, self._x_s, u0)
        self._u_prev = u0.copy()
        return self._u_prev[0]

    def diagnose(self, out: Array) -> None:
        """``safety_active`` and ``mpc_qp`` of the last step (out (2,))."""
        out[0], out[1] = self.obstacle_active, self.solved_qp

    def plan_one(self, terms: StepTerms, qdot: Array) -> bool:
        """The plan of one run: the exact unconstrained one where feasible (True), else the QP."""
        plans, feasible = unconstrained_plans(self.design, terms)
        if feasible[0]:
            self._plan[0] = self.accept_unconstrained(plans[0])
        else:
            self.load_qp(terms, 0)
            self.qp.solve()
            self._plan[0] = self.finish_qp(terms, 0, qdot)
        return bool(feasible[0])

    def load_rows(self, terms: StepTerms, i: int) -> None:
        """Write run i's rows, bounds and Hessian of ``terms`` into this MPC's QP data."""
        n, m_obs = 3 * self.n_c, self._m_obs
        self._cmat[m_obs:] = terms.rows[i]
        self._l[m_obs:] = terms.lower_obs[i]
        self._l[:n], self._u[:n] = terms.lower_dev[i], terms.upper_dev[i]
        self._scale[:] = terms.scale[i]
        if terms.hess is not None:  # a task-space cost: the Hessian of step k
            self._hess = terms.hess

    @property
    def duals(self) -> Array:
        """The hard QP's multipliers of the last step that solved it (default warm start)."""
        return self._z

    def load_qp(self, terms: StepTerms, i: int, duals: Array | None = None) -> None:
        """Write run i's rows of ``terms`` into the hard QP and warm-start it (solve next).

        ``qp.solve()`` then equals ``qp.solve(shifted, None, z)``: proxsuite's warm start only
        copies x and z into ``qp.results`` (which ``update`` has just zeroed); z: ``duals``.
        """
        if duals is not None:
            self._z[:] = duals
        self.load_rows(terms, i)
        self.qp.update(H=None if terms.hess is None else self._hess, g=terms.g[i],
                       C=self._cmat, l=self._l, u=self._u, update_preconditioner=False,
                       mu_in=QP_MU_IN)
        self._z[self._m_obs : -1] = self._z[self._m_obs + 1 :]  # shift with the plan
        self.qp.results.x[:] = terms.shifted[i]
        self.qp.results.z[:] = self._z

    def accept_unconstrained(self, plan: Array) -> Array:
        """The plan of a step whose unconstrained optimum is feasible (no solver, zero duals)."""
        for key in ("steps", "solved", "unconstrained"):
            self.stats[key] += 1
        self.obstacle_active = self.solved_qp = False
        self._z[:] = 0.0
        self.stats["iterations_mean"] = self.stats["iterations_total"] / self.stats["steps"]
        return plan

    def finish_qp(self, terms: StepTerms, i: int, qdot: Array) -> Array:
        """Run i's plan after the hard solve, else the fallback's; the solver counts updated."""
        self.stats["steps"] += 1
        self.solved_qp = True
        res = self.qp.results
        self.stats["iterations_total"] += int(res.info.iter)
        status = res.info.status
        if status == proxqp.QPSolverOutput.PROXQP_SOLVED:
            self.stats["solved"] += 1
            plan, self._z = res.x, res.z.copy()
            self.obstacle_active = rows_bind(self._z[self._m_obs :])
        else:
            self.stats["hard_pri_res_max"] = max(self.stats["hard_pri_res_max"],
                                                 float(res.info.pri_res))
            plan = self.fail_hard(terms, i, qdot, str(status).rsplit(".", 1)[-1])
        self.stats["iterations_mean"] = self.stats["iterations_total"] / self.stats["steps"]
        return plan

    def fail_hard(self, terms: StepTerms, i: int, qdot: Array, status: str) -> Array:
        """Run i's plan from the fallbacks: its hard QP (rows loaded) failed with ``status``."""
        self.stats["not_solved"] += 1
        self.stats["hard_status"][status] = self.stats["hard_status"].get(status, 0) + 1
        return self._fallback(terms.g[i], terms.shifted[i], qdot)

    def _fallback(self, g: Array, shifted: Array, qdot: Array) -> Array:
        """The soft QP's plan (exact slack penalty), else the shifted plan clipped."""
        hess = self._hess if self.design.task_q is not None else None
        plan, iterations, binds = self._soft.solve(self._cmat, self._l, self._u, hess, g,
                                                   shifted, self.slack_penalty)
        self.stats["iterations_total"] += iterations
        if plan is not None:
            self.stats["soft_fallback"] += 1
            self.obstacle_active = binds
            # Violation of the linearized obstacle rows in metres (the slack is per unit row).
            m = self._m_obs
            viol = float(np.max((self._l[m:] - self._cmat[m:] @ plan) * self._scale))
            self.stats["violation_max_m"] = max(self.stats["violation_max_m"], viol)
            return plan
        self.stats["shift_fallback"] += 1
        self.obstacle_active = True  # no plan of the rows: counted as their failing step
        return shifted_plan(self.design, shifted, qdot)

    # ---- N runs in lockstep -------------------------------------------------------------
    def batched(self, n: int, nthread: int = 0) -> BatchPolicy:
        """N copies of this MPC in lockstep (:class:`controllers.mpc.batched.BatchedMPC`)."""
        return BatchedMPC(self, n, nthread)
