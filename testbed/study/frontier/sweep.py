"""Matched safety: each safety-aware design's tracking against its violation rate, knob by knob.

Every safety-aware controller has one safety knob (:mod:`controllers.knobs`: ``h_act`` of a
safety signal, ``d_m`` of a CBF filter or MPC). :func:`run_frontier` sweeps it on the same
seeds for every controller (the campaign's seeds, so the ideal tracker sees the same belief
draws), in batched lockstep, and gives per knob value: the violation rate (failed runs count
as violations, and are counted apart), the 0.1 % quantile of min h, the mean RMSE, the mean
obstacle-window RMSE, the largest error and the mean TV(u) over the window. Beside them the
belief-aware ideal (:mod:`testbed.study.frontier.ideal`) gives the physical floor.

The matched-safety table takes each controller at the smallest knob value with zero
violations in the N runs (and at <= 1 %), and its RMSE ratio to the ideal at the same
violation level: the ideal at the smallest margin that reaches it on the same seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.knobs import knob_name, margin_of, with_margin
from controllers.registry import make_controller
from testbed.errors import ControllerError
from testbed.runner.batched import batch_metrics
from testbed.scenarios import Scenario
from testbed.study.frontier.campaign import point_name, point_rows
from testbed.study.frontier.ideal import IdealStudy, campaign_seeds, ideal_study

#: The safety-aware designs the frontier compares by default (those that can be built).
FRONTIER_CONTROLLERS: tuple[str, ...] = ("dsa_mu", "dsa_mu_task", "mu_cbf", "mu_cbf_aw",
                                         "mpc", "mpc_task", "pd_repulsive", "mu_proj")
#: Knob grids [m]: activation levels and distance margins.
DEFAULT_GRIDS: dict[str, tuple[float, ...]] = {
    "h_act": (0.01, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05),
    "d_m": (0.0, 0.005, 0.01, 0.015, 0.02, 0.025),
    "m": (0.01, 0.0125, 0.015, 0.0175, 0.02, 0.025),
}
#: Per-controller knob values [m] of ``reproduce``'s sweep on `paper`: three values each,
#: around the design's smallest knob with zero violations in 1000 runs (docs/comparison.md), so
#: that a sweep of 100-1000 runs finds its matched point without the whole grid.
PAPER_GRIDS: dict[str, tuple[float, ...]] = {
    "dsa_mu": (0.025, 0.03, 0.035), "dsa_mu_task": (0.0175, 0.02, 0.0225),
    "mu_cbf": (0.015, 0.0175, 0.02), "mu_cbf_aw": (0.015, 0.0175, 0.02),
    "mpc": (0.015, 0.0175, 0.0225), "mpc_task": (0.015, 0.0175, 0.0225),
    "pd_repulsive": (0.025, 0.03, 0.035), "mu_proj": (0.015, 0.0175, 0.02),
}
#: The "at most 1 %" violation level of the matched-safety table.
LOW_VIOLATION_RATE = 0.01
#: A run succeeds when it completes, keeps min h >= 0 and its RMSE is at most this many times
#: the belief-aware ideal's RMSE on the same seed, at the ideal's margin of the same violation
#: level. Fixed before the 1000-run sweep was read (the 200-run means were 0.99-1.90 x).
SUCCESS_RATIO_TO_IDEAL = 1.5


@dataclass
class Point:
    """One knob value of one controller over the N seeds."""

    margin_m: float
    runs: int
    failed: int
    violated: int
    rmse_m: float | None
    window_rmse_m: float | None
    max_error_m: float | None
    min_h_q001_m: float | None
    tv_u_window: float | None
    #: min h of each run [m], in seed order (None for a failed run).
    min_h_runs: list[float | None] = field(default_factory=list)
    #: RMSE of each run [m], in seed order (None for a failed run).
    rmse_runs: list[float | None] = field(default_factory=list)

    @property
    def violation_rate(self) -> float:
        """Runs with min h < 0 or failed, over all runs."""
        return (self.violated + self.failed) / self.runs


@dataclass
class Frontier:
    """The sweep: per controller its knob and points, the seeds, the ideal.

    ``provenance`` maps each point's controller ``NAME@M`` to its stored campaign and the code
    that made it (:mod:`testbed.study.frontier.campaign`); empty for an in-memory sweep.
    """

    scenario: Scenario
    seeds: list[int]
    knobs: dict[str, str]
    curves: dict[str, list[Point]]
    ideal: IdealStudy
    defaults: dict[str, float | None] = field(default_factory=dict)
    provenance: dict[str, dict[str, Any]] = field(default_factory=dict)


def _mean(values: Sequence[float | None]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else None


def summarize_point(margin: float, rows: Sequence[Mapping[str, Any]]) -> Point:
    """A knob value's statistics from its metrics rows (failed runs apart, never averaged)."""
    ok = [r for r in rows if not _failed(r)]
    min_h = [r["min_h_m"] for r in ok if r.get("min_h_m") is not None]
    return Point(
        margin_m=float(margin), runs=len(rows), failed=len(rows) - len(ok),
        violated=sum(1 for r in ok if r.get("safety_violation")),
        rmse_m=_mean([r.get("rmse_m") for r in ok]),
        window_rmse_m=_mean([r.get("obstacle_window_rmse_m") for r in ok]),
        max_error_m=max((r["max_error_m"] for r in ok if r.get("max_error_m") is not None),
                        default=None),
        min_h_q001_m=float(np.quantile(min_h, 0.001)) if min_h else None,
        tv_u_window=_mean([r.get("tv_u_window") for r in ok]),
        min_h_runs=[None if _failed(r) else r.get("min_h_m") for r in rows],
        rmse_runs=[None if _failed(r) else r.get("rmse_m") for r in rows],
    )


