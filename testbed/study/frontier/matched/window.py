"""How long a run the safety verdict needs: the scenario cut after the obstacle's pass.

A violation (min h < 0 at the true obstacle) can only happen where the reference comes close
to the obstacle. The reference of ``paper`` enters 5 cm of the safety ring at 1.18 s, leaves
it at 2.82 s, and stays at least 7.7 cm away for the rest of the 7 s run; a run cut at 3.1 s
decides min h < 0 exactly when the whole run does, provided the tracking error after the cut
stays below that clearance. :func:`safety_window` finds the cut for any scenario, and the
matched study checks the proviso on its full-length runs: the time of their min h
(``min_h_t_s``) must fall inside the window (:func:`outside_window`).

The cut saves 55 % of the physics of every run of the violation-probability searches; the
tracking numbers (RMSE, window RMSE) always come from full-length runs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.scenarios import Scenario

#: Distance [m] from the safety ring within which the reference counts as "near".
NEAR_M = 0.05
#: Time [s] a run goes on after the reference last leaves the near zone of its first pass.
TAIL_S = 0.3


def reference_clearance(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The control instants [s] and the reference's distance to the safety ring [m]."""
    traj = sample_trajectory(scenario.path, CONTROL_PERIOD_S, scenario.duration_s)
    ring = scenario.obstacle.radius + scenario.obstacle.safety_distance
    centre = np.asarray(scenario.obstacle_centre, dtype=float)
    return traj.t, np.linalg.norm(traj.p - centre, axis=1) - ring


def safety_window(scenario: Scenario, near_m: float = NEAR_M, tail_s: float = TAIL_S) -> float:
    """The end [s] of the window that decides a violation: the scenario's duration, or less.

    The window closes ``tail_s`` after the reference leaves the ``near_m`` zone for the last
    time before it stays out of it to the end of the run. If the reference is near the
    obstacle at the end of the run, or never, the window is the whole run.
    """
    t, clearance = reference_clearance(scenario)
    near = np.flatnonzero(clearance < near_m)
    if near.size == 0 or near[-1] == len(t) - 1:
        return float(scenario.duration_s)
    end = float(t[near[-1]]) + tail_s
    return float(min(scenario.duration_s, round(end / CONTROL_PERIOD_S) * CONTROL_PERIOD_S))


def windowed(scenario: Scenario) -> Scenario:
    """``scenario`` cut at its :func:`safety_window` (its settling window then the whole run)."""
    end = safety_window(scenario)
    if end >= scenario.duration_s:
        return scenario
    return dataclasses.replace(scenario, duration_s=end, settle_window_s=(0.0, end))


def outside_window(scenario: Scenario, min_h_times_s: Sequence[float | None]) -> int:
    """How many full-length runs had their min h after the safety window (should be 0)."""
    end = safety_window(scenario)
    return int(sum(1 for t in min_h_times_s if t is not None and t > end + 1e-9))
