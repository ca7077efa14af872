"""``python -m testbed falsify``: search the uncertainty box for a controller's worst case."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from testbed.cli.arguments import controllers_option, examples, scenario_options, seed_int
from testbed.errors import TestbedError
from testbed.runner.regime import regime_gate
from testbed.scenarios import resolve_scenario
from testbed.study.falsify.search import OBJECTIVES, OPTIMIZERS, check_arguments
from testbed.study.falsify.space import (
    BELIEF_SIGMAS,
    DISTURBANCE_SCALE_RANGE,
    PHASE_RANGE_RAD,
    SearchSpace,
)


def add_command(subparsers: Any) -> None:
    """The ``falsify`` subcommand (scenario options as every scenario command has them)."""
    fa = subparsers.add_parser(
        "falsify", help="search the scenario's uncertainty box (masses, inertias, obstacle "
        "belief, disturbance) for a controller's worst case; write it as a replayable TOML",
        epilog=examples("falsify --controllers dsa_mu --scenario paper --budget 300 "
                        "--out out/falsify/dsa_mu",
                        "falsify --controllers mu_cbf@0.02 --scenario paper --budget 60 "
                        "--no-compare --out out/falsify/mu_cbf",
                        "run --scenario-file out/falsify/dsa_mu/worst.toml --controllers dsa_mu"))
    scenario_options(fa)
    controllers_option(fa, "one registered name, NAME@M or controller file", required=True,
                       dest="controller")
    fa.add_argument("--budget", type=int, required=True, help="simulations of the search")
    fa.add_argument("--objective", default="min_h",
                    help=f"what to make worst: {', '.join(OBJECTIVES)} (default min_h)")
    fa.add_argument("--optimizer", default="cma",
                    help=f"{' or '.join(OPTIMIZERS)}: CMA-ES or differential evolution "
                    "(default cma)")
    fa.add_argument("--seed", type=seed_int, default=0,
                    help="optimizer and Monte Carlo campaign seed (default 0)")
    fa.add_argument("--noise-seed", type=seed_int, default=0,
                    help="realization seed every candidate runs with: the sensor noise, held "
                    "fixed (default 0, the run command's default)")
    fa.add_argument("--belief-sigmas", type=float, default=BELIEF_SIGMAS,
                    help="bound of the obstacle belief error per axis, in std of the "
                    f"scenario's belief error (default {BELIEF_SIGMAS:g})")
    fa.add_argument("--disturbance-scale", default=",".join(map(str, DISTURBANCE_SCALE_RANGE)),
                    metavar="LOW,HIGH", help="range of the disturbance amplitude factor "
                    "(default 0.8,1.2)")
    fa.add_argument("--phase-range", type=float, default=PHASE_RANGE_RAD, metavar="RAD",
                    help="half-range of the disturbance phase shifts [rad] (default pi)")
    fa.add_argument("--no-compare", action="store_true",
                    help="skip the Monte Carlo at equal simulation count")
    fa.add_argument("--no-mu", action="store_true",
                    help="skip the certified design's mu worst-case Delta")
    fa.add_argument("--out", type=Path, default=Path("out/falsify"), help="output directory")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``falsify`` if that is the command; None otherwise."""
    return _run(args) if args.command == "falsify" else None


def _pair(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError
    except ValueError:
        raise TestbedError(f"--disturbance-scale needs LOW,HIGH (two numbers), got {text!r}"
                           ) from None
    return lo, hi


def _run(args: argparse.Namespace) -> int:
    from controllers.registry import check_knob
    from testbed.study.falsify.search import falsify
    from testbed.study.falsify.store import FALSIFY_MD, write_falsify

    check_arguments(args.budget, args.objective, args.optimizer)  # before any work
    check_knob(args.controller)  # NAME@M by the knobs' one rule, before any work
    scenario = resolve_scenario(args.scenario, args.scenario_file, args.set)
    # the scenario's regime's own design, as ``run`` picks it (so the replay runs the same one)
    (controller,), _ = regime_gate(scenario, [args.controller])
    space = SearchSpace.of(scenario, belief_sigmas=args.belief_sigmas,
                           disturbance_scale=_pair(args.disturbance_scale),
                           phase_range_rad=args.phase_range, noise_seed=args.noise_seed)
    result = falsify(scenario, controller, budget=args.budget, objective=args.objective,
                     optimizer=args.optimizer, seed=args.seed, space=space,
                     compare=not args.no_compare, mu=not args.no_mu)
    data = write_falsify(result, args.out)
    print((args.out / FALSIFY_MD).read_text())
    print(f"written: {args.out}/worst.toml, falsify.json, trace.csv, convergence.png, "
          f"falsify.md ({data['wall_s']['total_s']:.0f} s)")
    return 0
