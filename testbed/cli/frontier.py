"""``python -m testbed frontier``: the matched-safety sweep from the command line."""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from testbed.cli.arguments import (
    controllers_option,
    examples,
    positive_int,
    scenario_options,
    seed_int,
)
from testbed.errors import TestbedError
from testbed.scenarios import resolve_scenario
from testbed.study import fmt
from testbed.study.frontier.store import FRONTIER_MD, write_frontier
from testbed.study.frontier.sweep import FRONTIER_CONTROLLERS, available, run_frontier

#: Seeds per knob value of a frontier point by default.
POINT_RUNS = 100


def add_command(subparsers: Any) -> None:
    """The ``frontier`` subcommand (scenario options as every scenario command has them)."""
    fr = subparsers.add_parser(
        "frontier", help="matched safety: sweep each safety knob on the same seeds; RMSE "
        "against violation rate, beside the belief-aware ideal",
        epilog=examples("frontier --scenario paper --runs 200 --out out/frontier",
                        "frontier --scenario paper --grid mu_cbf=0.015,0.0175 --out out/f1",
                        "frontier --scenario paper --controllers mu_cbf,dsa_mu "
                        "--grid d_m=0.01,0.02 --out out/f2"))
    scenario_options(fr)
    controllers_option(fr, "comma-separated safety-aware names (default: the controllers a "
                       "--grid NAME=... names, else every built one of "
                       + ", ".join(FRONTIER_CONTROLLERS) + ")")
    fr.add_argument("--runs", type=positive_int, default=POINT_RUNS,
                    help=f"seeds per knob value (default {POINT_RUNS})")
    fr.add_argument("--seed", type=seed_int, default=0, help="campaign seed (default 0)")
    fr.add_argument("--grid", action="append", default=[], metavar="KNOB=M1,M2,...",
                    help="knob values [m] per knob (h_act, d_m, m) or per controller, e.g. "
                    "--grid d_m=0,0.01,0.02 --grid mpc=0.015,0.02")
    fr.add_argument("--out", type=Path, default=Path("out/frontier"), help="output directory")
    fr.add_argument("--workers", type=positive_int, default=None,
                    help="worker processes of each point's campaign (default: every CPU); "
                    "points are stored under OUT/points/ and a rerun resumes them")
    fr.add_argument("--no-progress", action="store_true", help="no progress lines")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``frontier`` if that is the command; None otherwise."""
    return _run(args) if args.command == "frontier" else None


def _grids(items: Sequence[str], names: Sequence[str]) -> dict[str, tuple[float, ...]]:
    from controllers.knobs import parse_margin

    out = {}
    for item in items:
        key, sep, values = item.partition("=")
        try:
            if not sep or key not in ("h_act", "d_m", "m", *names):
                raise ValueError
            out[key] = tuple(parse_margin(v, f"--grid {key}") for v in values.split(","))
        except ValueError as exc:  # a ControllerError is a ValueError: say which value
            detail = f" ({exc})" if str(exc) else ""
            raise TestbedError(f"--grid needs KEY=M1,M2,... with KEY a knob (h_act, d_m, m) or "
                               f"one of the controllers ({', '.join(names)}) and values in "
                               f"metres, got {item!r}{detail}") from None
    return out


def swept(names: Sequence[str], grids: dict[str, tuple[float, ...]], *,
          asked: bool) -> list[str]:
    """The controllers to sweep: those ``--grid NAME=...`` names, unless ``--controllers`` asked.

    A grid per knob (``d_m=...``) names no controller, so it leaves every one of ``names``.
    """
    named = [n for n in names if n in grids]
    return list(names) if asked or not named else named


def check_grids(names: Sequence[str], grids: dict[str, tuple[float, ...]]) -> int:
    """Every controller's grid values by its own knob's rule, before the sweep starts.

    Returns the number of points the sweep will run (knob values over every controller).

    Raises
    ------
    ControllerError
        For a controller without a knob, or a value its knob refuses (``h_act=0``).

    """
    from controllers.knobs import check_margin, knob_name
    from controllers.registry import make_controller
    from testbed.errors import ControllerError
    from testbed.study.frontier.sweep import DEFAULT_GRIDS

    points = 0
    for name in names:
        knob = knob_name(make_controller(name))
        if knob is None:
            raise ControllerError(f"{name} has no safety knob; the frontier compares "
                                  "safety-aware controllers only")
        for value in grids.get(name, grids.get(knob, DEFAULT_GRIDS[knob])):
            check_margin(value, knob, f"--grid for {name}")
            points += 1
    return points


def _run(args: argparse.Namespace) -> int:
    scenario = resolve_scenario(args.scenario, args.scenario_file, args.set)
    names = available(FRONTIER_CONTROLLERS) if args.controllers is None else [
        n.strip() for n in args.controllers.split(",") if n.strip()]
    grids = _grids(args.grid, names)
    names = swept(names, grids, asked=args.controllers is not None)
    total = check_grids(names, grids)  # every value by its controller's knob, before any run
    start, done = time.perf_counter(), [0]

    def progress(name: str, p: Any) -> None:
        done[0] += 1
        if not args.no_progress:
            print(f"{name} at {p.margin_m * 1e3:.1f} mm: violations {p.violated + p.failed}/"
                  f"{p.runs}, RMSE {fmt.number(p.rmse_m, 1e3, 4)} mm ("
                  f"{fmt.eta(done[0], total, time.perf_counter() - start)})", flush=True)

    frontier = run_frontier(scenario, names, args.runs, seed=args.seed, grids=grids,
                            on_point=progress, out=args.out, workers=args.workers,
                            progress=not args.no_progress)
    write_frontier(frontier, args.out)
    print((args.out / FRONTIER_MD).read_text())
    print(f"written: {args.out}/frontier.json, frontier.md, frontier.png, frontier.svg")
    return 0
