"""``python -m testbed matched``: every design at P(violation) <= p*, against the ideal."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from testbed.cli.arguments import (
    controllers_option,
    examples,
    positive_int,
    probability,
    resolve,
    scenario_options,
    seed_int,
)
from testbed.study.fmt import countdown


def _millimetres(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"a length > 0 in mm, got {text!r}")
    return value * 1e-3


def add_command(subparsers: Any) -> None:
    """Add ``matched`` to an ``argparse`` subparsers object."""
    from testbed.study.frontier.matched.records import P_STAR, SearchSettings
    from testbed.study.frontier.matched.study import MATCHED_DESIGNS, TRACKING_RUNS

    d = SearchSettings()
    ma = subparsers.add_parser(
        "matched", help="matched safety at a stated violation level: each design's smallest "
        "knob with P(min h < 0) <= p* (sequential search, importance sampling), its RMSE, "
        "and the ratio to the belief-aware ideal",
        epilog=examples("matched --scenario paper --out out/matched",
                        "matched --scenario paper --controllers dsa_mu_task,mu_cbf_aw --level "
                        "0.01 --out out/matched_1e-2",
                        "compare --scenario paper --matched out/matched"))
    scenario_options(ma)
    controllers_option(ma, "comma-separated safety-aware designs (default: the decisive set)",
                       default=",".join(MATCHED_DESIGNS))
    ma.add_argument("--level", type=probability, default=P_STAR,
                    help=f"the violation level p* (default {P_STAR:g})")
    ma.add_argument("--confidence", type=probability, default=d.confidence,
                    help=f"confidence level of every interval (default {d.confidence:g})")
    ma.add_argument("--resolution-mm", type=_millimetres, default=d.resolution_m,
                    help=f"knob grid step [mm] (default {d.resolution_m * 1e3:g})")
    ma.add_argument("--block-runs", type=positive_int, default=d.block_runs,
                    help=f"runs per block of an estimate (default {d.block_runs})")
    ma.add_argument("--max-blocks", type=positive_int, default=d.max_blocks,
                    help=f"most blocks per knob value (default {d.max_blocks})")
    ma.add_argument("--search-runs", type=positive_int, default=d.search_runs,
                    help=f"runs per cross-entropy iteration (default {d.search_runs})")
    ma.add_argument("--tracking-runs", type=positive_int, default=TRACKING_RUNS,
                    help=f"full-length runs behind each RMSE (default {TRACKING_RUNS})")
    ma.add_argument("--seed", type=seed_int, default=0, help="base campaign seed (default 0)")
    ma.add_argument("--out", type=Path, required=True,
                    help="folder of matched.json/.md/.png and of its campaigns (resumable)")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``matched``; None for any other command."""
    if args.command != "matched":
        return None
    from controllers.registry import resolve_controller
    from testbed.study.frontier.matched.files import write
    from testbed.study.frontier.matched.records import SearchSettings
    from testbed.study.frontier.matched.study import matched_study
    from testbed.study.frontier.matched.tables import answer

    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    for name in names:
        resolve_controller(name)  # an unknown name fails before anything runs
    scenario = resolve(args)
    settings = SearchSettings(p_star=args.level, confidence=args.confidence,
                              resolution_m=args.resolution_mm,
                              step_m=max(args.resolution_mm, SearchSettings().step_m),
                              block_runs=args.block_runs, max_blocks=args.max_blocks,
                              search_runs=args.search_runs, seed=args.seed)
    progress = countdown(len(names), lambda line: print(line, flush=True))
    data = matched_study(args.out / "campaigns", scenario, names, settings=settings,
                         tracking_runs=args.tracking_runs, progress=progress)
    paths = write(data, args.out)
    print(answer(data))
    print(f"written: {paths['matched.md']}")
    return 0
