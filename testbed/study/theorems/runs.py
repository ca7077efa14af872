"""The short noise-free runs the theorem checks read: the window command, the disturbance.

- :func:`chattering_runs`: each controller once on the scenario's noise-free variant
  (:func:`testbed.study.compare.smoothness.noise_free`), its command u over the obstacle window
  (:func:`testbed.runner.metrics.obstacle_window`) measured by
  :func:`~testbed.study.theorems.chattering.chattering`; each safety-aware controller at its
  given knob value, else its default.
- :func:`disturbance_response`: one controller twice on the *quiet* scenario (nominal masses,
  no sensor noise, no belief error), with and without the disturbance; the difference of the
  two runs from the disturbance's start on is its response, the number Corollary 1's bound
  (:mod:`~testbed.study.theorems.tracking_bound`) is about.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from testbed.scenarios import Scenario, Uncertainty
from testbed.scenarios.sections import SensorNoise
from testbed.study.theorems.chattering import ChatterMeasure, chattering


def window_chattering(result: Any, scenario: Scenario) -> ChatterMeasure | None:
    """The chattering of one run's command over the obstacle window (None without a window)."""
    from testbed.runner.metrics import obstacle_window

    log, ob = result.log, scenario.obstacle
    window = obstacle_window(log.t, log.p_ref, np.asarray(scenario.obstacle_centre),
                             ob.radius + ob.safety_distance)
    if window is None:
        return None
    return chattering(log.u[window], result.command_level)


def chattering_runs(scenario: Scenario, names: Sequence[str],
                    margins: Mapping[str, float | None] | None = None,
                    seed: int = 0) -> dict[str, Any]:
    """Noise-free obstacle-window chattering of each controller (plain data).

    Returns
    -------
    dict
        ``{"scenario", "seed", "rows": {name: {"margin_m", "level", "min_h_m",
        "tv_u_window", "measure": ChatterMeasure as data, or None}}}``.

    """
    from testbed.study.compare.smoothness import noise_free, noise_free_runs

    quiet = noise_free(scenario)
    rows = {}
    for name, margin, result in noise_free_runs(quiet, names, margins, seed):
        measure = window_chattering(result, quiet)
        rows[name] = {"margin_m": margin, "level": result.command_level,
                      "min_h_m": result.metrics["min_h_m"],
                      "tv_u_window": result.metrics.get("tv_u_window"),
                      "measure": None if measure is None else measure.as_dict()}
    return {"scenario": quiet.name, "seed": seed, "rows": rows}


def quiet(scenario: Scenario) -> Scenario:
    """``scenario`` at nominal masses, without sensor noise or obstacle belief error."""
    ob = dataclasses.replace(scenario.obstacle, belief_error_std_m=0.0, belief_offset_m=(0.0, 0.0))
    return dataclasses.replace(scenario, name=f"{scenario.name}/quiet", noise=SensorNoise(),
                               uncertainty=Uncertainty(mode="none"), obstacle=ob)


def disturbance_response(scenario: Scenario, name: str) -> dict[str, Any]:
    """Largest joint [rad] and end-effector [m] response to the disturbance alone.

    Two runs of ``name`` on :func:`quiet` ``scenario``, with and without the disturbance; over
    the steps from the disturbance's start: max_k |q_with - q_without| per joint, and
    max_k ||p_e,with - p_e,without||. Also the run's own max error there.
    """
    from controllers.registry import make_controller
    from testbed.runner import simulate

    on = quiet(scenario)
    off = dataclasses.replace(on, disturbance=dataclasses.replace(on.disturbance, enabled=False))
    a, b = simulate(on, make_controller(name), 0).log, simulate(off, make_controller(name), 0).log
    n = min(len(a.t), len(b.t))
    after = a.t[:n] >= on.disturbance.start_s
    dq = np.abs(a.q[:n] - b.q[:n])[after]
    dp = np.linalg.norm(a.p_e[:n] - b.p_e[:n], axis=1)[after]
    err = np.linalg.norm(a.p_e[:n] - a.p_ref[:n], axis=1)[after]
    return {"controller": name, "scenario": on.name, "start_s": on.disturbance.start_s,
            "joint_rad": dq.max(axis=0).tolist(), "end_effector_m": float(dp.max()),
            "max_error_m": float(err.max())}
