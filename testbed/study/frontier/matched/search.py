"""The smallest knob whose violation probability is at most p*: a sequential search.

A design is matched at the smallest value of its safety knob whose P(min h < 0) is at most the
stated level p* (default 0.1 %). The search assumes P falls as the knob grows (every knob
here trades tracking for clearance) and works on the grid of multiples of ``resolution_m``:

1. **Judge one knob value** (:func:`judge_knob`). Runs come in blocks of ``block_runs``
   (block b: campaign seed ``seed + b``, the same seeds at every knob value and for every
   design). After each block the importance-sampling estimate over all blocks so far
   (:mod:`testbed.study.frontier.rare`) decides: *above* p* once its lower bound exceeds p*,
   *at or below* once its upper bound is at most p* after all ``max_blocks`` blocks. A value
   that violates clearly stops after one block; "at or below" is never decided early, because
   importance weights are heavy-tailed: a value read 1e-3 or less on 200 runs and 1.2e-3
   [0.45, 1.95]e-3 on 600 (``mu_cbf_aw`` at 16 mm), the third block holding one heavy run.
   A value whose interval still straddles p* after ``max_blocks`` is decided by its estimate
   and marked undecided. A block decides only when its violating runs' weights spread over
   at least ``min_effective`` of them.
2. **The proposal** is the cross-entropy one (``search_runs`` runs of campaign seed
   ``seed + SEARCH_SEED_OFFSET``), found at the first knob value and kept while it covers the
   failure region: a value where the first block has fewer than ``min_hits`` violating runs,
   or their weights concentrate on fewer than ``min_effective`` of them (a proposal found at
   a larger knob misses the failure region near the nominal draw), gets a proposal of its
   own. If the cross-entropy method cannot reach a violation at
   all (the elite level of min h stays above 0 for ``CE_ITERATIONS``), the value is judged
   at or below p* with no interval of its own, and says so.
3. **Bracket, then bisect** (:func:`search_knob`): from ``start_m``, first one grid step
   (a start at the matched value is confirmed by two values), then steps of ``step_m``
   (doubling) up or down until the verdict changes, then bisection to one grid step. The
   matched knob is the smallest value judged at or below p*; every value tried is kept with
   its estimate, its runs and its campaigns (:mod:`testbed.study.frontier.matched.points`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study.frontier import rare
from testbed.study.frontier.ideal import campaign_seeds
from testbed.study.frontier.matched.points import PointRuns
from testbed.study.frontier.matched.records import KnobPoint, MatchedKnob, SearchSettings

#: Campaign seed offset of the cross-entropy search's runs (the estimate's blocks: seed + b).
SEARCH_SEED_OFFSET = 100
#: Cross-entropy iterations before a knob value counts as out of the proposal's reach.
CE_ITERATIONS = 5


@dataclass
class _Proposal:
    """The importance-sampling proposal in use, and the knob value it was found at."""

    shift: tuple[float, float] = (0.0, 0.0)
    scale: float = 1.0
    found_at_m: float | None = None
    traces: list[dict[str, Any]] = field(default_factory=list)


def _cross_entropy(runner: PointRuns, scenario: Scenario, margin_m: float,
                   settings: SearchSettings, proposal: _Proposal) -> bool:
    """Find a proposal at ``margin_m`` into ``proposal``; False if no violation is reachable."""
    seed = settings.seed + SEARCH_SEED_OFFSET
    seeds = campaign_seeds(scenario, settings.search_runs, seed)
    evaluate = runner.evaluator(margin_m, settings.search_runs, seed)
    try:
        shift, scale, trace = rare.cross_entropy_shift(scenario, evaluate, seeds,
                                                       max_iter=CE_ITERATIONS)
    except TestbedError:
        proposal.traces.append({"margin_m": margin_m, "reached": False})
        return False
    proposal.shift, proposal.scale, proposal.found_at_m = shift, scale, margin_m
    proposal.traces.append({"margin_m": margin_m, "reached": True, "trace": trace})
    return True


def judge_knob(runner: PointRuns, scenario: Scenario, margin_m: float,
               settings: SearchSettings, proposal: _Proposal) -> KnobPoint:
    """Judge one knob value against p* in blocks (module docstring, step 1).

    A value judged at or below p* runs every block (so the matched value's estimate is
    stated on all of them); one above p* stops at its first deciding block.
    """
    if proposal.found_at_m is None and not _cross_entropy(runner, scenario, margin_m,
                                                          settings, proposal):
        return _unreachable(margin_m, settings)
    flags: list[np.ndarray] = []
    seeds: list[int] = []
    for block in range(settings.max_blocks):
        shifted = rare.proposal(scenario, proposal.shift, proposal.scale)
        got, min_h = runner.min_h(shifted, margin_m, settings.block_runs, settings.seed + block)
        flags.append(min_h < 0)
        seeds.extend(got)
        est = rare.importance_estimate(np.concatenate(flags), seeds, proposal.shift,
                                       proposal.scale, settings.confidence)
        if block == 0 and proposal.found_at_m != margin_m and not _adequate(est, settings):
            if not _cross_entropy(runner, scenario, margin_m, settings, proposal):
                return _unreachable(margin_m, settings)
            return judge_knob(runner, scenario, margin_m, settings, proposal)
        if est.violations and est.effective_runs >= settings.min_effective:
            if est.lower > settings.p_star:
                return KnobPoint(margin_m, est, below=False, decided=True, blocks=block + 1)
            if est.upper <= settings.p_star and block + 1 == settings.max_blocks:
                return KnobPoint(margin_m, est, below=True, decided=True, blocks=block + 1)
    if not est.violations:
        return KnobPoint(margin_m, est, below=True, decided=False, blocks=settings.max_blocks,
                         note="no violating run under the proposal found at this value")
    return KnobPoint(margin_m, est, below=est.probability <= settings.p_star, decided=False,
                     blocks=settings.max_blocks)


def _adequate(est: rare.ViolationEstimate, settings: SearchSettings) -> bool:
    """Whether a proposal found at another knob value may be kept here.

    It may when it gives enough hits, with weights spread over enough of them: a proposal that
    under-covers the failure region shows as few hits, or as a few hits holding all the weight.
    """
    return est.violations >= settings.min_hits and est.effective_runs >= settings.min_effective


def _unreachable(margin_m: float, settings: SearchSettings) -> KnobPoint:
    est = rare.ViolationEstimate(0.0, 0.0, math.nan, settings.confidence, 0, 0, "importance")
    return KnobPoint(margin_m, est, below=True, decided=False, blocks=0,
                     note=f"the cross-entropy search reached no violation in {CE_ITERATIONS} "
                          "iterations: P is below what it can resolve")


def _steps(step: int) -> Iterator[int]:
    """The bracket's steps in grid units: 1 (the start checked), then step, 2 step, 4 step..."""
    yield 1
    while True:
        yield step
        step *= 2


