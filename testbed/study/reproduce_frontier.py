"""The ``frontier`` stage of ``reproduce``: the matched-safety sweep the report leads with.

Every safety-aware design of the study (:data:`testbed.study.frontier.FRONTIER_CONTROLLERS`
that can be built, or those among ``--controllers``) is swept over its knob values of
:data:`testbed.study.frontier.PAPER_GRIDS` on ``--frontier-runs`` campaign seeds, each point a
stored campaign under ``OUT/frontier/points/`` (a rerun into the same report resumes and reuses
them). ``--quick``: in memory, at most :data:`~testbed.study.reproduction.QUICK_FRONTIER_RUNS`
seeds, one knob value per design (the middle of its grid).
"""

from __future__ import annotations

from testbed.study.frontier import FRONTIER_CONTROLLERS, PAPER_GRIDS, available, run_frontier
from testbed.study.frontier_files import figure, write_frontier
from testbed.study.reproduction import FIGURES, FRONTIER, QUICK_FRONTIER_RUNS, Reproduction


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
