"""One closed-loop run: :func:`simulate` (the lockstep loop of :mod:`testbed.runner.loop`, N = 1).

The controller itself is stepped (not a copy), so what it counts during the run (filter or
solver statistics) is there to read afterwards. Divergence ends the run early; the result is
returned with ``diverged = True`` and the reason, never raised.
"""

from __future__ import annotations

from controllers.base import Controller
from controllers.batched import LoopedPolicy
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import JointTrajectory, sample_trajectory
from testbed.runner.log import RunResult
from testbed.runner.loop import FrameCallback, lockstep
from testbed.scenarios import Scenario


def simulate(
    scenario: Scenario,
    controller: Controller,
    seed: int = 0,
    *,
    reference: JointTrajectory | None = None,
    frame_callback: FrameCallback | None = None,
) -> RunResult:
    """Run ``controller`` on ``scenario`` with ``seed``.

    Parameters
    ----------
    scenario : Scenario
        The experiment.
    controller : Controller
        Reset here with the nominal model and the believed obstacle.
    seed : int
        Seed of the realization (plant scaling, obstacle belief, sensor noise).
    reference : JointTrajectory, optional
        Precomputed reference (recomputed from the scenario when omitted).
    frame_callback : callable, optional
        ``frame_callback(model, data, k)`` after every control step (used for video).

    """
    realization = scenario.realize(seed)
    traj = reference if reference is not None else sample_trajectory(
        scenario.path, CONTROL_PERIOD_S, scenario.duration_s
    )
    results = lockstep(scenario, LoopedPolicy([controller]), [realization], traj, nthread=1,
                       frame_callback=frame_callback)
    return results[0]
