"""What ``dsa_mu_task``'s certificate rests on, measured on its controller.

The safety loop (the safety signal s = phi J^+ n through the controller and the arm back into
the barrier) is judged with the tracking loop closed on the identified plant G:

    M(jw) = (I + G K_e)^-1 G K_s            joint motion per unit safety signal
    a(q, w) = g(q)^T M n_q(q)               the scalar loop gain at configuration q
    alpha = a_0 / (1 + a_0), a_0 = a(q_0, 0)  DC gain from demanded to achieved barrier change

(at DC M = K_e(0)^-1 K_s(0): alpha is the margin prediction of :mod:`testbed.design.analysis`).
The visited configurations are the reference points with believed h < h_act, pushed out along
n_q by 0, 1/2 and all of their deficiency, for the true centre and the centre moved by the
belief quantile along +-x, +-y. On them:

- the matrix error of the loop seen through the SAGP, e_J(w) = max_q ||J M J^+ L_0^-1 - I||,
  L_0 = J_0 M J_0^+, which Delta_J must cover: |W_J(jw)| >= e_J(w) on the certificate grid;
- the scalar spread of a(q, 0) against a_0 (what Delta_s of ``dsa_mu`` was meant to cover).

h_act: min h ~= alpha h_act - (1 - alpha) depth - alpha eps >= 0 for a belief error eps along
the normal (a believed centre eps farther from the end-effector), so
h_act = eps + (1 - alpha) depth / alpha with eps = quantile x sigma, and alpha the smaller of
its DC value and |a / (1 + a)| at the obstacle-arc frequency pi / arc.
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

from controllers.robust.mu.mussv import mussv
from controllers.robust.statespace.freqresp import freqresp_batch
from controllers.robust.structure.lft import lft_lower
from testbed.arm.kinematics import Barrier, position_jacobian
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.design.plants import BarrierLinearization, GeneralizedPlant
from testbed.design.uncertainty import barrier_direction
from testbed.design.velocity.task import TaskDesignConfig, residualize_slow
from testbed.scenarios import Scenario

#: Frequency standing in for DC (the plant has integrators) [rad/s].
DC_OMEGA = 1e-5
#: Rows of the closed loop N that carry Delta_J's output (after Delta_p 3, Delta_Theta 2).
JACOBIAN_ROWS = slice(5, 7)


def _pinv(jac: Array) -> Array:
    return jac.T @ np.linalg.inv(jac @ jac.T)


def safety_response(k: ct.StateSpace, g: ct.StateSpace, omega: Array) -> np.ndarray:
    """M(jw) = (I + G K_e)^-1 G K_s on ``omega`` [rad/s]: (F, 3, 3)."""
    omega = np.asarray(omega, dtype=float)
    kw, gw = freqresp_batch(k, omega), freqresp_batch(g, omega)
    return np.linalg.solve(np.eye(3)[None] + gw @ kw[:, :, :3], gw @ kw[:, :, 3:])


def visited_points(scenario: Scenario, activation_m: float, belief_m: float,
                   stride: int = 10) -> list[tuple[Array, Barrier]]:
    """Configurations the safety loop acts at, each with its believed barrier."""
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    c0 = np.asarray(scenario.obstacle_centre, dtype=float)
    shifts = [np.zeros(2)] + [belief_m * np.array(d) for d in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    out = []
    for shift in shifts:
        bar = Barrier(tuple(c0 + shift), scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
        h = bar.h(traj.q)
        for q in traj.q[h < activation_m][::stride]:
            deficiency = activation_m - float(bar.h(q))
            n_q = barrier_direction(bar, q)
            out += [(q + frac * deficiency * n_q, bar) for frac in (0.0, 0.5, 1.0)]
    return out


def loop_errors(resp: np.ndarray, bar: BarrierLinearization, nominal: Barrier,
                points: list[tuple[Array, Barrier]]) -> dict[str, Any]:
    """e_J(w) on the grid of ``resp`` (first entry DC), and the DC range of a(q, 0) against a_0."""
    j0 = position_jacobian(bar.q)
    l0_inv = np.linalg.inv(j0 @ resp @ _pinv(j0))
    err = np.zeros(resp.shape[0])
    dc = []
    for q, barrier in points:
        jac = position_jacobian(q)
        ratio = jac @ resp @ _pinv(jac) @ l0_inv - np.eye(2)[None]
        err = np.maximum(err, np.linalg.norm(ratio, ord=2, axis=(1, 2)))
        dc.append(float(np.real(barrier.gradient(q) @ resp[0] @ barrier_direction(barrier, q))))
    a0 = float(np.real(nominal.gradient(bar.q) @ resp[0] @ barrier_direction(nominal, bar.q)))
    return {"jacobian_error": err, "dc_gain_nominal": a0,
            "dc_gain_range": [float(min(dc)), float(max(dc))], "points": len(points)}


def safety_dc_gain(resp_dc: np.ndarray, bar: BarrierLinearization) -> tuple[float, Array]:
    """Alpha at DC and the steady joint displacement per unit demand, (I + M n_q g^T)^-1 M n_q."""
    m, g_v, n_q = np.real(resp_dc), bar.gradient, bar.direction
    a = float(g_v @ m @ n_q)
    disp = np.linalg.solve(np.eye(3) + np.outer(m @ n_q, g_v), m @ n_q)
    return a / (1.0 + a), np.asarray(disp, dtype=float)


def activation_margin(alpha: float, depth_m: float, belief_m: float) -> float:
    """h_act = belief + (1 - alpha) depth / alpha: predicted min h >= 0 at that belief error."""
    return float(belief_m + (1.0 - alpha) * depth_m / alpha)


def largest_cover_scale(resp_n: np.ndarray, blk: list[list[int]], hi: float = 8.0,
                        steps: int = 12) -> float:
    """Largest c with mu < 1 when W_J is scaled by c (bisection on the Delta_J output rows)."""
    def mu(c: float) -> float:
        scaled = resp_n.copy()
        scaled[:, JACOBIAN_ROWS, :] *= c
        return float(mussv(scaled, blk, lower=False).peak)

    lo = 0.0
    if mu(hi) < 1.0:
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mu(mid) < 1.0 else (lo, mid)
    return lo


def obstacle_arc_s(scenario: Scenario) -> float:
    """How long the reference is inside the true safety ring, h < 0 [s]."""
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    barrier = Barrier(scenario.obstacle_centre, scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
    return float(np.sum(barrier.h(traj.q) < 0) * CONTROL_PERIOD_S)


def assess(k: ct.StateSpace, g: ct.StateSpace, scenario: Scenario, bar: BarrierLinearization,
           cover: ct.TransferFunction, omega: Array, belief_quantile: float) -> dict[str, Any]:
    """Measure alpha, h_act, the steady response direction and the loop errors against W_J.

    alpha enters the rule as min(alpha at DC, |alpha| at the arc frequency pi / arc): with the
    DC value alone the rule gave h_act = 2.00 cm, which a 3.16-sigma draw of `paper` violated
    by 0.3 mm (the arc is a transient, where the loop gives less than at DC).
    """
    w_arc = np.pi / obstacle_arc_s(scenario)
    grid = np.concatenate([[DC_OMEGA], np.asarray(omega, dtype=float)])
    resp = safety_response(k, g, grid)
    alpha, disp = safety_dc_gain(resp[0], bar)
    a_arc = bar.gradient @ safety_response(k, g, np.array([w_arc]))[0] @ bar.direction
    alpha_arc = float(abs(a_arc / (1.0 + a_arc)))
    sigma = scenario.obstacle.belief_error_std_m
    belief = belief_quantile * sigma
    depth = scenario.obstacle.intrusion_m
    h_act = activation_margin(min(alpha, alpha_arc), depth, belief)
    nominal = Barrier(scenario.obstacle_centre, scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
    errors = loop_errors(resp, bar, nominal, visited_points(scenario, h_act, belief))
    w_j = np.abs(freqresp_batch(ct.ss(cover), grid)[:, 0, 0])
    need = errors.pop("jacobian_error")
    n_q = bar.direction
    return {
        "alpha_dc": alpha, "alpha_arc": alpha_arc, "activation_m": h_act,
        "activation": {"belief_std_m": sigma, "belief_quantile": belief_quantile,
                       "belief_m": belief, "depth_m": depth, "arc_omega_rad_s": float(w_arc),
                       "rule": "h_act = belief + (1 - alpha) depth / alpha, "
                               "alpha = min(alpha_dc, alpha_arc)"},
        "steady_displacement_per_m": disp.tolist(),
        "steady_cosine_to_pinv_normal": float(disp @ n_q / np.linalg.norm(disp)
                                              / np.linalg.norm(n_q)),
        "jacobian_cover": {"num": ct.tf(cover).num[0][0].tolist(),
                           "den": ct.tf(cover).den[0][0].tolist(),
                           "omega": grid.tolist(), "weight": w_j.tolist(),
                           "measured": need.tolist(),
                           "measured_over_weight": float(np.max(need / w_j))},
        "loop_gain": errors,
    }


def finish_task(k: ct.StateSpace, gp: GeneralizedPlant, g: ct.StateSpace, scenario: Scenario,
                bar: BarrierLinearization, cfg: TaskDesignConfig
                ) -> tuple[ct.StateSpace, Array, dict[str, Any]]:
    """Residualize the slow modes, certify on the check grid, measure; returns K, grid, record.

    ``certified`` is true only when mu < 1 on the check grid *and* W_J covers the measured
    loop error e_J at every grid frequency; ``largest_cover_scale`` is the largest c for which
    mu < 1 holds with c W_J, to set beside ``jacobian_cover.measured_over_weight``.
    """
    k_red, removed = residualize_slow(k, cfg.slow_pole_bound)
    omega = cfg.check_omega()
    closed = lft_lower(gp.P, k_red)
    assert isinstance(closed, ct.StateSpace)
    resp_n = freqresp_batch(closed, omega)
    bounds = mussv(resp_n, gp.blk, lower=True)
    n_w = sum(r[0] for r in gp.blk[:-1])
    robust = mussv(resp_n[:, :n_w, :n_w], gp.blk[:-1], lower=False)
    record = assess(k_red, g, scenario, bar, cfg.cover_weight(), omega, cfg.belief_quantile)
    poles = np.linalg.eigvals(k_red.A)
    covered = record["jacobian_cover"]["measured_over_weight"] <= 1.0
    record.update(
        mu_peak=float(bounds.peak), mu_lower_peak=float(np.max(bounds.lower)),
        rs_mu_peak=float(robust.peak),
        largest_cover_scale=largest_cover_scale(resp_n, gp.blk),
        certified=bool(bounds.peak < 1.0 and covered),
        slow_modes_residualized=removed, slow_pole_bound_rad_s=cfg.slow_pole_bound,
        slowest_pole_rad_s=float(np.min(np.abs(poles))),
        closed_loop_stable=bool(np.all(np.linalg.eigvals(closed.A).real < 0)),
    )
    return k_red, omega, record
