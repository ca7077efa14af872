"""Falsification: search a scenario's uncertainty box for the worst case of one controller.

The box and its named dimensions are :class:`testbed.study.falsify.space.SearchSpace`. The
optimizer (CMA-ES from ``cma``, or scipy's differential evolution) moves in unit coordinates;
each generation is one lockstep batch (:func:`testbed.runner.batched.run_scenarios`: a
population is a batch). The search minimizes a cost: ``min_h`` (min_h_m, the safety margin at
the true obstacle [m]), or the negated ``rmse`` (rmse_m) or ``max_error`` (max_error_m).

The worst candidate is then run once more on its own (:func:`testbed.runner.simulate`, what
``run --scenario-file`` does), and that run's value is the reported objective, so the TOML it
is written to replays it exactly; the batched value it was found with agrees within 1e-12
(LTI products sum in another order in a batch). The comparison is the worst of a Monte Carlo
of the same controller with as many runs as the search had simulations, on the campaign's
seeds (:meth:`testbed.campaign.spec.CampaignSpec.seeds`, so its runs are the first runs of a
``montecarlo`` campaign with that seed).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.base import Controller
from controllers.registry import make_controller
from testbed.arm.model import CONTROL_PERIOD_S
from testbed.arm.reference import sample_trajectory
from testbed.arm.types import Array
from testbed.campaign.spec import CampaignSpec
from testbed.errors import TestbedError
from testbed.runner import simulate
from testbed.runner.batched import run_batch, run_scenarios
from testbed.scenarios import Scenario
from testbed.study.falsify.space import SearchSpace

#: Objective name -> (metric key, sign): the search minimizes sign * metric.
OBJECTIVES: dict[str, tuple[str, float]] = {
    "min_h": ("min_h_m", 1.0), "rmse": ("rmse_m", -1.0), "max_error": ("max_error_m", -1.0)}
OPTIMIZERS = ("cma", "de")
#: Cost of a run whose metric is missing (a run that logged no step): worse than any real one.
MISSING_COST = -1e3
#: Initial CMA-ES step size in unit coordinates (a third of the box).
CMA_SIGMA0 = 0.3
#: Runs per Monte Carlo batch (bounds the lockstep buffers' memory).
MC_BATCH = 100


@dataclass
class Evaluation:
    """One simulated candidate: where in the box, what it gave, and where it came from."""

    index: int
    generation: int
    values: dict[str, float]
    objective: float | None
    cost: float
    failure: str | None
    source: str = "search"  # "search", "nominal" or "mu"


@dataclass
class FalsifyResult:
    """A finished search (the files of :mod:`testbed.study.falsify.store` hold all of it)."""

    controller: str
    objective: str
    optimizer: str
    seed: int
    budget: int
    space: SearchSpace
    evaluations: list[Evaluation]
    worst: Evaluation
    worst_scenario: Scenario
    replay_objective: float | None
    replay_metrics: dict[str, Any]
    monte_carlo: dict[str, Any]
    mu: dict[str, Any] | None = None
    wall_s: dict[str, float] = field(default_factory=dict)

    @property
    def search(self) -> list[Evaluation]:
        """The budgeted evaluations (without the nominal draw and the mu candidate)."""
        return [e for e in self.evaluations if e.source == "search"]


def cost_of(metrics: dict[str, Any], objective: str) -> tuple[float | None, float]:
    """(objective value, cost to minimize) of one run's metrics."""
    key, sign = OBJECTIVES[objective]
    value = metrics.get(key)
    if value is None or not math.isfinite(float(value)):
        return None, MISSING_COST
    return float(value), sign * float(value)


MAX_BUDGET = 100_000  #: Most simulations of one search (each is kept, in memory and on disk).


def check_arguments(budget: int, objective: str, optimizer: str) -> None:
    """One-line errors for a budget below 1, an unknown objective or optimizer."""
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise TestbedError(f"budget must be an integer >= 1 simulation, got {budget!r}")
    if budget > MAX_BUDGET:
        raise TestbedError(f"budget must be at most {MAX_BUDGET:,} simulations, got {budget:,}")
    if objective not in OBJECTIVES:
        raise TestbedError(f"unknown objective {objective!r}; valid: {', '.join(OBJECTIVES)}")
    if optimizer not in OPTIMIZERS:
        raise TestbedError(f"unknown optimizer {optimizer!r}; valid: {', '.join(OPTIMIZERS)}")


