"""What a run leaves behind: its per-step log and its result.

The metrics and :func:`testbed.runner.metrics.finish_run`, which builds both, are beside them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from testbed.arm.types import Array
from testbed.scenarios import Realization, Scenario


@dataclass
class RunLog:
    """Per-control-step log, all arrays of length N (the steps actually run).

    Attributes
    ----------
    t : [s]; q, qdot : true joint state [rad], [rad/s]; q_d : reference [rad];
    q_measured : joint angles the controller saw, with sensor noise [rad];
    u : controller command [rad/s or N m]; tau : actuator torque applied [N m];
    p_e, p_ref : end-effector and reference positions [m]; h : barrier at the true obstacle [m];
    clearance : distance to the obstacle surface [m]; cpu_s : wall time of each controller call [s].

    Diagnostics, what the controller reported of each step (``controllers.base``; None for a
    controller that reports no such channel):
    safety_active : bool, its safety mechanism acted (a filter's constraint bound, a safety
    signal was non-zero, an MPC plan rested on its obstacle rows);
    mpc_qp : bool, the step solved a QP (False: MPC's exact unconstrained shortcut);
    safety_kind : what ``safety_active`` marks for this controller ("" without it).

    """

    t: Array
    q: Array
    qdot: Array
    q_d: Array
    q_measured: Array
    u: Array
    tau: Array
    p_e: Array
    p_ref: Array
    h: Array
    clearance: Array
    cpu_s: Array
    safety_active: Array | None = None
    mpc_qp: Array | None = None
    safety_kind: str = ""


@dataclass
class RunResult:
    """Outcome of one closed-loop run."""

    scenario: Scenario
    controller: str
    command_level: str
    seed: int
    log: RunLog
    metrics: dict[str, Any]
    diverged: bool = False
    failure: str | None = None
    realization: Realization | None = field(default=None, repr=False)
