"""N runs of one controller on one scenario, stepped together: :func:`run_batch`.

The N plants live in one ``mujoco.batch.Batch`` and the N controllers are one
:class:`controllers.batched.BatchPolicy`: the controller's own vectorized form when its class
defines one (LTI designs, PD, computed torque), else N copies stepped in a loop. The loop is
:mod:`testbed.runner.loop`, the same as :func:`testbed.runner.simulate`'s, so a batched run
equals the single run of its seed step for step, except where a batched matrix product sums in
another order than the single one (LTI, CTC: within 1e-12). ``cpu_ms_*`` of a vectorized
policy are its time per step divided by the number of runs. :func:`run_scenarios` is the same
batch with a scenario per run (its own fixed realization and disturbance; the falsifier's
population).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controllers.base import Controller
from controllers.batched import LoopedPolicy, batched_policy, has_batched
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import JointTrajectory, sample_trajectory
from testbed.errors import ScenarioError
from testbed.runner.log import RunResult
from testbed.runner.loop import lockstep
from testbed.scenarios import Scenario

__all__ = ["batch_metrics", "has_batched", "run_batch", "run_scenarios"]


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
    policy = _policy(controller, len(seeds), nthread, vectorize)
    realizations = [scenario.realize(s) for s in seeds]
    return lockstep(scenario, policy, realizations, traj, nthread=nthread, keep_logs=keep_logs)


def _policy(controller: Controller | Callable[[], Controller], n: int, nthread: int,
            vectorize: bool) -> Any:
    if isinstance(controller, Controller):
        return batched_policy(controller, n, nthread=nthread, vectorize=vectorize)
    return LoopedPolicy([controller() for _ in range(n)])


#: What the scenarios of one :func:`run_scenarios` batch may differ in (besides ``name``): the
#: fields a realization is drawn from, and the disturbance's amplitude and phase.
PER_RUN_FIELDS: dict[str, tuple[str, ...]] = {
    "uncertainty": ("mode", "spread", "mass_scale", "inertia_scale"),
    "obstacle": ("belief_error_std_m", "belief_offset_m"),
    "disturbance": ("amplitude", "phase"),
}


def _shared_part(scenario: Scenario) -> dict[str, Any]:
    data = scenario.to_dict()
    data.pop("name")
    for section, fields in PER_RUN_FIELDS.items():
        for name in fields:
            data[section].pop(name)
    return data


def run_scenarios(
    scenarios: Sequence[Scenario],
    controller: Controller | Callable[[], Controller],
    seeds: Sequence[int],
    *,
    reference: JointTrajectory | None = None,
    nthread: int = 0,
    vectorize: bool = True,
    keep_logs: bool = True,
) -> list[RunResult]:
    """Run i is ``scenarios[i]`` with ``seeds[i]``: one lockstep batch of per-run scenarios.

    The scenarios may differ only in :data:`PER_RUN_FIELDS` (and their names): what each run
    is realized from (mass/inertia scales, obstacle belief) and its disturbance's amplitude and
    phase. Run i equals ``simulate(scenarios[i], controller, seeds[i])`` as a run of
    :func:`run_batch` equals its single run (bit for bit, or within 1e-12 where a batched
    matrix product sums in another order). Metrics are judged on ``scenarios[0]``, which
    shares everything they read (true obstacle, windows, limits); ``scenario`` in each row is
    its name. Options as :func:`run_batch`.
    """
    scenarios, seeds = list(scenarios), [int(s) for s in seeds]
    if len(scenarios) != len(seeds):
        raise ScenarioError(f"run_scenarios needs one seed per scenario, got {len(seeds)} seeds "
                            f"for {len(scenarios)} scenarios")
    if not seeds:
        return []
    shared = _shared_part(scenarios[0])
    for s in scenarios[1:]:
        if _shared_part(s) != shared:
            raise ScenarioError(
                f"scenario {s.name!r} differs from {scenarios[0].name!r} outside the per-run "
                f"fields {PER_RUN_FIELDS}; one batch runs one experiment")
    traj = reference if reference is not None else sample_trajectory(
        scenarios[0].path, CONTROL_PERIOD_S, scenarios[0].duration_s)
    realizations = [s.realize(seed) for s, seed in zip(scenarios, seeds, strict=True)]
    policy = _policy(controller, len(seeds), nthread, vectorize)
    t = traj.t[: len(traj.t) - 1]  # each run's own disturbance torque, (n, N, 3) [N m]
    tau_d = np.stack([s.disturbance.torque(t) for s in scenarios], axis=1)
    results = lockstep(scenarios[0], policy, realizations, traj, nthread=nthread,
                       keep_logs=keep_logs, disturbance=tau_d)
    for s, r in zip(scenarios, results, strict=True):
        r.scenario, r.metrics["scenario"] = s, s.name
    return results


def batch_metrics(
    scenario: Scenario,
    controller: Controller | Callable[[], Controller],
    seeds: Sequence[int],
    **kwargs: Any,
) -> list[dict[str, Any]]:
    """Metrics rows of :func:`run_batch` without keeping the logs (less memory)."""
    return [r.metrics for r in run_batch(scenario, controller, seeds, keep_logs=False, **kwargs)]
