"""The paper's metrics (Tables II, IV, V) computed from a run log.

Definitions (units in the key names):
- ``rmse_m``: sqrt(mean_k ||p_e - p_ref||^2), end-effector tracking RMSE over the whole run.
- ``max_error_m``: max_k ||p_e - p_ref||.
- ``settling_time_s``: in the scenario's settle window [t0, t1] (t0 = end of the disturbance),
  the time from t0 until the error last leaves the band ``settle_band_m``; 0 if it never leaves
  it, ``None`` (JSON null) if it is still outside the band at t1 (not settled).
- ``min_h_m``: min_k h(q_k), barrier at the true obstacle; ``safety_violation`` = min h < 0.
- ``min_clearance_m``: min distance from the end-effector to the obstacle surface;
  ``collision`` = min clearance < 0 (the end-effector enters the obstacle).
- ``tv_u``: total variation sum_k ||u_{k+1} - u_k||_2 of the command, the discrete form of
  Theorem 2's TV(u) (rad/s for velocity-level, N m for torque-level controllers);
  ``tv_tau_nm``: the same for the applied actuator torque, comparable across levels.
- ``effort_tau_rms_nm``: sqrt(mean_k ||tau_k||^2), control effort as applied torque.
- ``saturation_fraction``: fraction of steps with some actuator at its torque limit.
- ``cpu_ms_mean/p95/max``: wall time of the controller call per step [ms].

:func:`finish_run` turns a run's raw per-step arrays into its log, metrics and result; the
lockstep loop calls it for every run, so single and batched runs compute the same things.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed.arm.kinematics import Barrier, forward_kinematics
from testbed.arm.reference import JointTrajectory
from testbed.arm.types import Array
from testbed.runner.log import RunLog, RunResult
from testbed.scenarios import Realization, Scenario

#: Keys every metrics.json holds (later issues add keys, never rename these).
REQUIRED_KEYS: tuple[str, ...] = (
    "scenario", "controller", "seed", "rmse_m", "max_error_m", "settling_time_s", "min_h_m",
    "min_clearance_m", "collision", "diverged", "tv_u", "cpu_ms_mean", "cpu_ms_p95",
    "cpu_ms_max",
)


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
        "min_h_m": float(np.min(log.h)) if not empty else None,
        "min_clearance_m": float(np.min(log.clearance)) if not empty else None,
        "collision": bool(np.min(log.clearance) < 0) if not empty else False,
        "safety_violation": bool(np.min(log.h) < 0) if not empty else False,
        "diverged": bool(diverged),
        "tv_u": float(np.sum(np.linalg.norm(np.diff(log.u, axis=0), axis=1))),
        "tv_tau_nm": float(np.sum(np.linalg.norm(np.diff(log.tau, axis=0), axis=1))),
        "effort_tau_rms_nm": float(np.sqrt(np.mean(np.sum(log.tau**2, axis=1))))
        if not empty else None,
        "saturation_fraction": float(np.mean(saturated)) if not empty else 0.0,
        "cpu_ms_mean": float(np.mean(cpu_ms)) if not empty else None,
        "cpu_ms_p95": float(np.percentile(cpu_ms, 95)) if not empty else None,
        "cpu_ms_max": float(np.max(cpu_ms)) if not empty else None,
        "duration_s": float(log.t[-1] + (log.t[1] - log.t[0])) if len(log.t) > 1 else 0.0,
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
