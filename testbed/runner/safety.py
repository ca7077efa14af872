"""The safety vocabulary: violation, collision and the margin, the rules every record judges by.

Defined once (``docs/formulation.md``, "Safety vocabulary") and used by the metrics
(:mod:`testbed.runner.metrics`), the Gymnasium env's termination and ``info``
(:mod:`testbed.envs.gymnasium`), the ``run`` table, the report and the ledger:

- **violation**: h < 0 at the *true* obstacle, the end-effector inside the safety ring
  (h = ||p_e - p_o|| - (R_o + d_s)) [m];
- **collision**: contact with the obstacle or clearance < 0, the end-effector inside the
  obstacle (clearance = h + d_s) [m]; the obstacle has no contact geometry
  (``assets/arm3/scene.xml``: visual only), so clearance < 0 is the whole rule, and every
  collision is a violation;
- **margin**: min h over the run [m], how far outside the safety ring the run stayed
  (negative: how deep it went in). A controller's safety *knob* (``--margin``, ``NAME@M``) is
  the margin it aims to keep at its *believed* obstacle, not this measurement.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed.arm.types import Array
from testbed.runner.log import RunLog

#: The words of the vocabulary, as every table and message writes them.
VIOLATION, COLLISION, MARGIN = "violation", "collision", "margin"


def violated(h: Any) -> Any:
    """The violation rule: h < 0 [m] at the true obstacle (elementwise for an array)."""
    return np.asarray(h) < 0


def collided(clearance: Any) -> Any:
    """The collision rule: clearance < 0 [m] (no contact geometry; elementwise for an array)."""
    return np.asarray(clearance) < 0


def safety_metrics(t: Array, h: Array, clearance: Array) -> dict[str, Any]:
    """The safety keys of the vocabulary (module docstring) over steps at times ``t`` [s].

    ``min_h_m``, ``min_h_t_s``, ``violation_t_s``, ``safety_violation``, ``min_clearance_m``,
    ``collision``; every value None when no step was logged.
    """
    if len(t) == 0:
        return dict.fromkeys(("min_h_m", "min_h_t_s", "violation_t_s", "safety_violation",
                              "min_clearance_m", "collision"))
    h, clearance = np.asarray(h, dtype=float), np.asarray(clearance, dtype=float)
    inside = np.flatnonzero(violated(h))
    return {"min_h_m": float(np.min(h)), "min_h_t_s": float(t[int(np.argmin(h))]),
            "violation_t_s": float(t[inside[0]]) if inside.size else None,
            "safety_violation": bool(inside.size),
            "min_clearance_m": float(np.min(clearance)),
            "collision": bool(np.any(collided(clearance)))}


def with_final_state(metrics: dict[str, Any], log: RunLog, t: float, h: float,
                     clearance: float) -> dict[str, Any]:
    """``metrics`` of ``log`` with one more state judged: the state at ``t`` [s] a step ended in.

    The log holds the states at which commands were applied; an episode of the Gymnasium env
    also ends in the state its last action led to. Its safety keys are :func:`safety_metrics`
    of the log's steps and that state, so the env's termination and its metrics are judged by
    one rule.
    """
    return {**metrics, **safety_metrics(np.append(log.t, t), np.append(log.h, h),
                                        np.append(log.clearance, clearance))}