class Evaluator:
    """Runs populations of unit points as lockstep batches and records every evaluation."""

    def __init__(self, space: SearchSpace, controller: str, objective: str,
                 template: Controller | None = None) -> None:
        self.space, self.controller, self.objective = space, controller, objective
        self.template = make_controller(controller) if template is None else template
        base = space.base
        self.traj = sample_trajectory(base.path, CONTROL_PERIOD_S, base.duration_s)
        self.evaluations: list[Evaluation] = []
        self.generation = 0

    def name(self, index: int) -> str:
        """Scenario name of candidate ``index``."""
        return f"{self.space.base.name}+falsify_{index}"

    def __call__(self, points: Array, source: str = "search") -> list[float]:
        """Costs of the unit points ``points`` (shape (S, d)), simulated as one batch."""
        values = [self.space.values(x) for x in np.atleast_2d(points)]
        first = len(self.evaluations)
        scenarios = [self.space.scenario(v, self.name(first + i)) for i, v in enumerate(values)]
        results = run_scenarios(scenarios, self.template, [self.space.noise_seed] * len(values),
                                reference=self.traj, nthread=1, keep_logs=False)
        costs = []
        for i, (v, r) in enumerate(zip(values, results, strict=True)):
            obj, cost = cost_of(r.metrics, self.objective)
            self.evaluations.append(Evaluation(first + i, self.generation, v, obj, cost,
                                               r.failure, source))
            costs.append(cost)
        self.generation += 1
        return costs


def _cma_search(evaluate: Evaluator, budget: int, seed: int, popsize: int | None) -> None:
    import cma

    x0 = evaluate.space.nominal_unit()
    opts: dict[str, Any] = {"bounds": [0.0, 1.0], "verbose": -9, "seed": _cma_seed(seed)}
    if popsize is not None:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(x0, CMA_SIGMA0, opts)
    used = 0
    while used < budget:
        points = es.ask()
        take = min(len(points), budget - used)
        costs = evaluate(np.array(points[:take]))
        used += take
        if take == len(points):
            es.tell(points, costs)


def _cma_seed(seed: int) -> int:
    """The seed handed to cma, from ours (cma reads 0 and None as "seed from the clock")."""
    return int(np.random.SeedSequence(seed).generate_state(1)[0]) or 1


def _de_search(evaluate: Evaluator, budget: int, seed: int, popsize: int | None) -> None:
    from scipy.optimize import differential_evolution

    d = len(evaluate.space.searched)
    members = popsize or max(5, d)
    if budget < members:
        raise TestbedError(f"differential evolution needs a budget of at least one population "
                           f"({members} simulations), got {budget}")
    init_ss, de_ss = np.random.SeedSequence(seed).spawn(2)
    init = np.random.default_rng(init_ss).uniform(size=(members, d))
    init[0] = evaluate.space.nominal_unit()
    differential_evolution(
        lambda x: np.asarray(evaluate(np.asarray(x).T)), [(0.0, 1.0)] * d, init=init,
        maxiter=budget // members - 1, seed=np.random.default_rng(de_ss), polish=False,
        tol=0.0, vectorized=True, updating="deferred")


def run_search(space: SearchSpace, controller: str, *, budget: int, objective: str = "min_h",
               optimizer: str = "cma", seed: int = 0, popsize: int | None = None,
               template: Controller | None = None) -> Evaluator:
    """The search alone: the nominal draw, then ``budget`` simulations of the optimizer.

    ``template`` is the controller ``controller`` names, built once by the caller (default:
    built here); every candidate runs a copy of it.
    """
    check_arguments(budget, objective, optimizer)
    if not space.searched:
        raise TestbedError(f"scenario {space.base.name!r} has an empty uncertainty box: nothing "
                           "to search (no spread, no belief error, disturbance off)")
    if len(space.searched) < 2 and optimizer == "cma":
        raise TestbedError("CMA-ES needs at least 2 searched dimensions; use --optimizer de")
    evaluate = Evaluator(space, controller, objective, template)
    evaluate(space.nominal_unit()[None], source="nominal")
    evaluate.generation = 0
    (_cma_search if optimizer == "cma" else _de_search)(evaluate, budget, seed, popsize)
    return evaluate


