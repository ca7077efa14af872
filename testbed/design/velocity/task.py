"""``dsa_mu_task``: DSA-mu with the tracking weighted in task space and one SAGP for the arc.

Two changes to ``dsa_mu``'s generalized plant (equations: docs/formulation.md, section
"dsa_mu_task"):

- W_p weights the task-space error T (q_d - q), T = diag(2, 2, 1) J_task(q_0) over (x, y,
  tool angle). The joint-space weight made the cheapest "safe" deviation the one along
  grad h = J^T n, which moves the end-effector along J J^T n, mostly along the ring; with T it
  is J_task^-1 [n; 0], within 5 degrees of J^+ n at q_0.
- The barrier deficiency is a 2-vector in the end-effector plane, d = W_sigma sigma - J_0 q,
  activated by a full complex 2 x 2 block, Theta = I/2 + Delta_Theta/2. The real loop,
  s = J^+ n theta (h_act - h), is Theta = theta n n^T, and ||theta n n^T - I/2|| = 1/2 for every
  theta in [0, 1] and every unit normal n: one linearization point covers every normal the arc
  (and a shifted belief) presents, which the scalar SAGP of ``dsa_mu`` (fixed n_0) cannot. What
  is left, the change of J along the visited configurations, is Delta_J with the weight W_J,
  sized from measurements by :mod:`testbed.design.velocity.certificate`.

``dsa_mu_tv`` is the same plant synthesized against the time-varying certificate: D-K with
constant D on Delta_Theta and Delta_J (``TaskDesignConfig.time_varying_blocks``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from testbed.arm.kinematics import position_jacobian, task_jacobian
from testbed.arm.types import Array
from testbed.design.plants import (
    BarrierLinearization,
    GeneralizedPlant,
    SafetyWeights,
    TrackingWeights,
    diag_ss,
    gain_ss,
    tracking_blocks,
    vec,
)


@dataclass(frozen=True)
class TaskDesignConfig:
    """What ``dsa_mu_task`` is tuned by (stored in its sidecar; rationale in the docs).

    Attributes
    ----------
    tracking : TrackingWeights
        W_p = (s/2 + 10)/(s + 1): its pole at w_b A = 1 rad/s, not 0.1, so that the
        controller has no mode slower than 1 rad/s; W_r = 0.01 as in every design.
    safety : SafetyWeights
        lambda = 2.5 1/s, W_s = 700, a flat demand W_sigma = 0.02 m (``demand_corner`` 0:
        the DC gain of the safety loop is part of the specification).
    task_scale : (3,)
        diag of T over (x, y, tool angle) [1/m, 1/m, 1/rad].
    jacobian_cover : (3,)
        W_J(s) = low (s/zero + 1)/(s/pole + 1) as (low, zero, pole [rad/s]): the measured
        loop error is about 0.08 up to 10 rad/s and grows about like w above 500 rad/s.
    dk_grid : (3,)
        D-K grid: (lowest, highest [rad/s], points). It starts at 2 rad/s because D fits
        over a grid reaching 1e-2 rad/s put poles near 0.1 rad/s into K.
    check_decades : (2,)
        log10 of the certificate grid's ends [rad/s] (200 points; the same span as the
        other designs' grids, past the 3142 rad/s Nyquist frequency).
    slow_pole_bound : float
        Controller modes slower than this [rad/s] are residualized after D-K (DC kept).
    belief_quantile : float
        h_act covers a belief error of this many sigma along the normal.
    max_iter, fit_order : int
        D-K iterations and order of every D fit.
    time_varying_blocks : tuple of int
        BLK rows whose D scaling D-K holds constant over frequency (musyn's
        ``constant_blocks``): () for ``dsa_mu_task`` (LTI D-K), (1, 2) for ``dsa_mu_tv``
        (Delta_Theta and Delta_J vary in time; docs/formulation.md, "What each certificate
        covers").

    """

    tracking: TrackingWeights = field(
        default_factory=lambda: TrackingWeights(low_frequency=0.1, reference=0.01))
    safety: SafetyWeights = field(default_factory=lambda: SafetyWeights(
        leak=2.5, gain=700.0, demand=0.02, demand_corner=0.0))
    task_scale: tuple[float, float, float] = (2.0, 2.0, 1.0)
    jacobian_cover: tuple[float, float, float] = (0.1, 40.0, 8000.0)
    dk_grid: tuple[float, float, int] = (2.0, 2.0e4, 100)
    check_decades: tuple[float, float] = (-3.0, 4.3)
    slow_pole_bound: float = 0.95
    belief_quantile: float = 3.3
    max_iter: int = 4
    fit_order: int = 3
    time_varying_blocks: tuple[int, ...] = ()

    def cover_weight(self) -> ct.TransferFunction:
        """W_J(s)."""
        low, zero, pole = self.jacobian_cover
        return ct.tf([low / zero, low], [1.0 / pole, 1.0])

    def dk_omega(self) -> Array:
        """The D-K frequency grid [rad/s]."""
        lo, hi, n = self.dk_grid
        return np.logspace(np.log10(lo), np.log10(hi), int(n))

    def check_omega(self) -> Array:
        """The certificate's frequency grid [rad/s] (stored with the design)."""
        return np.logspace(*self.check_decades, 200)


def task_map(q0: Array, scale: tuple[float, float, float] = (2.0, 2.0, 1.0)) -> Array:
    """T = diag(scale) J_task(q_0): the joint error mapped to weighted (x, y, tool angle)."""
    return np.diag(scale) @ task_jacobian(np.asarray(q0, dtype=float))


def task_safety_plant(g: ct.StateSpace, w_unc: ct.TransferFunction, w: TrackingWeights,
                      sw: SafetyWeights, bar: BarrierLinearization, task: Array,
                      jacobian_error: ct.TransferFunction) -> GeneralizedPlant:
    """The SAGP of ``dsa_mu_task``: a vector deficiency in the end-effector plane.

    d     = W_sigma sigma - (I + W_J Delta_J) J_0 q    (2-vector: demand - motion)
    d_a   = Theta d,  Theta = I/2 + Delta_Theta/2     (activation and normal direction)
    xi'   = -lambda xi + d_a,  z_s = W_s xi            (dynamic safety state, 2-vector)
    y     = [e; s],  s = J_0^+ d_a + W_n n,  z_p = W_p T e
    Delta = diag(Delta_p [3x3], Delta_Theta [2x2], Delta_J [2x2], Delta_perf [11x8]).
    """
    jac = position_jacobian(bar.q)
    pinv = jac.T @ np.linalg.inv(jac @ jac.T)
    w_sig = (ct.tf([sw.demand, 0.0], [1.0, sw.demand_corner]) if sw.demand_corner > 0
             else ct.tf([sw.demand], [1.0]))  # corner 0: a flat demand, DC included
    blocks = tracking_blocks(g, w_unc, w, task) + [
        gain_ss(jac, vec("q"), vec("jq", 2), "jac"),
        diag_ss(jacobian_error, 2, "jq", "zs2", "jac_err"),
        diag_ss(w_sig, 2, "sig", "sigw", "Wsig"),
        ct.summing_junction(inputs=["sigw", "-jq", "-ws2"], output="phi", dimension=2,
                            name="deficiency"),
        gain_ss(sw.activation_radius * np.eye(2), vec("phi", 2), vec("zs1", 2), "theta_r"),
        gain_ss(sw.activation_nominal * np.eye(2), vec("phi", 2), vec("phin", 2), "theta_0"),
        ct.summing_junction(inputs=["phin", "ws1"], output="phia", dimension=2,
                            name="activation"),
        diag_ss(ct.tf([sw.gain], [1.0, sw.leak]), 2, "phia", "zs", "xi"),
        gain_ss(pinv, vec("phia", 2), vec("sd"), "dir"),
        diag_ss(ct.tf([sw.noise], [1.0]), 3, "n", "nn", "Wn"),
        ct.summing_junction(inputs=["sd", "nn"], output="s", dimension=3, name="meas_s"),
    ]
    p = ct.interconnect(
        blocks, inplist=["wd", "ws1", "ws2", "r", "d", "sig", "n", "u"],
        outlist=["zd", "zs1", "zs2", "zp", "zs", "zu", "e", "s"],
    )
    return GeneralizedPlant(
        p, blk=[[3, 3], [2, 2], [2, 2], [11, 8]], nmeas=6, ncon=3,
        inputs=vec("wd") + vec("ws1", 2) + vec("ws2", 2) + vec("r") + vec("d") + vec("sig", 2)
        + vec("n") + vec("u"),
        outputs=vec("zd") + vec("zs1", 2) + vec("zs2", 2) + vec("zp") + vec("zs", 2) + vec("zu")
        + vec("e") + vec("s"),
    )


def residualize_slow(k: ct.StateSpace, bound: float) -> tuple[ct.StateSpace, int]:
    """K with its modes slower than ``bound`` [rad/s] replaced by their DC gain.

    An ordered real Schur form puts the fast modes first; a Sylvester equation decouples the
    two parts, K = K_fast + K_slow, and K_slow is replaced by K_slow(0) (singular perturbation:
    the DC gain is exact). The D fits leave such modes behind, nearly cancelled (they change K by
    about 2 % at most here); the certificate is recomputed on the result. Returns the reduced
    controller and the number of modes removed.
    """
    t, z, n_fast = scipy.linalg.schur(k.A, output="real",
                                      sort=lambda re, im: abs(complex(re, im)) >= bound)
    n = k.nstates
    if n_fast == n:
        return k, 0
    x = scipy.linalg.solve_sylvester(t[:n_fast, :n_fast], -t[n_fast:, n_fast:],
                                     -t[:n_fast, n_fast:])
    left, right = np.eye(n), np.eye(n)
    left[:n_fast, n_fast:], right[:n_fast, n_fast:] = -x, x
    a = left @ t @ right
    b = left @ z.T @ k.B
    c = k.C @ z @ right
    f, s = slice(0, n_fast), slice(n_fast, n)
    dc_slow = -c[:, s] @ np.linalg.solve(a[s, s], b[s])
    return ct.ss(a[f, f], b[f], c[:, f], k.D + dc_slow), n - n_fast
