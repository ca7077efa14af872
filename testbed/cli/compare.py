"""``python -m testbed compare``: the Sec. V study, Tables II, IV, V and the claims ledger."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from testbed.cli.arguments import (
    controllers_option,
    examples,
    positive_int,
    resolve,
    scenario_options,
    seed_int,
)
from testbed.cli.regimes import force_option, gate


def add_command(subparsers: Any) -> None:
    """Add ``compare`` to an ``argparse`` subparsers object."""
    from testbed.study.compare.study import MONTE_CARLO_RUNS, STUDY_CONTROLLERS

    cmp = subparsers.add_parser(
        "compare", help="the Sec. V study: Tables II, IV, V and the claims ledger",
        epilog=examples("compare --scenario paper --runs 20 --out out/compare",
                        "compare --scenario paper --runs 1000 --out out/compare1000",
                        "compare --scenario paper --controllers mu,dsa_mu,mine/K.mat --runs 20",
                        "compare --scenario paper --matched out/matched   # ledger at matched "
                        "safety"))
    scenario_options(cmp)
    controllers_option(cmp, "comma-separated names (default: " + ",".join(STUDY_CONTROLLERS)
                       + ")")
    cmp.add_argument("--runs", type=positive_int, default=MONTE_CARLO_RUNS,
                     help=f"Monte Carlo runs per controller (default {MONTE_CARLO_RUNS}, as "
                     "reproduce; the paper's 1000)")
    cmp.add_argument("--seed", type=seed_int, default=0,
                     help="run and campaign seed (default 0)")
    cmp.add_argument("--out", type=Path, default=Path("out/compare"), help="output directory")
    cmp.add_argument("--workers", type=positive_int, default=None, help="process-pool size")
    cmp.add_argument("--matched", type=Path, default=None, metavar="DIR",
                     help="a matched-safety study of the same scenario (DIR/matched.json of "
                     "`matched`): the ledger then judges the claims at matched safety")
    cmp.add_argument("--no-progress", action="store_true", help="no progress bar")
    force_option(cmp)


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``compare``; None for any other command."""
    if args.command != "compare":
        return None
    from testbed.study.compare.study import STUDY_CONTROLLERS, run_study
    from testbed.study.fmt import VERDICTS
    from testbed.study.frontier.matched.files import read

    scenario = resolve(args)
    names = STUDY_CONTROLLERS if args.controllers is None else tuple(
        n.strip() for n in args.controllers.split(",") if n.strip())
    names = tuple(gate(scenario, names, args.force))
    matched = None if args.matched is None else read(args.matched, scenario)
    result = run_study(scenario, names, args.out, runs=args.runs, seed=args.seed,
                       workers=args.workers, progress=not args.no_progress, matched=matched)
    verdicts = [e["verdict"] for e in result["ledger"]]
    print(f"scenario {scenario.name}: {len(verdicts)} claims, "
          + ", ".join(f"{v} {verdicts.count(v)}" for v in VERDICTS))
    print(f"written: {args.out / 'comparison.md'}, {args.out / 'comparison.json'} "
          f"({result['wall_s']['total_s']:.0f} s)")
    return 0
