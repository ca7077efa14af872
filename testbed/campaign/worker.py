"""What runs in a worker process: one chunk of runs, as rows.

A chunk runs in batched lockstep (:func:`testbed.runner.batched.batch_metrics`) when its
controller has a vectorized form, and run by run with :func:`testbed.runner.simulate`
otherwise. A run that raises becomes a row with the reason in ``failure``; divergence is
recorded by the runners themselves.

The runner and the controller registry are imported inside the functions: a pool or Dask
worker pays for them when it first runs a chunk, and importing this module stays cheap.
"""

from __future__ import annotations

from typing import Any

from testbed.campaign.spec import Chunk
from testbed.scenarios import Scenario


def failure_row(scenario: Scenario, controller: str, seed: int, reason: str) -> dict[str, Any]:
    """The row of a run that raised: identifiers, the reason, every metric None.

    Parameters
    ----------
    scenario : Scenario
        The run's experiment.
    controller : str
        Controller name or ``.npz`` path.
    seed : int
        The run's realization seed.
    reason : str
        ``"<exception type>: <message>"``.

    """
    from testbed.runner.metrics import REQUIRED_KEYS

    row: dict[str, Any] = dict.fromkeys(REQUIRED_KEYS)
    row.update(scenario=scenario.name, controller=controller, seed=int(seed), failure=reason,
               diverged=False, collision=None)
    return row


def run_one(scenario: Scenario, controller: str, seed: int) -> dict[str, Any]:
    """The pure run function: (scenario, controller, seed) -> metrics row, never raises."""
    from controllers.registry import make_controller
    from testbed.runner import simulate

    try:
        return simulate(scenario, make_controller(controller), seed).metrics
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a lost run
        return failure_row(scenario, controller, seed, f"{type(exc).__name__}: {exc}")


def run_chunk(chunk: Chunk, nthread: int = 1) -> list[dict[str, Any]]:
    """Rows of one chunk, in run order: batched lockstep when the controller allows it.

    Parameters
    ----------
    chunk : Chunk
        The runs to do.
    nthread : int
        Physics threads of the lockstep batch (0: every CPU).

    Returns
    -------
    list of dict
        One metrics row per run, with ``run``, ``chunk`` and ``controller`` set.

    """
    from controllers.registry import make_controller
    from testbed.runner.batched import batch_metrics, has_batched

    rows: list[dict[str, Any]] | None = None
    try:
        template = make_controller(chunk.controller)
        if has_batched(template):
            rows = batch_metrics(chunk.scenario, template, chunk.seeds, nthread=nthread)
    except Exception:  # noqa: BLE001 - fall back to run by run, where each failure is a row
        rows = None
    if rows is None:
        rows = [run_one(chunk.scenario, chunk.controller, s) for s in chunk.seeds]
    for run, row in zip(chunk.runs, rows, strict=True):
        row.update(run=run, chunk=chunk.index, controller=chunk.controller)
    return rows
