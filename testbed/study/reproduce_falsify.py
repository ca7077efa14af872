"""The ``falsification`` stage of ``reproduce``: the worst case each safety-aware design can meet.

For every design of the study among :data:`FALSIFIED` the stage runs
:func:`testbed.study.falsify.falsify` on ``paper`` (CMA-ES over the uncertainty box,
``--falsify-budget`` simulations, seeded by ``--seed``, with the Monte Carlo of as many runs
and the mapped mu worst case), writes each search under ``OUT/falsification/NAME/`` (its
``worst.toml`` replays with ``run --scenario-file``) and keeps the results for the report's
table, where each worst min h stands beside the comparison's ``--runs``-run Monte Carlo minimum.
``--quick``: :data:`QUICK_BUDGET` simulations each.
"""

from __future__ import annotations

from testbed.study.falsify import falsify
from testbed.study.falsify_files import write_falsify
from testbed.study.reproduction import Reproduction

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