def monte_carlo(scenario: Scenario, controller: str, runs: int, objective: str,
                seed: int = 0, template: Controller | None = None) -> dict[str, Any]:
    """The worst of ``runs`` random runs on the campaign seeds, and its running worst."""
    seeds = CampaignSpec(scenario, (controller,), runs, seed).seeds()
    template = make_controller(controller) if template is None else template
    rows: list[dict[str, Any]] = []
    for start in range(0, runs, MC_BATCH):
        rows += [r.metrics for r in run_batch(scenario, template, seeds[start:start + MC_BATCH],
                                              nthread=1, keep_logs=False)]
    costs = [cost_of(r, objective)[1] for r in rows]
    k = int(np.argmin(costs))
    return {"runs": runs, "campaign_seed": seed, "worst_objective": cost_of(rows[k], objective)[0],
            "worst_run": k, "worst_seed": seeds[k],
            "objectives": [cost_of(r, objective)[0] for r in rows],
            "violations": sum(1 for r in rows if (r.get("min_h_m") or 0.0) < 0)}


def _mu_evaluated(space: SearchSpace, controller: str, evaluate: Evaluator,
                  mu_candidate: Callable[..., dict[str, Any] | None] | None
                  ) -> dict[str, Any] | None:
    """The mapped mu worst case, simulated as one more candidate (None where none maps)."""
    from testbed.study.falsify.mu_worst_case import mu_candidate as default_mu

    mapped = (mu_candidate or default_mu)(space, controller)
    if mapped is not None:
        evaluate.generation = -1
        x = np.array([(mapped["values"][d.name] - d.low) / (d.high - d.low)
                      for d in space.searched])
        evaluate(x[None], source="mu")
        mapped["objective"] = evaluate.evaluations[-1].objective
    return mapped


def falsify(scenario: Scenario, controller: str, *, budget: int, objective: str = "min_h",
            optimizer: str = "cma", seed: int = 0, space: SearchSpace | None = None,
            compare: bool = True, mu: bool = True,
            mu_candidate: Callable[..., dict[str, Any] | None] | None = None) -> FalsifyResult:
    """Search, map the mu worst case, replay the worst on its own, compare with Monte Carlo.

    Parameters
    ----------
    scenario : Scenario
        Its uncertainty box is searched (unless ``space`` is given).
    controller : str
        Registered name or controller file.
    budget : int
        Simulations of the search (the nominal draw and the mu candidate come on top).
    objective, optimizer : str
        See :data:`OBJECTIVES`, :data:`OPTIMIZERS`.
    seed : int
        Seed of the optimizer and of the Monte Carlo campaign (same seed, same search).
    space : SearchSpace, optional
        The box (default :meth:`SearchSpace.of` the scenario, default bounds).
    compare, mu : bool
        Run the Monte Carlo comparison; map the certified design's mu worst case.
    mu_candidate : callable, optional
        ``mu_candidate(space, controller)`` -> the mapped candidate (default
        :func:`testbed.study.falsify.mu_worst_case.mu_candidate`).

    """
    clock = time.perf_counter
    t0 = clock()
    space = space or SearchSpace.of(scenario)
    template = make_controller(controller)  # the name resolved once; every run gets a copy
    evaluate = run_search(space, controller, budget=budget, objective=objective,
                          optimizer=optimizer, seed=seed, template=template)
    wall = {"search_s": clock() - t0}
    mapped = None
    if mu:
        t1 = clock()
        mapped = _mu_evaluated(space, controller, evaluate, mu_candidate)
        wall["mu_s"] = clock() - t1
    worst = min(evaluate.evaluations, key=lambda e: e.cost)
    worst_scenario = space.scenario(worst.values, f"{space.base.name}+worst_{objective}")
    t2 = clock()
    replay = simulate(worst_scenario, copy.deepcopy(template), space.noise_seed)
    wall["replay_s"] = clock() - t2
    result = FalsifyResult(
        controller, objective, optimizer, seed, budget, space, evaluate.evaluations, worst,
        worst_scenario, cost_of(replay.metrics, objective)[0], replay.metrics, {}, mapped, wall)
    if mapped is not None:
        from testbed.study.falsify.mu_worst_case import verdict

        mapped["verdict"] = verdict(mapped, replay.metrics)
    if compare:
        t3 = clock()
        result.monte_carlo = monte_carlo(space.base, controller, len(result.search), objective,
                                         seed, template)
        wall["monte_carlo_s"] = clock() - t3
    wall["total_s"] = clock() - t0
    return dataclasses.replace(result, wall_s=wall)
