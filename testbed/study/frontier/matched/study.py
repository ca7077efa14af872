"""The decisive study: every design matched at P(violation) <= p*, against the ideal.

For each safety-aware design (the strongest versions and the paper's readings):

1. the matched knob at p* (:func:`testbed.study.frontier.matched.search.search_knob`), on the
   scenario cut after the obstacle's pass
   (:func:`testbed.study.frontier.matched.window.windowed`), starting from
   :data:`SEARCH_START_M` (else the registry's knob);
2. its tracking at that knob: a full-length campaign of ``tracking_runs`` runs of campaign
   seed ``settings.seed`` (the same seeds for every design and for the ideal), giving the mean
   RMSE and obstacle-window RMSE with their standard errors, and the check that no run had its
   min h after the window.

The belief-aware ideal (:mod:`testbed.study.frontier.ideal`) is matched by its exact P (the
quadrature) on the same grid; the same search run on it (its min h in closed form, the same
seeds) is kept beside it as the estimator's check. Each design's ratio to the ideal is the
ratio of mean RMSEs on the same seeds.
Everything a number rests on is kept: the search's points, proposals and campaigns, the
tracking campaign, the code pin.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.knobs import knob_name, margin_of
from controllers.registry import make_controller
from testbed.campaign.pins import code_pin
from testbed.scenarios import Scenario
from testbed.scenarios.names import plain_name
from testbed.study.frontier.campaign import point_rows
from testbed.study.frontier.ideal import (
    campaign_seeds,
    ideal_margin_at_level,
    ideal_probability,
    ideal_study,
)
from testbed.study.frontier.matched.points import IdealRuns, PointRuns, physics_threads
from testbed.study.frontier.matched.records import MatchedKnob, SearchSettings
from testbed.study.frontier.matched.search import SEARCH_SEED_OFFSET, search_knob
from testbed.study.frontier.matched.window import outside_window, safety_window, windowed

#: The designs of the decisive table: the strongest version of each family, then the paper's
#: readings (kept as ablations).
MATCHED_DESIGNS: tuple[str, ...] = ("dsa_mu_task", "mu_cbf_aw", "mu_proj", "mpc_task",
                                    "pd_repulsive", "dsa_mu", "mu_cbf", "mpc")
#: What each row is.
ROLES: dict[str, str] = {
    "dsa_mu_task": "strongest DSA-mu", "mu_cbf_aw": "strongest cascade",
    "mu_proj": "projected reference", "mpc_task": "strongest MPC",
    "pd_repulsive": "PD + repulsive field", "dsa_mu": "paper's DSA-mu (our reading)",
    "mu_cbf": "paper's cascade", "mpc": "paper's MPC", "dsa_mu_tv": "DSA-mu, TV-certified",
}
#: Where each design's search starts [m]: its matched knob in the reference study (`paper`,
#: p* = 1e-3, ``docs/matched-safety/p1e-3/``). A start at the matched value is confirmed by two
#: values (it and one grid step below); anywhere else the search brackets from it, so a start
#: changes the search's cost, not its rule. Designs not listed start at the registry's knob.
SEARCH_START_M: dict[str, float] = {
    "dsa_mu_task": 0.021, "mu_cbf_aw": 0.016, "mu_proj": 0.017, "mpc_task": 0.016,
    "pd_repulsive": 0.0305, "dsa_mu": 0.027, "mu_cbf": 0.0165, "mpc": 0.016,
}
#: Full-length runs behind each design's tracking numbers.
TRACKING_RUNS = 200


def _mean_se(values: Sequence[float | None]) -> tuple[float | None, float | None]:
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return None, None
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else None


def tracking(out: Path, scenario: Scenario, name: str, margin_m: float, runs: int, seed: int,
             workers: int, warn: Callable[[str], None]) -> dict[str, Any]:
    """The full-length campaign at the matched knob: RMSE and window RMSE [m], and checks."""
    rows, provenance = point_rows(out, scenario, name, margin_m, runs, seed, workers=workers,
                                  chunk_size=runs, threads=physics_threads(runs), warn=warn)
    rmse, rmse_se = _mean_se([r.get("rmse_m") for r in rows])
    window, window_se = _mean_se([r.get("obstacle_window_rmse_m") for r in rows])
    failed = sum(1 for r in rows if r.get("diverged") or r.get("min_h_m") is None)
    return {"runs": len(rows), "rmse_m": rmse, "rmse_se_m": rmse_se, "window_rmse_m": window,
            "window_rmse_se_m": window_se, "failed": failed,
            "violations": sum(1 for r in rows if (r.get("min_h_m") or 0.0) < 0),
            "min_h_after_window": outside_window(scenario, [r.get("min_h_t_s") for r in rows]),
            "seeds": [int(r["seed"]) for r in rows],
            "rmse_runs": [r.get("rmse_m") for r in rows],
            "min_h_runs": [r.get("min_h_m") for r in rows],
            "tv_u_window_runs": [r.get("tv_u_window") for r in rows],
            "campaign": provenance["campaign"]}


def _design(out: Path, scenario: Scenario, name: str, settings: SearchSettings,
            tracking_runs: int, workers: int, warn: Callable[[str], None]
            ) -> dict[str, Any]:
    controller = make_controller(name)
    start = margin_of(controller)
    runner = PointRuns(out / "search" / plain_name(name), name, workers=workers, warn=warn)
    begin = SEARCH_START_M.get(name, start if start is not None else 0.02)
    matched = search_knob(runner, windowed(scenario), begin, settings)
    row: dict[str, Any] = {"controller": name, "role": ROLES.get(name, ""),
                           "knob": knob_name(controller), "registry_knob_m": start,
                           "search_start_m": begin,
                           "margin_m": matched.margin_m, "search": matched.as_dict()}
    row["tracking"] = None if matched.margin_m is None else tracking(
        out / "tracking", scenario, name, matched.margin_m, tracking_runs, settings.seed,
        workers, warn)
    return row


def _ideal(scenario: Scenario, settings: SearchSettings, tracking_runs: int) -> dict[str, Any]:
    """The ideal matched by its exact P (quadrature), and the search's own answer beside it."""
    cut = windowed(scenario)  # the same P: min h of the whole run falls inside the window
    margin = ideal_margin_at_level(cut, settings.p_star, resolution_m=settings.resolution_m)
    check: MatchedKnob = search_knob(IdealRuns(), cut, margin, settings)
    seeds = campaign_seeds(scenario, tracking_runs, settings.seed)
    study = ideal_study(scenario, seeds, [margin])
    rmse, rmse_se = _mean_se(study.rmse_m[:, 0].tolist())
    window, window_se = _mean_se(study.window_rmse_m[:, 0].tolist())
    return {"controller": "ideal", "role": "belief-aware ideal (floor)", "knob": "m",
            "margin_m": margin,
            "exact_probability": float(ideal_probability(cut, [margin], directions=180,
                                                         radii=81)[0]),  # as the margin
            "search": check.as_dict(),
            "tracking": {"runs": len(seeds), "rmse_m": rmse, "rmse_se_m": rmse_se,
                         "window_rmse_m": window, "window_rmse_se_m": window_se, "failed": 0,
                         "violations": int(study.violated.sum()), "min_h_after_window": 0,
                         "seeds": [int(s) for s in seeds],
                         "rmse_runs": study.rmse_m[:, 0].tolist(),
                         "min_h_runs": study.min_h_m[:, 0].tolist(),
                         "tv_u_window_runs": None, "campaign": None}}


