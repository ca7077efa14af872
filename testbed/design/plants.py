"""Weights and generalized plants of the four designs (equations in docs/formulation.md).

All plants are continuous-time and in *deviation* coordinates: the feedforward qdot_d is added
outside the controller (sidecar ``feedforward``), so the controller's output u is the feedback
velocity command [rad/s] and the plant output q is the deviation from the reference [rad].

Channel order of every generalized plant (what ``musyn`` expects): uncertainty channels in
``blk`` order, then performance channels, then measurements (outputs) / controls (inputs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from testbed.arm.types import Array


def vec(name: str, n: int = 3) -> list[str]:
    """Signal names name[0..n-1]."""
    return [f"{name}[{i}]" for i in range(n)]


def first_order(gain_dc: float, gain_hf: float, corner: float) -> ct.TransferFunction:
    """W(s) = (gain_hf s + gain_dc corner)/(s + corner): DC gain ``gain_dc``, HF ``gain_hf``."""
    return ct.tf([gain_hf, gain_dc * corner], [1.0, corner])


def diag_ss(w: ct.TransferFunction, n: int, inputs: str, outputs: str, name: str) -> ct.StateSpace:
    """N copies of a SISO weight, as one state-space block with named vector signals."""
    siso = ct.ss(w)
    a = np.kron(np.eye(n), siso.A)
    b = np.kron(np.eye(n), siso.B)
    c = np.kron(np.eye(n), siso.C)
    d = np.kron(np.eye(n), siso.D)
    return ct.ss(a, b, c, d, inputs=vec(inputs, n), outputs=vec(outputs, n), name=name)


def gain_ss(
    k: Array | list[list[float]], inputs: list[str], outputs: list[str], name: str
) -> ct.StateSpace:
    """A static gain block."""
    k = np.atleast_2d(np.asarray(k, dtype=float))
    return ct.ss(np.zeros((0, 0)), np.zeros((0, k.shape[1])), np.zeros((k.shape[0], 0)), k,
                 inputs=inputs, outputs=outputs, name=name)


@dataclass(frozen=True)
class TrackingWeights:
    """Tracking and effort weights shared by every design.

    W_p(s) = (s/M + w_b)/(s + w_b A) per joint: error below 1/W_p; W_u: effort; W_d: size of
    the input (velocity) disturbance; W_r: size of the reference/output perturbation.

    Attributes
    ----------
    bandwidth : float
        w_b [rad/s].
    peak : float
        M, the allowed sensitivity peak.
    low_frequency : float
        A, the allowed error at DC (W_p(0) = 1/A).
    effort : float
        W_u, constant [1/(rad/s)].
    disturbance : float
        W_d, velocity disturbance at the plant input [rad/s per unit input].
    reference : float
        W_r.

    """

    bandwidth: float = 10.0
    peak: float = 2.0
    low_frequency: float = 1e-3
    effort: float = 0.05
    disturbance: float = 0.05
    reference: float = 1.0

    def performance(self) -> ct.TransferFunction:
        """W_p(s)."""
        return ct.tf([1.0 / self.peak, self.bandwidth], [1.0, self.bandwidth * self.low_frequency])


@dataclass(frozen=True)
class SafetyWeights:
    """Weights of the safety channel (DSA-mu).

    Attributes
    ----------
    leak : float
        lambda of the dynamic safety state xi' = -lambda xi + phi [1/s].
    gain : float
        W_s on xi.
    demand : float
        Size of the exogenous barrier demand sigma [m].
    demand_corner : float
        W_sigma(s) = demand * s / (s + demand_corner): the demand is a transient (the
        obstacle arc lasts about a second), so it carries no DC content [rad/s].
    noise : float
        Weight of the measurement noise on the safety signal s [rad].
    activation_nominal : float
        theta_0: the activation theta in [theta_0 - theta_r, theta_0 + theta_r].
    activation_radius : float
        theta_r.
    gradient_error : float
        w_s, relative error of the linearized barrier gradient (Delta_s).

    """

    leak: float = 1.0
    gain: float = 30.0
    demand: float = 0.03
    demand_corner: float = 0.5
    noise: float = 1e-3
    activation_nominal: float = 0.5
    activation_radius: float = 0.5
    gradient_error: float = 0.1


@dataclass(frozen=True)
class BarrierLinearization:
    """The barrier at the reference point nearest the obstacle.

    Attributes
    ----------
    gradient : array (3,)
        g = dh/dq [m/rad].
    direction : array (3,)
        n_q = J^+ n: joint motion per unit outward end-effector motion [rad/m].
    q : array (3,)
        The configuration [rad].
    h : float
        h at that point [m] (negative: the reference is inside the safety zone).

    """

    gradient: Array
    direction: Array
    q: Array
    h: float


@dataclass(frozen=True)
class GeneralizedPlant:
    """A generalized plant with its D-K block structure and channel bookkeeping."""

    P: ct.StateSpace
    blk: list[list[int]]
    nmeas: int
    ncon: int
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)


def _plant_block(g: ct.StateSpace) -> ct.StateSpace:
    """G with outputs q, or [q; qd] (the torque level's velocity, 6 outputs)."""
    outputs = vec("q") if g.noutputs == 3 else vec("q") + vec("qd")
    return ct.ss(g.A, g.B, g.C, g.D, inputs=vec("up"), outputs=outputs, name="G")


#: Shift of the plant's integrators for the S/KS/T plant [rad/s]: with the reference as the only
#: exogenous input, exact integrators violate H-inf's j-omega-axis condition on P21 at w = 0.
INTEGRATOR_SHIFT = 1e-3


def mixed_sensitivity(g: ct.StateSpace, w: TrackingWeights, t_bandwidth: float = 150.0,
                      t_peak: float = 2.0) -> GeneralizedPlant:
    """S/KS/T mixed sensitivity: z = [W_p S r; W_u K S r; W_t T r], y = e = r - q.

    The plant's integrators s = 0 are moved to s = -INTEGRATOR_SHIFT for synthesis.
    """
    w_t = ct.tf([1.0, t_bandwidth / t_peak], [1e-3, t_bandwidth])  # small at low w, 1e3 at HF
    shifted = ct.ss(g.A - INTEGRATOR_SHIFT * np.eye(g.nstates), g.B, g.C, g.D)
    blocks = [
        _plant_block(shifted),
        diag_ss(w.performance(), 3, "e", "zp", "Wp"),
        diag_ss(ct.tf([w.effort], [1.0]), 3, "u", "zu", "Wu"),
        diag_ss(w_t, 3, "q", "zt", "Wt"),
        gain_ss(np.eye(3), vec("u"), vec("up"), "act"),
        ct.summing_junction(inputs=["r", "-q"], output="e", dimension=3, name="err"),
    ]
    p = ct.interconnect(blocks, inplist=["r", "u"], outlist=["zp", "zu", "zt", "e"])
    return GeneralizedPlant(p, blk=[[3, 9]], nmeas=3, ncon=3,
                            inputs=vec("r") + vec("u"),
                            outputs=vec("zp") + vec("zu") + vec("zt") + vec("e"))


def tracking_blocks(g: ct.StateSpace, w_unc: ct.TransferFunction, w: TrackingWeights,
                     task: Array | None = None, disturbance: ct.TransferFunction | None = None,
                     plant_inputs: tuple[str, ...] = (), effort: ct.TransferFunction | None = None
                     ) -> list[ct.InputOutputSystem]:
    """Plant with input multiplicative uncertainty and the tracking error with its weights.

    up = u + wd + W_d d (+ the signals ``plant_inputs``), zd = W_I u, e = W_r r - q;
    z_p = W_p e, or W_p T e with ``task`` T. W_d is the constant ``w.disturbance``, or the
    transfer function ``disturbance``; W_u the constant ``w.effort``, or ``effort``.
    """
    w_d = ct.tf([w.disturbance], [1.0]) if disturbance is None else disturbance
    w_u = ct.tf([w.effort], [1.0]) if effort is None else effort
    extra = [] if task is None else [gain_ss(task, vec("e"), vec("et"), "task")]
    return extra + [
        _plant_block(g),
        diag_ss(w_unc, 3, "u", "zd", "WI"),
        diag_ss(w.performance(), 3, "e" if task is None else "et", "zp", "Wp"),
        diag_ss(w_u, 3, "u", "zu", "Wu"),
        diag_ss(w_d, 3, "d", "dd", "Wd"),
        diag_ss(ct.tf([w.reference], [1.0]), 3, "r", "rr", "Wr"),
        ct.summing_junction(inputs=["u", "wd", "dd", *plant_inputs], output="up", dimension=3,
                            name="inp"),
        ct.summing_junction(inputs=["rr", "-q"], output="e", dimension=3, name="err"),
    ]


def robust_tracking(g: ct.StateSpace, w_unc: ct.TransferFunction,
                    w: TrackingWeights) -> GeneralizedPlant:
    """Classical mu: input multiplicative Delta_p (3x3 full), z = [W_p e; W_u u], y = e."""
    p = ct.interconnect(tracking_blocks(g, w_unc, w), inplist=["wd", "r", "d", "u"],
                        outlist=["zd", "zp", "zu", "e"])
    return GeneralizedPlant(p, blk=[[3, 3], [6, 6]], nmeas=3, ncon=3,
                            inputs=vec("wd") + vec("r") + vec("d") + vec("u"),
                            outputs=vec("zd") + vec("zp") + vec("zu") + vec("e"))


def safety_augmented(g: ct.StateSpace, w_unc: ct.TransferFunction, w: TrackingWeights,
                     sw: SafetyWeights, bar: BarrierLinearization,
                     real_activation: bool = False) -> GeneralizedPlant:
    """The testbed's SAGP: the controller measures the activated barrier deficiency.

    phi = sigma - g^T (I + w_s delta_s) q      (barrier deficiency h_act - h, linearized)
    phi_a = theta phi, theta = theta_0 + theta_r delta_theta     (activation in Delta_s)
    xi' = -lambda xi + phi_a,  z_s = W_s xi    (dynamic safety state)
    y = [e; s], s = n_q phi_a + W_n n          (safety measurement along J^+ n)
    Delta = diag(Delta_p [3x3], delta_theta, delta_s, Delta_perf).
    """
    blocks = tracking_blocks(g, w_unc, w) + safety_blocks(sw, bar)
    p = ct.interconnect(
        blocks, inplist=["wd", "ws1", "ws2", "r", "d", "sig", "n", "u"],
        outlist=["zd", "zs1", "zs2", "zp", "zs", "zu", "e", "s"],
    )
    theta_row = [-1, 0] if real_activation else [1, 0]
    return GeneralizedPlant(
        p, blk=[[3, 3], theta_row, [1, 0], [10, 7]], nmeas=6, ncon=3,
        inputs=vec("wd") + ["ws1", "ws2"] + vec("r") + vec("d") + ["sig"] + vec("n") + vec("u"),
        outputs=vec("zd") + ["zs1", "zs2"] + vec("zp") + ["zs"] + vec("zu") + vec("e") + vec("s"),
    )


def safety_blocks(sw: SafetyWeights, bar: BarrierLinearization) -> list[ct.InputOutputSystem]:
    """The safety channel of :func:`safety_augmented` on the plant output q (signal names there)."""
    gv, nq = bar.gradient.reshape(1, 3), bar.direction.reshape(3, 1)
    return [
        gain_ss(gv, vec("q"), ["gq"], "grad"),
        gain_ss(sw.gradient_error * gv, vec("q"), ["zs2"], "grad_err"),
        ct.ss(ct.tf([sw.demand, 0.0], [1.0, sw.demand_corner]), inputs=["sig"],
              outputs=["sigw"], name="Wsig"),
        ct.summing_junction(inputs=["sigw", "-gq", "-ws2"], output="phi", name="deficiency"),
        gain_ss([[sw.activation_radius]], ["phi"], ["zs1"], "theta_r"),
        gain_ss([[sw.activation_nominal]], ["phi"], ["phin"], "theta_0"),
        ct.summing_junction(inputs=["phin", "ws1"], output="phia", name="activation"),
        ct.ss([[-sw.leak]], [[1.0]], [[sw.gain]], [[0.0]], inputs=["phia"], outputs=["zs"],
              name="xi"),
        gain_ss(nq, ["phia"], vec("sd"), "dir"),
        diag_ss(ct.tf([sw.noise], [1.0]), 3, "n", "nn", "Wn"),
        ct.summing_junction(inputs=["sd", "nn"], output="s", dimension=3, name="meas_s"),
    ]


def safety_augmented_literal(g: ct.StateSpace, w_unc: ct.TransferFunction, w: TrackingWeights,
                             sw: SafetyWeights, bar: BarrierLinearization,
                             cbf_rate: float) -> GeneralizedPlant:
    """The paper's SAGP taken at its word (eqs. 9, 18, 25; Algorithm 1).

    psi = L_g h u + alpha h = g^T (I + w_s delta_s) u + alpha g^T q + psi_0,
    xi' = -lambda xi + psi, z = [W_p e; W_s xi; W_u u], y = e (the paper measures nothing
    else). psi_0 (the reference's own h-dynamics at the linearization point) is exogenous.
    Delta = diag(Delta_p [3x3], delta_s on the safety state's input, Delta_perf).
    """
    gv = bar.gradient.reshape(1, 3)
    blocks = tracking_blocks(g, w_unc, w) + [
        gain_ss(gv, vec("u"), ["gu"], "Lgh"),
        gain_ss(cbf_rate * gv, vec("q"), ["ah"], "alpha_h"),
        gain_ss(sw.gradient_error * gv, vec("u"), ["zs1"], "Lgh_err"),
        ct.ss(ct.tf([sw.demand, 0.0], [1.0, sw.demand_corner]), inputs=["psi0"],
              outputs=["psi0w"], name="Wpsi0"),
        ct.summing_junction(inputs=["gu", "ah", "psi0w", "ws1"], output="psi", name="psi"),
        ct.ss([[-sw.leak]], [[1.0]], [[sw.gain]], [[0.0]], inputs=["psi"], outputs=["zs"],
              name="xi"),
    ]
    p = ct.interconnect(blocks, inplist=["wd", "ws1", "r", "d", "psi0", "u"],
                        outlist=["zd", "zs1", "zp", "zs", "zu", "e"])
    return GeneralizedPlant(
        p, blk=[[3, 3], [1, 0], [7, 7]], nmeas=3, ncon=3,
        inputs=vec("wd") + ["ws1"] + vec("r") + vec("d") + ["psi0"] + vec("u"),
        outputs=vec("zd") + ["zs1"] + vec("zp") + ["zs"] + vec("zu") + vec("e"),
    )
