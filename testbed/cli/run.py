"""``list``, ``run`` and ``show``: what exists, one seeded run per controller, one scenario."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from testbed.cli.arguments import resolve, scenario_options, seed_int
from testbed.cli.regimes import force_option, gate
from testbed.errors import TestbedError


def add_command(subparsers: Any) -> None:
    """Add ``list``, ``run`` and ``show`` to an ``argparse`` subparsers object."""
    subparsers.add_parser("list", help="show the scenarios and controllers")
    run = subparsers.add_parser("run",
                                help="run controller(s) on a scenario and print the metrics")
    scenario_options(run)
    run.add_argument(
        "--controller", required=True,
        help="registered name, path to NAME.npz, a comma-separated list, or 'all'",
    )
    run.add_argument("--seed", type=seed_int, default=0, help="realization seed (default 0)")
    run.add_argument("--margin", type=float, default=None, metavar="M",
                     help="the controller's safety knob [m]: h_act of a safety signal, d_m of a "
                     "CBF filter or MPC (controllers/knobs.py)")
    run.add_argument("--out", type=Path, default=None, help="directory for metrics.json")
    run.add_argument("--video", type=Path, default=None, help="write an mp4 of the run here")
    force_option(run)
    show = subparsers.add_parser("show", help="print the fully resolved scenario")
    scenario_options(show)
    show.add_argument("--json", action="store_true", help="as JSON (Scenario.to_dict())")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``list``, ``run`` or ``show``; None for any other command."""
    if args.command == "list":
        return _list()
    if args.command == "run":
        return _run(args)
    if args.command == "show":
        return _show(args)
    return None


def _list() -> int:
    from controllers.regime_store import regime_names
    from controllers.registry import SYNTHESIZED_DIR, controller_names
    from testbed.scenarios import SCENARIOS

    print("scenarios:")
    for name in SCENARIOS.names(None):  # the study set, then the regimes (docs/regimes.md)
        print(f"  {name:17s} {SCENARIOS.get(name).description}")
    print("controllers:")
    for name in controller_names():
        print(f"  {name}")
    print("controllers of other regimes (docs/regimes.md):")
    for name in regime_names(SYNTHESIZED_DIR):
        print(f"  {name}")
    return 0


def _with_knob(controller: Any, margin: float | None) -> Any:
    from controllers.knobs import with_margin

    return controller if margin is None else with_margin(controller, margin)


def _run(args: argparse.Namespace) -> int:
    from controllers.registry import make_controller
    from testbed.runner import simulate
    from testbed.study.fmt import metrics_table

    scenario = resolve(args)
    names = gate(scenario, "all" if args.controller == "all" else args.controller.split(","),
                 args.force)
    controllers = [_with_knob(make_controller(n.strip()), args.margin)
                   for n in names]  # fail before running anything
    if args.video is not None and len(controllers) != 1:
        raise TestbedError("--video needs exactly one controller")
    video_failed = False
    rows = []
    for name, controller in zip(names, controllers, strict=True):
        result = simulate(scenario, controller, args.seed)
        rows.append(result.metrics)
        if args.out is not None:  # the metrics are on disk before any video is attempted
            out = args.out if len(controllers) == 1 else args.out / name.strip()
            out.mkdir(parents=True, exist_ok=True)
            (out / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")
    if args.video is not None:
        from testbed.media.render import record_run

        try:  # the same seeded run again, rendered (the metrics above are kept either way)
            record_run(scenario, _with_knob(make_controller(names[0].strip()), args.margin),
                       args.seed, args.video)
            print(f"video: {args.video}")
        except (TestbedError, OSError, RuntimeError) as exc:  # RuntimeError: FFmpeg's own
            print(f"error: video not written: {str(exc).splitlines()[0]}", file=sys.stderr)
            video_failed = True
    print(f"scenario {scenario.name}, seed {args.seed}")
    print(metrics_table(rows))
    for row in rows:
        if row["diverged"]:
            print(f"{row['controller']}: run failed: {row['failure']}")
    if args.out is not None:
        print(f"metrics written under {args.out}")
    return 1 if video_failed else 0


def _show(args: argparse.Namespace) -> int:
    scenario = resolve(args)
    if args.json:
        print(json.dumps(scenario.to_dict(), indent=2))
        return 0
    for key, value in scenario.to_dict().items():
        print(f"{key}: {value}")
    print(f"obstacle centre (true): {scenario.obstacle_centre}")
    return 0
