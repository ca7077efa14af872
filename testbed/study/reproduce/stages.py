"""The stages of ``reproduce`` beside the comparison: the sweep, the searches, the regime map.

``frontier``: the matched-safety sweep the report leads with. Every safety-aware design of the
study (:data:`testbed.study.frontier.sweep.FRONTIER_CONTROLLERS` that can be built, or those among
``--controllers``) is swept over its knob values of :data:`testbed.study.frontier.sweep.PAPER_GRIDS`
on ``--frontier-runs`` campaign seeds, each point a stored campaign under
``OUT/frontier/points/`` (a rerun into the same report resumes and reuses them). ``--quick``: in
memory, at most :data:`~testbed.study.reproduce.reproduction.QUICK_FRONTIER_RUNS` seeds, one knob
value per design (the middle of its grid).

``falsification``: for every design of the study among :data:`FALSIFIED` the stage runs
:func:`testbed.study.falsify.search.falsify` on ``paper`` (CMA-ES over the uncertainty box,
``--falsify-budget`` simulations, seeded by ``--seed``, with the Monte Carlo of as many runs and
the mapped mu worst case), writes each search under ``OUT/falsification/NAME/`` (its
``worst.toml`` replays with ``run --scenario-file``) and keeps the results for the report's
table, where each worst min h stands beside the comparison's ``--runs``-run Monte Carlo minimum.
``--quick``: :data:`QUICK_BUDGET` simulations each.

The ``regimes`` stage reads the regime map of a stored regime sweep (``--regimes-from DIR``,
default the repository's ``docs/regimes/``), which ``reproduce`` does not re-run (a sweep over
four regimes takes longer than the whole reproduction); the report names its source.
"""

from __future__ import annotations

import json
from pathlib import Path

from testbed.errors import ReproduceError
from testbed.study.falsify.search import falsify
from testbed.study.falsify.store import write_falsify
from testbed.study.frontier.figure import figure
from testbed.study.frontier.store import write_frontier
from testbed.study.frontier.sweep import FRONTIER_CONTROLLERS, PAPER_GRIDS, available, run_frontier
from testbed.study.reproduce.reproduction import (
    FIGURES,
    FRONTIER,
    QUICK_FRONTIER_RUNS,
    Reproduction,
)

#: The designs the stage searches (those in the study).
FALSIFIED: tuple[str, ...] = ("mu_cbf", "mu_cbf_aw", "dsa_mu", "dsa_mu_task")
#: Simulations per design in ``--quick`` mode.
QUICK_BUDGET = 4
#: Subdirectory of the report.
FALSIFICATION = "falsification"


def falsification_stage(rep: Reproduction) -> None:
    """Search each design of :data:`FALSIFIED` in the study; results into ``rep``."""
    cfg = rep.config
    budget = min(cfg.falsify_budget, QUICK_BUDGET) if cfg.quick else cfg.falsify_budget
    rep.falsification = []
    for name in (n for n in FALSIFIED if n in rep.controllers):
        result = falsify(rep.scenario, name, budget=budget, seed=cfg.seed)
        rep.falsification.append(write_falsify(result, cfg.out / FALSIFICATION / name))


def campaign_minima(rep: Reproduction) -> dict[str, float]:
    """The comparison's Monte Carlo minimum of min h per controller [m] (completed runs)."""
    out: dict[str, float] = {}
    for row in rep.mc_rows:
        h = row.get("min_h_m")
        if h is not None and row.get("failure") is None:
            out[row["controller"]] = min(h, out.get(row["controller"], h))
    return out


def regime_map_stage(rep: Reproduction, default: Path) -> None:
    """The regime map of the stored sweep ``--regimes-from`` (default ``default``), if any.

    Raises
    ------
    ReproduceError
        ``--regimes-from`` names a folder without a ``sweep.json`` holding a regime map.

    """
    where = rep.config.regimes_from or default
    path = Path(where) / "sweep.json"
    if not path.is_file():
        if rep.config.regimes_from is not None:
            raise ReproduceError(f"--regimes-from {where}: no sweep.json there (run `python -m "
                                 "testbed sweep --regimes ... --out DIR`)")
        return
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))["regime_map"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ReproduceError(f"{path}: not a regime sweep with a regime_map ({exc})") from None
    rep.regime_map = {"source": str(path), "entries": entries}


def frontier_stage(rep: Reproduction) -> None:
    """Sweep, write ``OUT/frontier/`` and keep the data and the figure in ``rep``."""
    cfg = rep.config
    names = available([n for n in FRONTIER_CONTROLLERS
                       if not cfg.controllers or n in cfg.controllers])
    if not names:
        return
    if cfg.quick:
        grids = {n: (g[len(g) // 2],) for n, g in PAPER_GRIDS.items()}
        frontier = run_frontier(rep.scenario, names, min(cfg.frontier_runs, QUICK_FRONTIER_RUNS),
                                seed=cfg.seed, grids=grids)
    else:
        frontier = run_frontier(rep.scenario, names, cfg.frontier_runs, seed=cfg.seed,
                                grids=PAPER_GRIDS, out=cfg.out / FRONTIER, workers=cfg.workers,
                                progress=cfg.progress)
    rep.frontier, _ = write_frontier(frontier, cfg.out / FRONTIER)
    rep.figures = {"frontier": figure(rep.frontier, cfg.out / FIGURES / "frontier.png"),
                   **rep.figures}