def matched_study(out: str | Path, scenario: Scenario,
                  designs: Sequence[str] = MATCHED_DESIGNS, *,
                  settings: SearchSettings | None = None,
                  tracking_runs: int = TRACKING_RUNS, workers: int = 1,
                  warn: Callable[[str], None] = print,
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Every design matched at ``settings.p_star`` on ``scenario``, beside the ideal.

    Parameters
    ----------
    out : str or Path
        Folder of the study's campaigns (a rerun resumes and reuses them).
    scenario : Scenario
        The experiment (full length: the search cuts it itself).
    designs : sequence of str
        Safety-aware controllers (each must have a knob).
    settings : SearchSettings
        The level, the interval, the search's grid and run counts, the base seed.
    tracking_runs : int
        Full-length runs behind each tracking number.
    workers : int
        Local worker processes per campaign (1: in this process, every CPU on the physics).
    warn, progress : callable
        Campaign warnings; a line per design as it starts.

    Returns
    -------
    dict
        ``rows`` (the ideal first, then the designs in order, each with its search and its
        tracking), ``ratios`` filled in, and what it rests on (scenario, settings, window,
        seeds, code).

    """
    out, settings = Path(out), settings or SearchSettings()
    rows = [_ideal(scenario, settings, tracking_runs)]
    for name in designs:
        if progress is not None:
            progress(name)
        rows.append(_design(out, scenario, name, settings, tracking_runs, workers, warn))
    ideal = rows[0]["tracking"]
    for row in rows:
        t = row["tracking"]
        row["ratio_to_ideal"] = (None if t is None or ideal is None or not ideal["rmse_m"]
                                 or t["rmse_m"] is None else t["rmse_m"] / ideal["rmse_m"])
    return {"scenario": scenario.to_dict(), "settings": dataclasses.asdict(settings),
            "safety_window_s": safety_window(scenario), "tracking_runs": tracking_runs,
            "seeds": {"blocks": [settings.seed + b for b in range(settings.max_blocks)],
                      "search": settings.seed + SEARCH_SEED_OFFSET, "tracking": settings.seed},
            "rows": rows, "code": code_pin()}
