"""The added run measures (testbed.runner.metrics) on synthetic logs with closed-form answers.

- constant radial offset delta on a constant-speed circle: normal RMS = delta, tangential RMS
  = delta sin(omega dt / 2) sqrt(2 / N) (only the two end steps, whose one-sided differences
  turn the tangent by half a step; the central ones are exact by symmetry);
- pure lag beta along the circle: tangential = r sin(beta), normal = r (1 - cos(beta)) (the
  chord), up to the same end-step effect (relative 1e-4);
- straight line with along-track lag L and cross-track offset c, starting at rest: exactly L
  and c (the at-rest steps take the moving steps' tangent);
- the obstacle window on the nominal reference: the circle (centre C, radius r_c) meets the
  ring (centre O, radius rho = R_o + d_s, D = |O - C|) at angles phi_O +- Delta,
  cos(Delta) = (r_c^2 + D^2 - rho^2) / (2 r_c D); after the ramp the path angle is
  phase + omega (t - t_c), so it is inside for t in t_c +- Delta / omega, and the window is
  that span widened by 0.3 s, to one control step.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from testbed.arm.reference import sample_trajectory
from testbed.runner.log import RunLog
from testbed.runner.metrics import OBSTACLE_WINDOW_WIDEN_S, compute_metrics, obstacle_window
from testbed.scenarios import SCENARIOS, ObstacleSpec

NEW_KEYS = ("obstacle_window_rmse_m", "tangential_rms_m", "normal_rms_m", "tv_u_window")
DT = 0.001


def _log(t: np.ndarray, p_ref: np.ndarray, p_e: np.ndarray, u: np.ndarray | None = None) -> RunLog:
    n = len(t)
    zeros3 = np.zeros((n, 3))
    return RunLog(t=t, q=zeros3, qdot=zeros3, q_d=zeros3, q_measured=zeros3,
                  u=zeros3 if u is None else u, tau=zeros3, p_e=p_e, p_ref=p_ref,
                  h=np.ones(n), clearance=np.ones(n), cpu_s=np.zeros(n))


def _circle(n: int, r: float, omega: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * DT
    theta = omega * t
    return t, theta


def test_constant_radial_offset_is_all_normal() -> None:
    n, r, omega, delta = 7001, 0.15, 2 * np.pi / 6, 0.004
    t, th = _circle(n, r, omega)
    radial = np.stack([np.cos(th), np.sin(th)], axis=1)
    centre = np.array([0.85, 0.0])
    m = compute_metrics(_log(t, centre + r * radial, centre + (r + delta) * radial),
                        SCENARIOS.get("nominal"), diverged=False)
    assert m["normal_rms_m"] == pytest.approx(delta, rel=1e-9)
    edge = delta * np.sin(omega * DT / 2) * np.sqrt(2 / n)
    assert m["tangential_rms_m"] == pytest.approx(edge, rel=1e-3)
    assert m["tangential_rms_m"] < 1e-5 * delta


def test_pure_lag_along_the_circle_is_the_chord() -> None:
    n, r, omega, beta = 7001, 0.15, 2 * np.pi / 6, 0.05
    t, th = _circle(n, r, omega)
    centre = np.array([0.85, 0.0])
    p_ref = centre + r * np.stack([np.cos(th), np.sin(th)], axis=1)
    p_e = centre + r * np.stack([np.cos(th - beta), np.sin(th - beta)], axis=1)
    m = compute_metrics(_log(t, p_ref, p_e), SCENARIOS.get("nominal"), diverged=False)
    assert m["tangential_rms_m"] == pytest.approx(r * np.sin(beta), rel=1e-4)
    assert m["normal_rms_m"] == pytest.approx(r * (1 - np.cos(beta)), rel=1e-4)
    assert m["tangential_rms_m"] ** 2 + m["normal_rms_m"] ** 2 == pytest.approx(
        m["rmse_m"] ** 2, rel=1e-12)


def test_straight_line_from_rest_splits_exactly() -> None:
    t = np.arange(3001) * DT
    x = 0.2 * np.maximum(t - 0.5, 0.0)  # at rest for 0.5 s, then 0.2 m/s along +x
    p_ref = np.stack([0.6 + x, np.full_like(x, -0.3)], axis=1)
    lag, offset = 0.002, -0.0015
    m = compute_metrics(_log(t, p_ref, p_ref + [-lag, offset]), SCENARIOS.get("nominal"),
                        diverged=False)
    assert m["tangential_rms_m"] == pytest.approx(lag, abs=1e-15)
    assert m["normal_rms_m"] == pytest.approx(abs(offset), abs=1e-15)


def test_window_matches_the_analytic_entry_and_exit_of_the_nominal_circle() -> None:
    scenario = SCENARIOS.get("nominal")
    path, obstacle = scenario.path, scenario.obstacle
    traj = sample_trajectory(path, DT, scenario.duration_s)
    c, o = np.asarray(path.centre), np.asarray(scenario.obstacle_centre)
    rho, rc = obstacle.radius + obstacle.safety_distance, path.radius
    dist = np.linalg.norm(o - c)
    assert dist == pytest.approx(rc + rho - obstacle.intrusion_m, abs=1e-12)
    half = np.arccos((rc**2 + dist**2 - rho**2) / (2 * rc * dist))
    omega = 2 * np.pi / path.period_s
    phi_o = np.arctan2(*(o - c)[::-1])
    t_mid = path.crossing_time_s + (phi_o - path.phase_at_crossing) / omega
    t_in, t_out = t_mid - half / omega, t_mid + half / omega
    assert t_in > path.ramp_s  # the closed form holds after the ramp
    assert (t_in, t_out) == pytest.approx((1.54, 2.46), abs=0.005)  # docs/formulation.md
    window = obstacle_window(traj.t, traj.p, o, rho)
    assert window is not None
    k = np.flatnonzero(window)
    assert np.all(np.diff(k) == 1)  # one span
    assert traj.t[k[0]] == pytest.approx(t_in - OBSTACLE_WINDOW_WIDEN_S, abs=DT)
    assert traj.t[k[-1]] == pytest.approx(t_out + OBSTACLE_WINDOW_WIDEN_S, abs=DT)


def test_window_rmse_and_tv_on_the_nominal_reference() -> None:
    scenario = SCENARIOS.get("nominal")
    traj = sample_trajectory(scenario.path, DT, scenario.duration_s)
    rho = scenario.obstacle.radius + scenario.obstacle.safety_distance
    window = obstacle_window(traj.t, traj.p, np.asarray(scenario.obstacle_centre), rho)
    assert window is not None
    a, slope = 0.003, 0.01
    p_e = traj.p + np.where(window[:, None], [a, 0.0], 0.0)
    u = np.outer(np.arange(len(traj.t)), [slope, 0.0, 0.0])
    m = compute_metrics(_log(traj.t, traj.p, p_e, u), scenario, diverged=False)
    assert m["obstacle_window_rmse_m"] == pytest.approx(a, rel=1e-12)
    assert m["rmse_m"] == pytest.approx(a * np.sqrt(window.mean()), rel=1e-12)
    assert m["tv_u_window"] == pytest.approx(slope * (window.sum() - 1), rel=1e-12)
    assert m["tv_u"] == pytest.approx(slope * (len(traj.t) - 1), rel=1e-12)


def test_no_window_when_the_reference_never_enters_and_none_on_an_empty_log() -> None:
    scenario = SCENARIOS.get("nominal")
    far = dataclasses.replace(scenario, obstacle=ObstacleSpec(position=(2.0, 2.0)))
    traj = sample_trajectory(far.path, DT, far.duration_s)
    m = compute_metrics(_log(traj.t, traj.p, traj.p + 0.001), far, diverged=False)
    assert m["obstacle_window_rmse_m"] is None and m["tv_u_window"] is None
    assert m["tangential_rms_m"] is not None and m["normal_rms_m"] is not None
    empty = _log(np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))
    m = compute_metrics(empty, scenario, diverged=True)
    assert all(m[k] is None for k in NEW_KEYS)
