"""``python -m testbed reproduce``: the options of :mod:`testbed.study.reproduce.pipeline`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from testbed.cli.arguments import (
    controllers_option,
    examples,
    parse_size,
    positive_float,
    positive_int,
    probability,
)
from testbed.errors import ReproduceError
from testbed.study.reproduce.pipeline import reproduce
from testbed.study.reproduce.reproduction import (
    DEFAULT_FALSIFY_BUDGET,
    DEFAULT_RUNS,
    QUICK_DURATION_S,
    QUICK_MC_RUNS,
    ReproduceConfig,
)


def add_command(subparsers: Any) -> None:
    """Add ``reproduce`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "reproduce", help="the whole study and its report (index.html, README.md)",
        epilog=examples("reproduce --out report/",
                        "reproduce --quick --out out/quick   # a smoke run of every stage",
                        "reproduce --quick --controllers dsa_mu,mu_cbf --out out/q2",
                        "reproduce --runs 1000 --out report1000/"))
    p.add_argument("--out", type=Path, default=Path("report"),
                   help="report directory (default report/)")
    p.add_argument("--runs", type=positive_int, default=DEFAULT_RUNS,
                   help=f"Monte Carlo runs per controller (default {DEFAULT_RUNS})")
    p.add_argument("--level", type=probability, default=ReproduceConfig.level,
                   help=f"violation level p* of matched safety (default "
                   f"{ReproduceConfig.level:g})")
    p.add_argument("--block-runs", type=positive_int, default=ReproduceConfig.block_runs,
                   help=f"runs per block of the matched study's estimates (default "
                   f"{ReproduceConfig.block_runs})")
    p.add_argument("--tracking-runs", type=positive_int, default=ReproduceConfig.tracking_runs,
                   help=f"full-length runs behind each matched RMSE (default "
                   f"{ReproduceConfig.tracking_runs})")
    p.add_argument("--falsify-budget", type=positive_int, default=DEFAULT_FALSIFY_BUDGET,
                   help=f"simulations of each falsification search (default "
                   f"{DEFAULT_FALSIFY_BUDGET}; docs/falsification.md)")
    p.add_argument("--regimes-from", type=Path, default=None, metavar="DIR",
                   help="a stored regime sweep whose regime map the report shows (default: "
                   "docs/regimes/ of the repository, when present)")
    p.add_argument("--quick", action="store_true",
                   help=f"small and fast: {QUICK_DURATION_S} s runs, at most {QUICK_MC_RUNS} Monte "
                   "Carlo runs, a smoke-size matched study, 160x120 videos at 10 fps")
    p.add_argument("--fps", type=positive_float, default=None,
                   help="video frame rate [1/s] (default 30, quick 10)")
    p.add_argument("--size", type=parse_size, default=None, metavar="WxH",
                   help="video panel size [px] (default 640x480, quick 160x120)")
    p.add_argument("--seed", type=int, default=0, help="run and campaign seed (default 0)")
    controllers_option(p, "comma-separated names (default: the study's, "
                       "testbed.study.compare.study.STUDY_CONTROLLERS)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="Monte Carlo process-pool size (>= 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress output")


def config_from_args(args: argparse.Namespace) -> ReproduceConfig:
    """The :class:`ReproduceConfig` of parsed ``reproduce`` arguments."""
    if args.seed < 0:
        raise ReproduceError(f"--seed must be a non-negative integer, got {args.seed}")
    names = None if args.controllers is None else tuple(
        n.strip() for n in args.controllers.split(",") if n.strip())
    return ReproduceConfig(out=args.out, runs=args.runs, quick=args.quick, fps=args.fps,
                           size=args.size, seed=args.seed, controllers=names,
                           workers=args.workers, progress=not args.no_progress,
                           level=args.level, block_runs=args.block_runs,
                           tracking_runs=args.tracking_runs, falsify_budget=args.falsify_budget,
                           regimes_from=args.regimes_from)


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``args.command`` if it is ``reproduce``; None for any other command."""
    if args.command != "reproduce":
        return None
    config = config_from_args(args)
    rep = reproduce(config)
    print("wall time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in rep.stages_s.items()))
    print(f"written: {config.out / 'index.html'}, {config.out / 'README.md'}")
    return 0
