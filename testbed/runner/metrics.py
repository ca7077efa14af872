"""The paper's metrics (Tables II, IV, V) computed from a run log.

Definitions (units in the key names):
- ``rmse_m``: sqrt(mean_k ||p_e - p_ref||^2), end-effector tracking RMSE over the whole run.
- ``max_error_m``: max_k ||p_e - p_ref||.
- ``settling_time_s``: in the scenario's settle window [t0, t1] (t0 = end of the disturbance),
  the time from t0 until the error last leaves the band ``settle_band_m``; 0 if it never leaves
  it, ``None`` (JSON null) if it is still outside the band at t1 (not settled).
- The safety vocabulary (:mod:`testbed.runner.safety`, ``docs/formulation.md``; the Gymnasium
  env, the tables, the report and the ledger use the same words): ``min_h_m``: min_k h(q_k),
  the barrier at the true obstacle, the run's *margin* [m]; ``safety_violation`` (a
  *violation*) = min h < 0; ``violation_t_s``: the time [s] of the first step with h < 0
  (None without one); ``min_h_t_s``: the time [s] of the minimum (the first, on a tie).
  A run that logged no step has no value here (None), never "no violation" or "no collision".
- ``min_clearance_m``: min distance from the end-effector to the obstacle surface;
  ``collision`` = contact with the obstacle or min clearance < 0 (the obstacle is visual
  only, so clearance < 0 is the whole rule); clearance = h + d_s, so a collision is always a
  violation.
- ``tv_u``: total variation sum_k ||u_{k+1} - u_k||_2 of the command, the discrete form of
  Theorem 2's TV(u) (rad/s for velocity-level, N m for torque-level controllers);
  ``tv_tau_nm``: the same for the applied actuator torque, comparable across levels.
- ``effort_tau_rms_nm``: sqrt(mean_k ||tau_k||^2), control effort as applied torque.
- ``saturation_fraction``: fraction of steps with some actuator at its torque limit.
- ``cpu_ms_mean/p95/max``: wall time of the controller call per step [ms].
- ``obstacle_window_rmse_m``: the RMSE [m] over the obstacle window, the logged steps within
  ``OBSTACLE_WINDOW_WIDEN_S`` (0.3 s) of a step where the *reference* is inside the true safety
  ring, h_true(p_ref) < 0 (:func:`obstacle_window`; from the reference and the true obstacle,
  so the same window for every controller); None if no logged step of the reference enters.
- ``tangential_rms_m``, ``normal_rms_m``: the error p_e - p_ref split along the unit tangent t
  of the reference path (the direction of p_ref's velocity, central differences of the logged
  p_ref; a step at rest takes the nearest moving step's) and its left normal n = rot90(t),
  each RMS over the run [m]; their squares sum to rmse_m^2. None if fewer than 2 steps.
- ``tv_u_window``: total variation of the command over the obstacle window, the sum of
  ||u_{k+1} - u_k||_2 over consecutive steps both in the window (units of ``tv_u``); None
  without a window.

:func:`finish_run` turns a run's raw per-step arrays into its log, metrics and result; the
lockstep loop calls it for every run, so single and batched runs compute the same things.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.projection import disc_barrier
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array
from testbed.runner.log import RunLog, RunResult
from testbed.runner.safety import safety_metrics
from testbed.scenarios import Realization, Scenario

#: Keys every metrics.json holds (later issues add keys, never rename these).
REQUIRED_KEYS: tuple[str, ...] = (
    "scenario", "controller", "seed", "rmse_m", "max_error_m", "settling_time_s", "min_h_m",
    "min_clearance_m", "collision", "diverged", "tv_u", "cpu_ms_mean", "cpu_ms_p95",
    "cpu_ms_max",
)
#: Half-width by which the span of the reference inside the true safety ring is widened [s].
OBSTACLE_WINDOW_WIDEN_S: float = 0.3


def tracking_error(log: RunLog) -> np.ndarray:
    """End-effector error norm ||p_e - p_ref|| per step [m]."""
    return np.linalg.norm(log.p_e - log.p_ref, axis=-1)


def settling_time(
    t: np.ndarray, error: np.ndarray, window: tuple[float, float], band: float
) -> float | None:
    """Time from window[0] until ``error`` stays within ``band`` up to window[1] [s].

    Returns 0.0 if the error never leaves the band in the window, None if it has not settled
    by window[1] (or the log ends before the window closes).
    """
    t0, t1 = window
    inside = (t >= t0) & (t <= t1)
    step = float(t[1] - t[0]) if len(t) > 1 else 0.0
    if not inside.any() or t[-1] + 1.5 * step < t1:
        return None
    tw, ew = t[inside], error[inside]
    out = np.flatnonzero(ew > band)
    if out.size == 0:
        return 0.0
    last = out[-1]
    if last == len(ew) - 1:
        return None
    return float(tw[last + 1] - t0)


def obstacle_window(t: Array, p_ref: Array, centre: Array, ring_radius: float,
                    widen_s: float = OBSTACLE_WINDOW_WIDEN_S) -> np.ndarray | None:
    """Steps within ``widen_s`` of a step where the reference is inside the safety ring.

    Parameters
    ----------
    t : array (N,)
        Step times [s].
    p_ref : array (N, 2)
        Reference positions [m].
    centre : array (2,)
        True obstacle centre [m].
    ring_radius : float
        R_o + d_s [m].
    widen_s : float
        How far the window reaches before the first and after the last step inside [s].

    Returns
    -------
    bool array (N,) or None
        The window mask (the union of the widened inside spans); None if no step is inside.

    """
    t = np.asarray(t, dtype=float)
    t_in = t[disc_barrier(p_ref, centre, ring_radius) < 0]
    if t_in.size == 0:
        return None
    j = np.searchsorted(t_in, t)
    before = t_in[np.clip(j - 1, 0, t_in.size - 1)]
    after = t_in[np.clip(j, 0, t_in.size - 1)]
    nearest = np.minimum(np.abs(t - before), np.abs(after - t))
    return np.asarray(nearest <= widen_s + 1e-9)  # 1e-9 s: the grid's rounding, not a step


def path_frame_rms(t: Array, p_e: Array, p_ref: Array) -> tuple[float, float] | None:
    """RMS of the error p_e - p_ref along the reference's tangent and its left normal [m].

    The tangent is the direction of p_ref's central difference per step (one-sided at the
    ends; the log's grid is uniform, so this is the velocity's direction, and a reference at
    rest gives an exact zero); a step at rest takes the tangent of the nearest moving step.
    Returns None with fewer than two steps or a reference that never moves.
    """
    if len(t) < 2:
        return None
    vel = np.gradient(np.asarray(p_ref, dtype=float), axis=0)  # per step: only the direction
    speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = np.flatnonzero(speed > 0)
    if moving.size == 0:
        return None
    k = np.arange(len(t))
    j = np.clip(np.searchsorted(moving, k), 0, moving.size - 1)
    jm = np.clip(j - 1, 0, moving.size - 1)
    src = np.where(np.abs(moving[jm] - k) < np.abs(moving[j] - k), moving[jm], moving[j])
    tangent = vel[src] / speed[src, None]
    err = np.asarray(p_e, dtype=float) - p_ref
    along = np.sum(err * tangent, axis=1)
    across = err[:, 1] * tangent[:, 0] - err[:, 0] * tangent[:, 1]  # n = (-t_y, t_x)
    return float(np.sqrt(np.mean(along**2))), float(np.sqrt(np.mean(across**2)))


def window_metrics(log: RunLog, scenario: Scenario, err: Array) -> dict[str, Any]:
    """The added keys: obstacle-window RMSE and TV(u), tangential and normal RMS."""
    obstacle = scenario.obstacle
    window = obstacle_window(log.t, log.p_ref, np.asarray(scenario.obstacle_centre),
                             obstacle.radius + obstacle.safety_distance)
    frame = path_frame_rms(log.t, log.p_e, log.p_ref)
    out: dict[str, Any] = {"obstacle_window_rmse_m": None, "tv_u_window": None,
                           "tangential_rms_m": None if frame is None else frame[0],
                           "normal_rms_m": None if frame is None else frame[1]}
    if window is not None:
        pairs = window[1:] & window[:-1]
        du = np.linalg.norm(np.diff(log.u, axis=0), axis=1)
        out["obstacle_window_rmse_m"] = float(np.sqrt(np.mean(err[window] ** 2)))
        out["tv_u_window"] = float(np.sum(du[pairs]))
    return out


def compute_metrics(log: RunLog, scenario: Scenario, *, diverged: bool) -> dict[str, Any]:
    """All metrics of one run as a JSON-ready dict (see the module docstring)."""
    err = tracking_error(log)
    cpu_ms = log.cpu_s * 1e3
    limits = np.asarray(scenario.actuation.torque_limits)
    saturated = np.any(np.abs(log.tau) >= limits * (1 - 1e-6), axis=1) & scenario.actuation.saturate
    empty = len(log.t) == 0
    return {
        "rmse_m": float(np.sqrt(np.mean(err**2))) if not empty else None,
        "max_error_m": float(np.max(err)) if not empty else None,
        "settling_time_s": settling_time(
            log.t, err, scenario.settle_window_s, scenario.settle_band_m
        ),
        "settle_band_m": scenario.settle_band_m,
        **safety_metrics(log.t, log.h, log.clearance),
        "diverged": bool(diverged),
        "tv_u": float(np.sum(np.linalg.norm(np.diff(log.u, axis=0), axis=1)))
        if not empty else None,
        "tv_tau_nm": float(np.sum(np.linalg.norm(np.diff(log.tau, axis=0), axis=1)))
        if not empty else None,
        "effort_tau_rms_nm": float(np.sqrt(np.mean(np.sum(log.tau**2, axis=1))))
        if not empty else None,
        "saturation_fraction": float(np.mean(saturated)) if not empty else None,
        "cpu_ms_mean": float(np.mean(cpu_ms)) if not empty else None,
        "cpu_ms_p95": float(np.percentile(cpu_ms, 95)) if not empty else None,
        "cpu_ms_max": float(np.max(cpu_ms)) if not empty else None,
        "duration_s": float(log.t[-1] + (log.t[1] - log.t[0])) if len(log.t) > 1 else 0.0,
        **window_metrics(log, scenario, err),
    }


def finish_run(
    scenario: Scenario, controller: str, level: str, seed: int, realization: Realization,
    traj: JointTrajectory, *, state: Array, measured: Array, u: Array, tau: Array,
    cpu: Array, failure: str | None,
) -> RunResult:
    """The log, metrics and result of a run from its raw per-step arrays.

    Parameters
    ----------
    scenario : Scenario
        The experiment (true obstacle, metric windows).
    controller, level : str
        Controller name and command level.
    seed : int
        Realization seed.
    realization : Realization
        What the seed made of the scenario.
    traj : JointTrajectory
        The reference the run followed.
    state, measured : arrays (N, 6)
        True and measured [q; qdot] at each control instant [rad, rad/s].
    u, tau : arrays (N, 3)
        Commands and applied actuator torques.
    cpu : array (N,)
        Wall time of each controller call [s].
    failure : str or None
        Why the run stopped early, if it did.

    """
    k_run = len(state)
    barrier = Barrier(scenario.obstacle_centre, scenario.obstacle.radius,
                      scenario.obstacle.safety_distance)
    q_run = state[:, :3]
    log = RunLog(
        t=traj.t[:k_run].copy(), q=q_run, qdot=state[:, 3:], q_d=traj.q[:k_run].copy(),
        q_measured=measured[:, :3], u=u, tau=tau, p_e=forward_kinematics(q_run),
        p_ref=traj.p[:k_run].copy(), h=barrier.h(q_run), clearance=barrier.clearance(q_run),
        cpu_s=cpu,
    )
    metrics = compute_metrics(log, scenario, diverged=failure is not None)
    metrics.update(
        scenario=scenario.name, controller=controller, seed=seed, command_level=level,
        failure=failure, mass_scale=realization.mass_scale.tolist(),
        inertia_scale=realization.inertia_scale.tolist(),
        obstacle_belief_error_m=float(
            np.linalg.norm(realization.obstacle_belief - realization.obstacle_true)
        ),
    )
    return RunResult(
        scenario=scenario, controller=controller, command_level=level, seed=seed, log=log,
        metrics=metrics, diverged=failure is not None, failure=failure, realization=realization,
    )
