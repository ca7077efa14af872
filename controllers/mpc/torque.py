"""Torque-level linear MPC: :class:`~controllers.mpc.controller.MPC` on the acceleration model.

At the torque level (``actuation.level = "torque"``, docs/regimes.md) the MPC acts, as every
torque-level design does, through the nominal inverse dynamics
(``controllers/lti/inverse_dynamics.py``)

    tau = M0(q) a + c0(q, qdot)                                        [N m]

and plans the acceleration a [rad/s^2] with the model a -> q identified at synthesis
(``python -m testbed synthesize --regime paper_torque``, stored as ``acceleration.model.npz``;
x = [x_v (3); q (3)], 1 ms, read by :func:`controllers.mpc.store.load_prediction_model`).

Full command, not a deviation. The model was identified from the deviation of a about the
reference run against the deviation of q; c0 carries the joint damping, so on the nominal arm
qddot = a up to Coulomb friction and the map is linear in the full signals as well (as the
velocity level's servo u -> q is). So, as :class:`~controllers.mpc.controller.MPC` plans the full
velocity command and weights its distance to the feedforward qdot_d, this one plans the full
acceleration and weights its distance to the feedforward qddot_d:

    min  sum_j ||q_j - q_d,k+j||^2_Q + ||a_j - qddot_d,k+j||^2_R + sum_{j<Nc} ||a_j - a_{j-1}||^2_S
    s.t. |M0(q_k) a_j + c0(q_k, qdot_k)| <= rho tau_max,   j < Nc     (torque rows, exact at j = 0)
         |a_j| <= a_max,                                   j < Nc     (acceleration box)
         h(qbar_j) + grad h(qbar_j) . (q_j - qbar_j) >= d_m,  j = 1..Np  (obstacle, as ``mpc``)

The velocity modes x_v are measured, not estimated: the model's velocity is C_v x_v (the
increment rows of A), and at every step x_v = C_v^-1 qdot from the measured qdot. Checked on
``paper_torque_free`` under ``ctc`` (seed 0, 3 s): the 20-step prediction of q is off by
1.3e-4 rad on average (0.17 mm at most), as a double integrator's; propagating x_v open loop
from k = 0 (what ``start_state`` does with the servo's unmeasured modes) drifts by 1.2e-2 rad,
since friction is not in the model. The QPs, the exact unconstrained shortcut and the fallbacks
are :class:`~controllers.mpc.controller.MPC`'s.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import control
import numpy as np

from controllers.base import ControllerContext, Observation
from controllers.batched import BatchPolicy, LoopedPolicy, copies
from controllers.mpc.controller import MPC
from controllers.mpc.model import ROW_UPPER, Design, step_terms
from testbed.arm.types import Array, CommandLevel
from testbed.errors import ControllerError

#: Horizons [steps]: 40 ms of prediction (the velocity MPC's 20 ms leaves a poorly damped
#: double integrator: zeta 0.64 at the same Q), 5 free accelerations.
DEFAULT_NP, DEFAULT_NC = 40, 5
#: Weights: position error [1/rad^2], a - qddot_d [s^4/rad^2], rate a_j - a_{j-1} [s^4/rad^2].
#: On the model they give a linear law kp ~ 3.3e3 1/s^2, kd ~ 80 1/s, slowest pole -44 1/s.
DEFAULT_Q, DEFAULT_R, DEFAULT_S = 1e4, 1e-3, 1e-4
#: Fraction rho of the motors' torque limits the plan may use.
DEFAULT_TORQUE_FRACTION = 0.9
#: Acceleration box a_max [rad/s^2] per joint: what joint 3 reaches alone at 0.9 of its 20 N m
#: (0.06 kg m^2); the torque rows bind first for joints 1, 2 (~25, ~55 rad/s^2 alone). It keeps
#: plans out of M0's weak directions (cond M0 ~ 100), where the torque rows alone allow
#: O(1e3) rad/s^2. 50 rad/s^2 was too tight: the Sec. V disturbance (3 N m on joint 3) needs
#: about that, the box saturated and paper_torque_free diverged at 3.56 s.
DEFAULT_ACCEL_LIMIT = 300.0


def torque_design(d: Design, context: ControllerContext, accel_limit: float) -> Design:
    """The velocity :class:`Design` of ``d`` turned into the acceleration one.

    Rows [0, n): the torque rows M0 a_j (filled per step, bounds per step), [n, 2n): the box
    |a_j| <= a_max. ``ref_v`` holds qddot_d (padded with zeros, the padded q_d being at rest),
    so the R term weights a - qddot_d; ``vlim`` is the box (the shift fallback clips to it),
    ``dev`` infinite (no deviation clip about qdot).
    """
    n = 3 * d.n_c
    traj = context.reference
    accel = np.vstack([traj.qddot, np.zeros((d.n_p + 1, 3))])
    limit = np.full(3, float(accel_limit))
    box = np.tile(limit, d.n_c)
    return dataclasses.replace(
        d, cmat=np.vstack([np.eye(n), np.eye(n)]), lower=np.concatenate([-box, -box]),
        upper=np.concatenate([box, box]), tdev=np.zeros((n, 6)), dev=np.full(3, np.inf),
        vlim=limit, ref_v=accel)


class TorqueMPC(MPC):
    """``mpc_torque``: linear MPC on the acceleration model, tau = M0(q) a + c0(q, qdot) [N m].

    Parameters
    ----------
    model : control.StateSpace
        Discrete model a -> q with x = [x_v (3); q (3)], 1 ms (``acceleration.model.npz``).
    accel_limit : float
        a_max > 0 [rad/s^2], the box on every planned acceleration.
    **options
        :class:`~controllers.mpc.controller.MPC`'s keywords, with this level's defaults: ``horizon``
        Np and ``control_horizon`` Nc [steps] (40, 5), ``q_weight`` Q [1/rad^2], ``r_weight``
        R [s^4/rad^2] on a - qddot_d and ``s_weight`` S [s^4/rad^2] on a_j - a_{j-1}
        (1e4, 1e-3, 1e-4), ``torque_fraction`` rho (the torque rows keep
        |M0 a + c0| <= rho tau_max [N m], 0.9), ``distance_margin`` d_m [m] (the knob, as
        ``mpc``'s), ``linearize``, ``slack_penalty``, ``name``.

    """

    command_level: CommandLevel = "torque"  # type: ignore[assignment]  # MPC: "velocity"

    def __init__(self, model: control.StateSpace, *, accel_limit: float = DEFAULT_ACCEL_LIMIT,
                 **options: Any) -> None:
        if not (np.isfinite(accel_limit) and accel_limit > 0):
            raise ControllerError(f"accel_limit must be > 0 [rad/s^2], got {accel_limit!r}")
        defaults: dict[str, Any] = {
            "horizon": DEFAULT_NP, "control_horizon": DEFAULT_NC, "q_weight": DEFAULT_Q,
            "r_weight": DEFAULT_R, "s_weight": DEFAULT_S,
            "torque_fraction": DEFAULT_TORQUE_FRACTION, "name": "mpc_torque"}
        super().__init__(model, **(defaults | options))
        self.accel_limit = float(accel_limit)

    def reset(self, context: ControllerContext) -> None:
        """:meth:`MPC.reset`, then the acceleration design's input rows and QPs."""
        super().reset(context)
        d = self.design = torque_design(self.design, context, self.accel_limit)
        n_p = self.n_p
        self._m_obs = m_obs = len(d.lower)
        self._cmat = np.vstack([d.cmat, self._cmat[-n_p:]])  # keep the preconditioner rows
        self._l = np.concatenate([d.lower, np.full(n_p, -ROW_UPPER)])
        self._u = np.concatenate([d.upper, np.full(n_p, ROW_UPPER)])
        mass, _ = context.nominal.dynamics(context.reference.q[0], context.reference.qdot[0])
        self._fill_torque_rows(mass)
        self._build_qps()
        self._z = np.zeros(m_obs + n_p)  # the soft QP's duals start at zero in its build
        self._tau_max = self.torque_fraction * np.asarray(context.torque_limits, dtype=float)
        self._v_inv = np.linalg.inv(np.asarray(self._model.A)[3:, :3] / context.dt)  # C_v^-1
        self._u_prev = context.reference.qddot[:1].copy()
        self._plan = np.tile(self._u_prev, (1, self.n_c))

    def _fill_torque_rows(self, mass: Array) -> None:
        """Rows [0, n) of both constraint matrices: block-diag(M0, ..., M0)."""
        block = np.kron(np.eye(self.n_c), mass)
        n = 3 * self.n_c
        self.design.cmat[:n] = block  # read by unconstrained_plans
        self._cmat[:n, :n] = block

    def step(self, obs: Observation) -> Array:
        """Joint torque tau = M0(q) a_0 + c0(q, qdot) [N m] of the optimal plan's a_0."""
        ctx = self._ctx
        if ctx is None:
            raise ControllerError(f"{self.name}.step called before reset")
        d, q, qdot = self.design, obs.q[None], obs.qdot[None]
        mass, bias = ctx.nominal.dynamics(obs.q, obs.qdot)
        self._fill_torque_rows(mass)
        x_v = qdot @ self._v_inv.T
        terms = step_terms(d, ctx.barrier, obs.k, x_v, q, qdot, self._plan, self._u_prev)
        n_c = self.n_c
        terms = terms._replace(lower_dev=np.tile(-self._tau_max - bias, (1, n_c)),
                               upper_dev=np.tile(self._tau_max - bias, (1, n_c)))
        shortcut = self.plan_one(terms, obs.qdot)
        self._u_prev = self._plan[:, :3].copy()
        self.last = terms.record(self._plan[0], shortcut)
        return np.asarray(mass @ self._u_prev[0] + bias, dtype=float)

    def batched(self, n: int, nthread: int = 0) -> BatchPolicy:
        """N independent copies in a loop (:class:`~controllers.batched.LoopedPolicy`), exact.

        Not :class:`~controllers.mpc.batched.BatchedMPC`, which :class:`MPC` would hand down:
        it propagates the servo modes open loop and returns the plan itself, where this
        controller measures x_v and turns a_0 into a torque through M0(q) per run.
        """
        return LoopedPolicy([copies(self)() for _ in range(n)])