def search_knob(runner: PointRuns, scenario: Scenario, start_m: float,
                settings: SearchSettings | None = None) -> MatchedKnob:
    """The matched knob of ``runner``'s controller on ``scenario`` (module docstring)."""
    settings = settings or SearchSettings()
    res = settings.resolution_m
    lo_k = int(math.ceil(settings.lower_m / res - 1e-9))
    hi_k = int(math.floor(settings.upper_m / res + 1e-9))
    k = min(max(int(round(start_m / res)), lo_k), hi_k)
    proposal, judged = _Proposal(), {}

    def below(k: int) -> bool:
        if k not in judged:
            judged[k] = judge_knob(runner, scenario, round(k * res, 10), settings, proposal)
        return judged[k].below

    steps = _steps(max(1, int(round(settings.step_m / res))))
    if below(k):  # bracket downwards: the last value above p* and the first at or below
        good, bad = k, None
        while good > lo_k:
            trial = max(lo_k, good - next(steps))
            if not below(trial):
                bad = trial
                break
            good = trial
    else:
        good, bad = None, k
        while bad < hi_k:
            trial = min(hi_k, bad + next(steps))
            if below(trial):
                good = trial
                break
            bad = trial
    while good is not None and bad is not None and good - bad > 1:
        mid = (good + bad) // 2
        good, bad = (mid, bad) if below(mid) else (good, mid)
    point = None if good is None else judged[good]
    return MatchedKnob(runner.name, None if good is None else round(good * res, 10), point,
                       tuple(judged.values()), at_floor=good == lo_k, runs=runner.runs,
                       settings=settings, proposals=proposal.traces,
                       campaigns=runner.campaigns)
