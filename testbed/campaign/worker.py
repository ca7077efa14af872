"""What runs in a worker process: one chunk of runs, as rows.

Every chunk is one lockstep batch (:func:`testbed.runner.batched.batch_metrics`), whatever the
controller: its vectorized form when its class has one, else N looped copies in the same loop,
which equals :func:`testbed.runner.simulate` bit for bit. A controller that cannot be built
makes every run of the chunk a failure row; a batch that raises is run again seed by seed, so
only the runs that raise become failure rows (``failure = "ErrorType: message"``, metrics
null). Divergence is recorded by the runner itself.

Before building, the worker checks the controller against the chunk's pin: a controller file
that changed under a running campaign stops it instead of mixing results.

The runner and the controller registry are imported inside the functions: a pool or Dask
worker pays for them when it first runs a chunk, and importing this module stays cheap.
"""

from __future__ import annotations

from typing import Any

from testbed.campaign.spec import Chunk
from testbed.errors import CampaignError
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
    from testbed.runner.provenance import ROBOT, code_version
    from testbed.scenarios.regime import regime_name

    row: dict[str, Any] = dict.fromkeys(REQUIRED_KEYS)
    row.update(scenario=scenario.name, controller=controller, seed=int(seed), failure=reason,
               diverged=False, collision=None, safety_violation=None, label=controller,
               regime=regime_name(scenario), robot=ROBOT, code_version=code_version())
    return row


def _reason(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def run_one(scenario: Scenario, controller: str, seed: int, nthread: int = 1) -> dict[str, Any]:
    """The pure run function: (scenario, controller, seed) -> metrics row, never raises."""
    from controllers.registry import make_controller
    from testbed.runner.batched import batch_metrics

    try:
        return batch_metrics(scenario, make_controller(controller), [seed], nthread=nthread)[0]
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a lost run
        return failure_row(scenario, controller, seed, _reason(exc))


def check_pin(chunk: Chunk) -> None:
    """Raise CampaignError when the chunk's controller differs from its pin (if it has one)."""
    from testbed.campaign.pins import controller_pin, describe_changes

    if chunk.pin is None:
        return
    now = controller_pin(chunk.controller, chunk.pin)
    changes = describe_changes(
        {"scenario_sha256": "", "controllers": {chunk.controller: chunk.pin}},
        {"scenario_sha256": "", "controllers": {chunk.controller: now}})
    if changes:
        raise CampaignError(f"{'; '.join(changes)} while the campaign ran; stopped so results "
                            f"of two controllers are never mixed")


def run_chunk(chunk: Chunk, nthread: int = 1) -> list[dict[str, Any]]:
    """Rows of one chunk, in run order, from one lockstep batch of its runs.

    Parameters
    ----------
    chunk : Chunk
        The runs to do.
    nthread : int
        Physics threads of the lockstep batch (0: every CPU).

    Returns
    -------
    list of dict
        One metrics row per run, with ``run``, ``chunk`` and ``controller`` set, and the
        provenance of :mod:`testbed.runner.provenance` (``label``: ``controller@knob``).

    Raises
    ------
    CampaignError
        When the controller differs from the chunk's pin.

    """
    from controllers.registry import make_controller
    from testbed.runner.batched import batch_metrics

    check_pin(chunk)
    target = chunk.source or chunk.controller
    try:
        template = make_controller(target)
    except Exception as exc:  # noqa: BLE001 - a controller that cannot be built: failure rows
        rows = [failure_row(chunk.scenario, chunk.controller, s, _reason(exc))
                for s in chunk.seeds]
    else:
        try:
            rows = batch_metrics(chunk.scenario, template, chunk.seeds, nthread=nthread)
        except Exception:  # noqa: BLE001 - one run raised: run seed by seed, failures as rows
            rows = [run_one(chunk.scenario, target, s, nthread) for s in chunk.seeds]
    from testbed.runner.provenance import label

    for run, row in zip(chunk.runs, rows, strict=True):
        row.update(run=run, chunk=chunk.index, controller=chunk.controller,
                   label=label(chunk.controller, row.get("knob_m")))
    return rows
