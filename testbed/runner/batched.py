"""N runs of one controller on one scenario, stepped together: :func:`run_batch`.

The N plants live in one ``mujoco.batch.Batch`` and the N controllers are one
:class:`controllers.batched.BatchPolicy`: the controller's own vectorized form when its class
defines one (LTI designs, PD, computed torque), else N copies stepped in a loop. The loop is
:mod:`testbed.runner.loop`, the same as :func:`testbed.runner.simulate`'s, so a batched run
equals the single run of its seed step for step, except where a batched matrix product sums in
another order than the single one (LTI, CTC: within 1e-12). ``cpu_ms_*`` of a vectorized
policy are its time per step divided by the number of runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from controllers.base import Controller
from controllers.batched import LoopedPolicy, batched_policy, has_batched
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import JointTrajectory, sample_trajectory
from testbed.runner.log import RunResult
from testbed.runner.loop import lockstep
from testbed.scenarios import Scenario

__all__ = ["batch_metrics", "has_batched", "run_batch"]


def run_batch(
    scenario: Scenario,
    controller: Controller | Callable[[], Controller],
    seeds: Sequence[int],
    *,
    reference: JointTrajectory | None = None,
    nthread: int = 0,
    vectorize: bool = True,
    keep_logs: bool = True,
) -> list[RunResult]:
    """Run ``controller`` on ``scenario`` for every seed in lockstep; one result per seed.

    Parameters
    ----------
    scenario : Scenario
        The experiment (shared by all runs; seeds vary the realization).
    controller : Controller or callable
        The controller (a template: never stepped itself) or a maker of fresh ones.
    seeds : sequence of int
        Realization seeds, one run each.
    reference : JointTrajectory, optional
        Precomputed reference on the 1 kHz grid.
    nthread : int
        Physics threads (0: every CPU).
    vectorize : bool
        Use the vectorized policy when one exists (else N copies in a loop).
    keep_logs : bool
        Keep each run's per-step log (else only the metrics: less memory).

    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        return []
    traj = reference if reference is not None else sample_trajectory(
        scenario.path, CONTROL_PERIOD_S, scenario.duration_s
    )
    if isinstance(controller, Controller):
        policy = batched_policy(controller, len(seeds), nthread=nthread, vectorize=vectorize)
    else:
        policy = LoopedPolicy([controller() for _ in seeds])
    realizations = [scenario.realize(s) for s in seeds]
    return lockstep(scenario, policy, realizations, traj, nthread=nthread, keep_logs=keep_logs)


def batch_metrics(
    scenario: Scenario,
    controller: Controller | Callable[[], Controller],
    seeds: Sequence[int],
    **kwargs: Any,
) -> list[dict[str, Any]]:
    """Metrics rows of :func:`run_batch` without keeping the logs (less memory)."""
    return [r.metrics for r in run_batch(scenario, controller, seeds, keep_logs=False, **kwargs)]
