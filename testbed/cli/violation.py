"""``python -m testbed violation``: P(min h < 0) of a controller at a knob, with its interval."""

from __future__ import annotations

import argparse
import json
import math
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
from testbed.errors import TestbedError


def _level(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"a confidence level in (0, 1), got {text!r}")
    return value


def add_command(subparsers: Any) -> None:
    """Add ``violation`` to an ``argparse`` subparsers object."""
    from testbed.study.frontier.violation import METHODS

    vi = subparsers.add_parser(
        "violation", help="the violation probability of a controller at its knob, with its "
        "interval (importance sampling of the obstacle belief error, or plain Monte Carlo)",
        epilog=examples("violation --controllers dsa_mu_task@0.0225 --scenario paper",
                        "violation --controllers mu_cbf --scenario paper --method plain "
                        "--runs 1000 --out out/violation"))
    scenario_options(vi)
    controllers_option(vi, "one name, or NAME@M for a knob value [m]", required=True,
                       dest="controller")
    vi.add_argument("--runs", type=positive_int, default=600,
                    help="runs of the estimate (default 600)")
    vi.add_argument("--search-runs", type=positive_int, default=300,
                    help="runs of each cross-entropy step (default 300)")
    vi.add_argument("--method", default="importance",
                    help=f"{' or '.join(METHODS)} (default importance)")
    vi.add_argument("--level", type=_level, default=0.95,
                    help="confidence level of the interval (default 0.95)")
    vi.add_argument("--seed", type=seed_int, default=0,
                    help="campaign seed of the runs (the search uses seed + 1; default 0)")
    vi.add_argument("--out", type=Path, default=None, help="write violation.json here")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``violation``; None for any other command."""
    if args.command != "violation":
        return None
    from controllers.registry import resolve_controller
    from testbed.study.frontier.violation import violation_probability

    resolve_controller(args.controller)  # an unknown name fails before anything runs
    scenario = resolve(args)
    if args.runs < 2 or args.search_runs < 20:
        raise TestbedError(f"need --runs >= 2 and --search-runs >= 20, got {args.runs} and "
                           f"{args.search_runs}")
    record = violation_probability(scenario, args.controller, runs=args.runs,
                                   search_runs=args.search_runs, seed=args.seed,
                                   level=args.level, method=args.method)
    e = record["estimate"]
    bound = "no interval: the proposal saw no violation" if math.isnan(e["upper"]) else (
        f"[{e['lower']:.3g}, {e['upper']:.3g}] at {100 * e['level']:g} %")
    print(f"{args.controller} on {scenario.name}: P(min h < 0) = {e['probability']:.3g} "
          f"{bound}; {e['method']}, {e['runs']} runs, {e['violations']} violating"
          + (f", effective {e['effective_runs']:.0f}" if e["method"] == "importance" else ""))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        text = json.dumps(record, indent=2, allow_nan=False, default=str)
        (args.out / "violation.json").write_text(text + "\n")
        print(f"written: {args.out / 'violation.json'}")
    return 0
