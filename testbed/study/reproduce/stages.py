"""The stages of ``reproduce`` beside the comparison: matched safety, the searches, the map.

``matched``: the decisive study the report leads with
(:func:`testbed.study.frontier.matched.study.matched_study`). Every design of
:data:`testbed.study.frontier.matched.study.MATCHED_DESIGNS` that can be built (or those among
``--controllers``) is matched at P(violation) <= ``--level`` by the sequential search, its
tracking measured on ``--tracking-runs`` full-length seeds, beside the belief-aware ideal;
every point is a stored campaign under ``OUT/matched/campaigns/`` (a rerun into the same
report resumes and reuses them). ``--quick``: the same study at smoke size, four designs
(:data:`~testbed.study.reproduce.reproduction.QUICK_SEARCH`, ``QUICK_DESIGNS``).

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
import sys
from pathlib import Path

from testbed.errors import ReproduceError
from testbed.scenarios.names import plain_name
from testbed.study import fmt
from testbed.study.falsify.search import falsify
from testbed.study.falsify.store import write_falsify
from testbed.study.frontier.matched.figure import figure as matched_figure
from testbed.study.frontier.matched.files import write as write_matched
from testbed.study.frontier.matched.records import SearchSettings
from testbed.study.frontier.matched.study import MATCHED_DESIGNS, matched_study
from testbed.study.frontier.sweep import available
from testbed.study.reproduce.reproduction import (
    FIGURES,
    MATCHED,
    QUICK_DESIGNS,
    QUICK_SEARCH,
    QUICK_TRACKING_RUNS,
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
        folder = cfg.out / FALSIFICATION / plain_name(name)
        rep.falsification.append(write_falsify(result, folder))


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


def matched_stage(rep: Reproduction) -> None:
    """Match every design, write ``OUT/matched/`` and keep the data and the figure in ``rep``."""
    cfg = rep.config
    names = available([n for n in (QUICK_DESIGNS if cfg.quick else MATCHED_DESIGNS)
                       if not cfg.controllers or n in cfg.controllers])
    if not names:
        return
    quick = QUICK_SEARCH if cfg.quick else {}
    settings = SearchSettings(p_star=cfg.level, seed=cfg.seed,
                              **{"block_runs": cfg.block_runs, **quick})
    tracking = min(cfg.tracking_runs, QUICK_TRACKING_RUNS) if cfg.quick else cfg.tracking_runs
    progress = fmt.countdown(len(names), lambda line: print(
        f"[reproduce] {line}", file=sys.stderr, flush=True)) if cfg.progress else None
    data = matched_study(cfg.out / MATCHED / "campaigns", rep.scenario, names,
                         settings=settings, tracking_runs=tracking, progress=progress,
                         warn=lambda message: print(message, file=sys.stderr))
    paths = write_matched(data, cfg.out / MATCHED)
    rep.matched = json.loads(paths["matched.json"].read_text())
    rep.figures = {"matched_safety": matched_figure(rep.matched,
                                                    cfg.out / FIGURES / "matched_safety.png"),
                   **rep.figures}


def theorems_stage(rep: Reproduction) -> None:
    """The paper's guarantees in physics, into ``rep.theorems`` (the ledger's theorem lines).

    - Theorem 1: each DSA-mu design of the matched study at its matched knob: the practical
      margin beside the tracking runs' min h, the search's estimate of P(min h < 0) there, and
      the falsifier's worst (``falsification`` stage; at the registry knob, outside the box:
      it searches the belief error);
    - Theorem 2: the noise-free obstacle-window chattering of every matched design, the
      cascades included, at its matched knob;
    - Corollary 1: the L1 bound on the error beside the response to the disturbance alone.
    """
    from testbed.study.theorems.margin import theorem1_margin
    from testbed.study.theorems.reading import DSA_DESIGNS
    from testbed.study.theorems.record import (
        falsifier_worst,
        margin_row,
        theorems_record,
        tracking_row,
    )
    from testbed.study.theorems.runs import chattering_runs, disturbance_response
    from testbed.study.theorems.tracking_bound import tracking_bound

    rows = {r["controller"]: r for r in (rep.matched or {}).get("rows", [])}
    dsa = [n for n in rows if n in DSA_DESIGNS and rows[n].get("margin_m") is not None]
    margins, tracking = [], []
    for name in dsa:
        row = rows[name]
        point = row["search"].get("point") or {}
        worst = falsifier_worst(rep.falsification, name)
        margins.append(margin_row(
            theorem1_margin(name, rep.scenario, activation_m=row["margin_m"]),
            f"{rep.scenario.name}, matched knob", min_h=row["tracking"]["min_h_runs"],
            estimate=point.get("estimate"), falsified_inside_m=worst["inside_m"],
            falsified_outside_m=worst["outside_m"]))
        tracking.append(tracking_row(tracking_bound(name, rep.scenario),
                                     disturbance_response(rep.scenario, name)))
    knobs = {n: r.get("margin_m") for n, r in rows.items() if n != "ideal"}
    chatter = chattering_runs(rep.scenario, list(knobs), margins=knobs,
                              seed=rep.config.seed) if knobs else None
    rep.theorems = theorems_record(margins, chatter, tracking)
