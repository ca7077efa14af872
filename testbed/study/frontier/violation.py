"""P(violation) of one controller at one knob, with its interval: the ``violation`` command.

The safety verdict of a design is a probability, not a count on one seed set. This module runs
it end to end for a controller name (``NAME`` or ``NAME@M``) on a scenario:

- ``method="importance"`` (default): the cross-entropy proposal of the belief draw on
  ``search_runs`` seeds of campaign seed ``seed + 1``, then ``runs`` seeds of campaign seed
  ``seed`` on it, reweighted exactly (:mod:`testbed.study.frontier.rare`);
- ``method="plain"``: ``runs`` seeds of campaign seed ``seed`` and the Clopper-Pearson interval.

The record names what it rests on: the scenario, the seeds (campaign seed and count), the
method, the proposal, the level, and the code that made it.
"""

from __future__ import annotations

from typing import Any

from testbed.campaign.pins import code_pin
from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study.frontier import rare
from testbed.study.frontier.ideal import campaign_seeds

#: The estimators :func:`violation_probability` offers.
METHODS = ("importance", "plain")


def violation_probability(scenario: Scenario, controller: str, *, runs: int = 600,
                          search_runs: int = 300, seed: int = 0, level: float = 0.95,
                          method: str = "importance", nthread: int = 2) -> dict[str, Any]:
    """The violation probability of ``controller`` on ``scenario``, as a plain-data record.

    Parameters
    ----------
    scenario : Scenario
        The experiment (its belief error is what importance sampling shifts).
    controller : str
        A controller name, ``NAME@M`` for a knob value [m].
    runs, search_runs : int
        Runs of the estimate, and of the cross-entropy search (importance sampling only).
    seed : int
        Campaign seed of the estimate's runs (the search uses ``seed + 1``).
    level : float
        Confidence level of the interval.
    method : str
        ``"importance"`` or ``"plain"``.
    nthread : int
        MuJoCo threads of each lockstep batch.

    Returns
    -------
    dict
        ``estimate`` (:class:`~testbed.study.frontier.rare.ViolationEstimate` as data), the
        cross-entropy ``search`` trace, and what it rests on.

    """
    if method not in METHODS:
        raise TestbedError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    evaluate = rare.controller_evaluator(controller, nthread=nthread)
    seeds = campaign_seeds(scenario, runs, seed)
    trace: list[dict[str, float]] = []
    if method == "plain":
        est = rare.plain_estimate(rare.as_min_h(evaluate(scenario, seeds)) < 0, level)
    else:
        search = campaign_seeds(scenario, search_runs, seed + 1)
        shift, scale, trace = rare.cross_entropy_shift(scenario, evaluate, search)
        min_h = rare.as_min_h(evaluate(rare.proposal(scenario, shift, scale), seeds))
        est = rare.importance_estimate(min_h < 0, seeds, shift, scale, level)
    return {"controller": controller, "scenario": scenario.to_dict(), "estimate": est.as_dict(),
            "search": trace, "seeds": {"campaign_seed": seed, "runs": runs,
                                       "search_campaign_seed": seed + 1,
                                       "search_runs": search_runs if method != "plain" else 0},
            "code": code_pin()}
