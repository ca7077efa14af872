"""Command smoothness where it means something: noise-free runs, over the obstacle window.

The total variation of the command over a whole noisy run mostly measures how much sensor noise
a controller passes to its command (``tv_u`` of a run on `paper`). The smoothness claims of the
paper (Fig. 9: the CBF-QP filter adds steep corrections; DSA-mu's commands are smoother) are
about the safety mechanism, so they are judged here on the scenario's *noise-free variant*
(sensor noise zero, every other draw of the seed unchanged) and over the obstacle window only
(:func:`testbed.runner.metrics.obstacle_window`: the arc of the reference inside the ring,
+- 0.3 s): TV(u) = sum ||u_{k+1} - u_k|| over consecutive steps in the window [rad/s], and the
largest single step there [rad/s]. Each safety-aware controller runs at its matched knob value
(the smallest with P(violation) <= p* in the matched study) when one is given, else at its
default.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from testbed.scenarios import Scenario
from testbed.scenarios.sections import SensorNoise


def noise_free(scenario: Scenario) -> Scenario:
    """``scenario`` with its sensor noise set to zero (every other setting unchanged)."""
    return dataclasses.replace(scenario, name=f"{scenario.name}/noise-free", noise=SensorNoise())


def window_commands(result: Any, scenario: Scenario) -> dict[str, float | None]:
    """TV(u) and the largest command step [rad/s] over the obstacle window of one run."""
    from testbed.runner.metrics import obstacle_window

    log = result.log
    obstacle = scenario.obstacle
    window = obstacle_window(log.t, log.p_ref, np.asarray(scenario.obstacle_centre),
                             obstacle.radius + obstacle.safety_distance)
    if window is None:
        return {"tv_u_window": None, "du_max_window": None}
    pairs = window[1:] & window[:-1]
    du = np.linalg.norm(np.diff(log.u, axis=0), axis=1)[pairs]
    return {"tv_u_window": float(du.sum()),
            "du_max_window": float(du.max()) if du.size else 0.0}


def smoothness(scenario: Scenario, names: Sequence[str],
               margins: Mapping[str, float | None] | None = None,
               seed: int = 0) -> dict[str, Any]:
    """Noise-free, obstacle-window command measures of each controller.

    Parameters
    ----------
    scenario : Scenario
        The experiment (its noise-free variant is run).
    names : sequence of str
        Registered controller names.
    margins : mapping, optional
        Knob value [m] per controller (its matched value); absent or None: the default.
    seed : int
        The realization seed (plant, belief; the noise stream is unused).

    Returns
    -------
    dict
        ``{"scenario", "seed", "rows": {name: {"margin_m", "tv_u_window", "du_max_window",
        "min_h_m", "rmse_m"}}}``.

    """
    quiet = noise_free(scenario)
    rows = {}
    for name, margin, result in noise_free_runs(quiet, names, margins, seed):
        rows[name] = {"margin_m": margin, **window_commands(result, quiet),
                      "min_h_m": result.metrics["min_h_m"], "rmse_m": result.metrics["rmse_m"]}
    return {"scenario": quiet.name, "seed": seed, "rows": rows}


def noise_free_runs(quiet: Scenario, names: Sequence[str],
                    margins: Mapping[str, float | None] | None, seed: int
                    ) -> Iterator[tuple[str, float | None, Any]]:
    """Each controller once on ``quiet`` (a :func:`noise_free` scenario): name, knob, result.

    A controller with a knob value in ``margins`` [m] runs at it, else at its default.
    """
    from controllers.knobs import with_margin
    from controllers.registry import make_controller
    from testbed.runner import simulate

    for name in names:
        margin = (margins or {}).get(name)
        controller = make_controller(name)
        if margin is not None:
            controller = with_margin(controller, margin)
        yield name, margin, simulate(quiet, controller, seed)


def matched_margins(matched: Mapping[str, Any] | None) -> dict[str, float]:
    """Each controller's matched knob value in the matched study's data (if any)."""
    if matched is None:
        return {}
    return {row["controller"]: row["margin_m"] for row in matched["rows"]
            if row["controller"] != "ideal" and row.get("margin_m") is not None}