def _failed(row: Mapping[str, Any]) -> bool:
    return bool(row.get("diverged")) or row.get("failure") is not None


def available(names: Sequence[str]) -> list[str]:
    """The names that build into a controller with a safety knob (others are left out)."""
    out = []
    for name in names:
        try:
            if knob_name(make_controller(name)) is not None:
                out.append(name)
        except ControllerError:
            continue
    return out


def run_frontier(scenario: Scenario, controllers: Sequence[str], runs: int, *, seed: int = 0,
                 grids: Mapping[str, Sequence[float]] | None = None, nthread: int = 0,
                 on_point: Callable[[str, Point], None] | None = None,
                 out: str | Path | None = None, workers: int | None = None,
                 progress: bool = False) -> Frontier:
    """Sweep each controller's knob over its grid on the same ``runs`` seeds.

    Parameters
    ----------
    scenario : Scenario
        The experiment.
    controllers : sequence of str
        Registered names of safety-aware controllers.
    runs : int
        Seeds per knob value (the campaign's seeds for ``seed``).
    seed : int
        Campaign seed.
    grids : mapping, optional
        Knob values [m] per knob name ("h_act", "d_m", "m"; default :data:`DEFAULT_GRIDS`) or
        per controller name (which takes precedence for that controller).
    nthread : int
        Physics threads of the in-memory lockstep batches (0: every CPU; without ``out``).
    on_point : callable, optional
        Called after each point (progress).
    out : path, optional
        Store each point as a campaign under ``out/points/`` (resumable, pinned, on a worker
        pool: :mod:`testbed.study.frontier.campaign`); None: in memory, nothing stored.
    workers : int, optional
        Worker processes of the point campaigns (default: every CPU).
    progress : bool
        A progress bar of runs per point (with ``out``).

    """
    grids = {**DEFAULT_GRIDS, **(grids or {})}
    seeds = campaign_seeds(scenario, runs, seed)
    ideal = ideal_study(scenario, seeds)
    knobs: dict[str, str] = {}
    provenance: dict[str, dict[str, Any]] = {}
    curves: dict[str, list[Point]] = {}
    defaults: dict[str, float | None] = {}
    for name in controllers:
        base = make_controller(name)
        knob = knob_name(base)
        if knob is None:
            raise ControllerError(f"{name} has no safety knob; the frontier compares "
                                  "safety-aware controllers only")
        knobs[name], defaults[name], curves[name] = knob, margin_of(base), []
        for margin in grids.get(name, grids[knob]):
            if out is None:
                rows = batch_metrics(scenario, with_margin(base, margin), seeds, nthread=nthread)
            else:
                rows, provenance[point_name(name, margin)] = point_rows(
                    out, scenario, name, margin, runs, seed, workers=workers, progress=progress)
            point = summarize_point(margin, rows)
            curves[name].append(point)
            if on_point is not None:
                on_point(name, point)
    return Frontier(scenario, list(seeds), knobs, curves, ideal, defaults, provenance)


def _ideal_index(ideal: IdealStudy, rate: float) -> int | None:
    ok = np.flatnonzero(ideal.violation_rate <= rate + 1e-12)
    return int(ok[0]) if ok.size else None


def ideal_at(ideal: IdealStudy, rate: float) -> dict[str, float] | None:
    """The ideal at the smallest margin whose violation rate is at most ``rate``."""
    index = _ideal_index(ideal, rate)
    return None if index is None else ideal.table()[index]


def success_rate_vs_ideal(point: Point, ideal: IdealStudy, rate: float,
                          ratio: float = SUCCESS_RATIO_TO_IDEAL) -> float | None:
    """Share of the point's runs that succeed (:data:`SUCCESS_RATIO_TO_IDEAL`).

    Failed runs count as failures; None without per-run RMSEs or an ideal at ``rate``.
    """
    index = _ideal_index(ideal, rate)
    if index is None or len(point.rmse_runs) != point.runs or not point.runs:
        return None
    floor = ideal.rmse_m[:, index]
    ok = [e is not None and h is not None and h >= 0 and e <= ratio * f
          for e, h, f in zip(point.rmse_runs, point.min_h_runs, floor, strict=True)]
    return sum(ok) / point.runs


def matched(frontier: Frontier, rate: float = 0.0) -> list[dict[str, Any]]:
    """Each controller at its smallest knob value with violation rate <= ``rate``.

    ``at_grid_floor`` marks a row whose knob is the lowest value swept: a smaller one might be
    as safe, so the row may be conservative (widen the grid downwards to know).
    """
    out = []
    for name, points in frontier.curves.items():
        ok = [p for p in points if p.violation_rate <= rate + 1e-12]
        best = min(ok, key=lambda p: p.margin_m) if ok else None
        ref = ideal_at(frontier.ideal, best.violation_rate if best else rate)
        ratio = (best.rmse_m / ref["rmse_m"] if best and best.rmse_m is not None and ref
                 and ref["rmse_m"] > 0 else None)  # no ratio to an ideal of zero error
        level = best.violation_rate if best else rate
        success = (None if best is None else
                   success_rate_vs_ideal(best, frontier.ideal, level))
        floor = best is not None and best.margin_m == min(p.margin_m for p in points)
        out.append({"controller": name, "knob": frontier.knobs[name],
                    "point": best, "ideal": ref, "ratio_to_ideal": ratio,
                    "success_rate_vs_ideal": success, "at_grid_floor": floor})
    return out
