"""Torque-level weights and generalized plants: the designs measure the velocity error too.

The plant is u -> q through tau = M0(q) (qddot_d + T u) + c0(q, qdot)
(:mod:`controllers.lti.inverse_dynamics`), close to T/s^2: a double integrator needs phase lead, and
differentiating the measured position (noise 2e-5 rad at 1 kHz: 0.03 rad/s per sample) is 14
times noisier than the measured velocity (2e-3 rad/s). So, as computed torque does, every
torque-level design measures y = [e; e_dot], e = q_d - q [rad], e_dot = qdot_d - qdot [rad/s]
(measurement groups ``tracking_error`` and ``velocity_error``), and the plant block G outputs
[q; qdot] (qdot = C A x + C B u of the identified model).

The velocity level's weights do not carry over: there u is a velocity [rad/s], here a
mass-normalized acceleration, and the Sec. V disturbance (5, 4, 3 N m at 2-4 Hz) is up to
|T^-1 M0(q)^-1 tau_d| = 30 in u units along the path (:func:`disturbance_bound`), against
W_d = 0.05. :class:`TorqueWeights` states the torque-level specification (docs/regimes.md).
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass

import control as ct
import numpy as np
from numpy.typing import NDArray

from testbed.arm.model import CONTROL_PERIOD_S, NominalArm
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.design.plants import (
    BarrierLinearization,
    GeneralizedPlant,
    SafetyWeights,
    TrackingWeights,
    diag_ss,
    safety_blocks,
    tracking_blocks,
    vec,
)
from testbed.runner.plant import nominal_arm_model
from testbed.scenarios import Scenario


@dataclass(frozen=True)
class TorqueWeights:
    """The torque-level specification (stored in every torque design's sidecar).

    Attributes
    ----------
    tracking : TrackingWeights
        W_p = (s/2 + 30)/(s + 0.03) per joint (bandwidth 30 rad/s, as ``ctc``'s 30 rad/s),
        W_u = 1e-3 per unit of u, W_r = 0.01; W_d is replaced by :attr:`disturbance`.
    disturbance : float
        W_d's DC gain [u units]; None: the scenario's :func:`disturbance_bound`.
    disturbance_corner : float
        W_d(s) = disturbance corner / (s + corner) [rad/s]: the disturbance's band (2-4 Hz,
        12.6-25 rad/s) is inside it.
    velocity_noise : float
        W_n on e_dot [rad/s]: five times the `paper` velocity noise std (2e-3 rad/s).
    effort_corner : float, optional
        w_u [rad/s] of :meth:`effort`; None: W_u constant. With a constant W_u = 1e-3 the `mu`
        design turned the sensor noise into TV(u) = 6643 N m on `paper_torque_free` (ctc:
        2177); rising from 100 rad/s it is 2030 N m, the RMSE 0.33 mm instead of 0.19 mm.

    """

    tracking: TrackingWeights = TrackingWeights(bandwidth=30.0, peak=2.0, low_frequency=1e-3,
                                                effort=1e-3, disturbance=0.0, reference=0.01)
    disturbance: float | None = None
    disturbance_corner: float = 100.0
    velocity_noise: float = 0.01
    effort_corner: float | None = 100.0

    def effort(self) -> ct.TransferFunction:
        """W_u(s) = W_u0 (s / w_u + 1) / (s / (100 w_u) + 1): a hundred times W_u0 above w_u."""
        w_u0, corner = self.tracking.effort, self.effort_corner
        if corner is None:
            return ct.tf([w_u0], [1.0])
        return ct.tf([w_u0 / corner, w_u0], [1.0 / (100.0 * corner), 1.0])


def disturbance_bound(scenario: Scenario, transform: Array, stride: int = 50) -> float:
    """Max over the lap and the signs of |T^-1 M0(q)^-1 tau_d|_inf [u units].

    tau_d: the Sec. V amplitudes of ``scenario`` (per joint, every sign combination), M0 at
    the reference every ``stride`` control periods. 0 when the disturbance is off.
    """
    if not scenario.disturbance.enabled:
        return 0.0
    arm = NominalArm(nominal_arm_model(scenario))
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.path.period_s)
    t_inv = np.linalg.inv(transform)
    amp = np.asarray(scenario.disturbance.amplitude, dtype=float)
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    worst = 0.0
    for q in traj.q[::stride]:
        accel = np.linalg.solve(arm.mass_matrix(q), (signs * amp).T)
        worst = max(worst, float(np.abs(t_inv @ accel).max()))
    return worst


#: Where the cover's two parts meet [rad/s]: above it the family's relative error is the mass
#: error alone (the frozen stiffness is under 0.005 of the double integrator there).
MASS_COVER_FROM = 10.0
#: Margin on the measured feedback residual (the grid's gaps).
FEEDBACK_MARGIN = 1.1


@dataclass(frozen=True)
class FeedbackResidual:
    """Delta_k: what the linearized family adds to G_0 (I + E) below :data:`MASS_COVER_FROM`.

    Below the split each member i is, exactly, q = G_0 (I + E_i) (u + Delta_k,i q): E_i its
    relative error at the split (the mass error, flat in frequency) and
    Delta_k,i(jw) = (I + E_i)^-1 G_0^-1 - G_i^-1, the frozen stiffness and damping of the
    perturbed arm along the path [u units per rad]. The plant sees (I + E_i) Delta_k,i, of norm
    at most (1 + |E_i|) |Delta_k,i|: :attr:`bound` is the constant weight W_k. (A multiplicative
    cover of the same members is 0.8-0.93 below 1 rad/s, since a stiffness k on 1/s^2 is a
    relative error k / w^2: no design reached mu < 1 against it.)

    Attributes
    ----------
    omega : (F,) [rad/s]
        The grid below the split.
    measured : (F,)
        max over the members of sigma_max(Delta_k,i(jw)) [u units per rad].
    bound : float
        W_k = FEEDBACK_MARGIN (1 + max |E_i|) max(measured): the constant weight of Delta_k.

    """

    omega: Array
    measured: Array
    bound: float


def feedback_residual(omega: Array, nominal: NDArray[np.complex128],
                      responses: NDArray[np.complex128]) -> FeedbackResidual:
    """:class:`FeedbackResidual` of a family (``responses`` (K, F, 3, 3), ``nominal`` (F, 3, 3)).

    The split is the first grid frequency >= :data:`MASS_COVER_FROM`; E_i is member i's
    relative error there.
    """
    split = int(np.searchsorted(omega, MASS_COVER_FROM))
    e = np.linalg.solve(nominal[split][None], responses[:, split]) - np.eye(3)
    g0_inv = np.linalg.inv(nominal[:split])
    gi_inv = np.linalg.inv(responses[:, :split])
    delta = np.einsum("kij,fjl->kfil", np.linalg.inv(np.eye(3)[None] + e), g0_inv) - gi_inv
    measured = np.linalg.norm(delta, ord=2, axis=(2, 3)).max(axis=0)
    e_max = float(np.linalg.norm(e, ord=2, axis=(1, 2)).max())
    return FeedbackResidual(omega=np.asarray(omega[:split]), measured=measured,
                            bound=FEEDBACK_MARGIN * (1.0 + e_max) * float(measured.max()))


def with_velocity(g: ct.StateSpace) -> ct.StateSpace:
    """G with outputs [q; qdot]: qdot = C A x + C B u of q = C x (D = 0)."""
    c = np.asarray(g.C)
    return ct.ss(g.A, g.B, np.vstack([c, c @ g.A]), np.vstack([g.D, c @ g.B]))


def _velocity_blocks(w: TorqueWeights) -> list[ct.InputOutputSystem]:
    """e_dot = W_n n_v - qdot."""
    return [
        diag_ss(ct.tf([w.velocity_noise], [1.0]), 3, "nv", "nvw", "Wnv"),
        ct.summing_junction(inputs=["nvw", "-qd"], output="ed", dimension=3, name="err_v"),
    ]


def _blocks(g: ct.StateSpace, w_unc: ct.TransferFunction, w: TorqueWeights, d_gain: float,
            feedback: float | None, task: Array | None = None) -> list[ct.InputOutputSystem]:
    """Tracking with W_d a low-pass, e_dot, and Delta_k (z_k = W_k q, w_k into the plant).

    ``task``: W_p weights T e instead of e (the task-space weight of ``dsa_mu_task``).
    """
    corner = w.disturbance_corner
    w_d = ct.tf([d_gain * corner], [1.0, corner])
    extra = () if feedback is None else ("wk",)
    blocks = tracking_blocks(with_velocity(g), w_unc, w.tracking, task=task, disturbance=w_d,
                             plant_inputs=extra, effort=w.effort()) + _velocity_blocks(w)
    if feedback is not None:
        blocks.append(diag_ss(ct.tf([feedback], [1.0]), 3, "q", "zk", "Wk"))
    return blocks


def torque_tracking(g: ct.StateSpace, w_unc: ct.TransferFunction, w: TorqueWeights,
                    d_gain: float, feedback: float) -> GeneralizedPlant:
    """``mu`` at the torque level: z = [W_p e; W_u u], y = [e; e_dot].

    Delta = diag(Delta_p (input multiplicative, W_I), Delta_k (feedback q -> plant input, the
    constant W_k = ``feedback``, :class:`FeedbackResidual`), Delta_perf). The exogenous inputs
    are the reference perturbation r, the disturbance d (through the low-pass W_d of DC gain
    ``d_gain`` [u units]) and the velocity noise n_v.
    """
    p = ct.interconnect(_blocks(g, w_unc, w, d_gain, feedback),
                        inplist=["wd", "wk", "r", "d", "nv", "u"],
                        outlist=["zd", "zk", "zp", "zu", "e", "ed"])
    return GeneralizedPlant(
        p, blk=[[3, 3], [3, 3], [9, 6]], nmeas=6, ncon=3,
        inputs=vec("wd") + vec("wk") + vec("r") + vec("d") + vec("nv") + vec("u"),
        outputs=vec("zd") + vec("zk") + vec("zp") + vec("zu") + vec("e") + vec("ed"))


def torque_performance(g: ct.StateSpace, w: TorqueWeights, d_gain: float) -> GeneralizedPlant:
    """``hinf`` at the torque level: the nominal performance of :func:`torque_tracking`."""
    with warnings.catch_warnings():  # W_I's output and the wd input stay unconnected
        warnings.simplefilter("ignore", UserWarning)
        p = ct.interconnect(_blocks(g, ct.tf([0.0], [1.0]), w, d_gain, None),
                            inplist=["r", "d", "nv", "u"], outlist=["zp", "zu", "e", "ed"])
    return GeneralizedPlant(p, blk=[[9, 6]], nmeas=6, ncon=3,
                            inputs=vec("r") + vec("d") + vec("nv") + vec("u"),
                            outputs=vec("zp") + vec("zu") + vec("e") + vec("ed"))


def torque_safety(g: ct.StateSpace, w_unc: ct.TransferFunction, w: TorqueWeights,
                  d_gain: float, feedback: float, sw: SafetyWeights, bar: BarrierLinearization,
                  task: Array | None = None) -> GeneralizedPlant:
    """``dsa_mu`` at the torque level: the velocity level's SAGP with y = [e; e_dot; s].

    The safety channel is :func:`testbed.design.plants.safety_blocks`';
    Delta = diag(Delta_p, Delta_k, delta_theta, delta_s, Delta_perf). ``task``: W_p on T e.
    """
    blocks = _blocks(g, w_unc, w, d_gain, feedback, task) + safety_blocks(sw, bar)
    p = ct.interconnect(
        blocks, inplist=["wd", "wk", "ws1", "ws2", "r", "d", "sig", "n", "nv", "u"],
        outlist=["zd", "zk", "zs1", "zs2", "zp", "zs", "zu", "e", "ed", "s"])
    return GeneralizedPlant(
        p, blk=[[3, 3], [3, 3], [1, 0], [1, 0], [13, 7]], nmeas=9, ncon=3,
        inputs=(vec("wd") + vec("wk") + ["ws1", "ws2"] + vec("r") + vec("d") + ["sig"]
                + vec("n") + vec("nv") + vec("u")),
        outputs=(vec("zd") + vec("zk") + ["zs1", "zs2"] + vec("zp") + ["zs"] + vec("zu")
                 + vec("e") + vec("ed") + vec("s")))
