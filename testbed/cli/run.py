"""``list``, ``run``, ``show`` and ``stamp``: what exists, seeded runs, a scenario, stored designs.

``stamp`` ties stored designs' sidecars to their data: a stored LTI design loads only when its
sidecar's stamp matches its ``.npz``, its ``.plant.npz`` and its own content
(:mod:`controllers.lti.sidecar`). Synthesis stamps what it writes; ``stamp`` is for a design
written before stamps existed, by hand, or edited on purpose. Each design is loaded and checked
before it is stamped, so an invalid one is never blessed. ``stamp --check`` only verifies: one
line per design, exit status 1 if one would not load::

    python -m testbed stamp controllers/synthesized/          # every design below a folder
    python -m testbed stamp my/K.json                         # one design (or my/K.npz)
    python -m testbed stamp --check controllers/synthesized/
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from testbed.cli.arguments import (
    controllers_option,
    examples,
    margin_value,
    resolve,
    scenario_options,
    seed_int,
)
from testbed.cli.regimes import force_option, gate
from testbed.errors import ControllerError, TestbedError
from testbed.scenarios.names import plain_name


def add_command(subparsers: Any) -> None:
    """Add ``list``, ``run``, ``show`` and ``stamp`` to an ``argparse`` subparsers object."""
    subparsers.add_parser("list", help="show the scenarios and controllers (each with what it "
                          "is and its safety knob)", epilog=examples("list"))
    run = subparsers.add_parser(
        "run", help="run controller(s) on a scenario and print the metrics",
        epilog=examples("run --scenario nominal --controllers ctc --seed 3 --out out/ctc",
                        "run --scenario paper --controllers mu_cbf@0.015,mu_cbf@0.02",
                        "run --scenario paper_fast --set mass_scale=[1.2,1.2,1.2] "
                        "--controllers mu",
                        "run --scenario paper --controllers dsa_mu --trajectory out/run.csv",
                        "run --scenario paper --controllers dsa_mu --video out/dsa_mu.mp4")
        + "\n\n" + SAFETY_WORDS)
    scenario_options(run)
    controllers_option(run, "registered name, NAME@M (the safety knob at M metres), path to "
                       "NAME.npz, a comma-separated list, or 'all'", required=True)
    run.add_argument("--seed", type=seed_int, default=0, help="realization seed (default 0)")
    run.add_argument("--margin", type=margin_value, default=None, metavar="M",
                     help="the controller's safety knob [m]: h_act of a safety signal, d_m of a "
                     "CBF filter or MPC (controllers/knobs.py; default: each controller's own, "
                     "`list` shows it)")
    run.add_argument("--out", type=Path, default=None, help="directory for metrics.json")
    run.add_argument("--trajectory", type=Path, default=None, metavar="FILE",
                     help="write the run's time series here: .csv, .parquet or .npz (t, q, "
                     "qdot, u, tau, the reference, h, clearance, the error, the controller's "
                     "diagnostics; units in the column names; testbed/runner/trajectory.py)")
    run.add_argument("--video", type=Path, default=None, help="write an mp4 of the run here")
    force_option(run)
    show = subparsers.add_parser("show", help="print the fully resolved scenario",
                                 epilog=examples("show --scenario paper",
                                                 "show --scenario paper --json"))
    scenario_options(show)
    show.add_argument("--json", action="store_true", help="as JSON (Scenario.to_dict())")
    st = subparsers.add_parser("stamp", help="record the sha256 of stored designs' files in "
                               "their sidecars (or --check them)",
                               epilog=examples("stamp --check controllers/synthesized/",
                                               "stamp my/K.json"))
    st.add_argument("paths", nargs="+", type=Path,
                    help="NAME.json or NAME.npz of a design, or a folder (every design below it)")
    st.add_argument("--check", action="store_true",
                    help="only verify the stamps; exit 1 if a design would not load")


#: The safety words of ``run``'s table, under it and in its ``--help``.
SAFETY_WORDS = ("min h is the margin at the true obstacle (h < 0: a violation, inside the safety "
                "ring); collision: min clearance < 0 (inside the obstacle); "
                "docs/formulation.md, Safety vocabulary")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``list``, ``run`` or ``show``; None for any other command."""
    if args.command == "list":
        return _list()
    if args.command == "run":
        return _run(args)
    if args.command == "show":
        return _show(args)
    if args.command == "stamp":
        return _stamp(args)
    return None


def _list() -> int:
    from controllers.catalog import catalog_line
    from controllers.regime_store import regime_names
    from controllers.registry import SYNTHESIZED_DIR, controller_names, make_controller
    from testbed.scenarios import SCENARIOS

    print("scenarios:")
    for name in SCENARIOS.names(None):  # the study set, then the regimes (docs/regimes.md)
        print(f"  {name:17s} {SCENARIOS.get(name).description}")
    print("controllers (NAME@M sets the knob to M metres; docs/baselines.md):")
    for name in controller_names():
        try:
            print(f"  {catalog_line(name, make_controller(name))}")
        except TestbedError as exc:
            print(f"  {catalog_line(name, None, str(exc).splitlines()[0])}")
    print("controllers of other regimes (docs/regimes.md; a bare name picks the scenario's own):")
    for name in regime_names(SYNTHESIZED_DIR):
        print(f"  {name}")
    return 0


def _with_knob(controller: Any, margin: float | None) -> Any:
    from controllers.knobs import with_margin

    return controller if margin is None else with_margin(controller, margin)


def folder_name(name: str) -> str:
    """The folder of controller ``name``'s files under ``--out``: one plain name, never a path.

    ``../mine/K.npz`` -> ``mine_K.npz`` (:func:`testbed.scenarios.names.plain_name`, the one
    rule): no controller name or path can place a file outside ``--out``.
    """
    return plain_name(name, "controller")


def _folders(names: list[str]) -> list[str]:
    folders = [folder_name(n) for n in names]
    if len(set(folders)) != len(folders):
        raise TestbedError(f"controllers {names} would share a metrics folder under --out "
                           f"({folders}); give them distinct names")
    return folders


def _run(args: argparse.Namespace) -> int:
    from controllers.registry import make_controller
    from testbed.campaign.manifest import json_text
    from testbed.runner import simulate
    from testbed.runner.trajectory import trajectory_format, write_trajectory
    from testbed.study.fmt import metrics_table

    scenario = resolve(args)
    given = [n.strip() for n in args.controllers.split(",")]
    if not any(given) or not all(given):
        raise TestbedError(f"--controllers needs one or more names separated by commas (or "
                           f"'all'), got {args.controllers!r}")
    names = gate(scenario, "all" if args.controllers == "all" else given, args.force)
    controllers = [_with_knob(make_controller(n.strip()), args.margin)
                   for n in names]  # fail before running anything
    folders = _folders([n.strip() for n in names])
    for option in ("video", "trajectory"):
        if getattr(args, option) is not None and len(controllers) != 1:
            raise TestbedError(f"--{option} needs exactly one controller, got {len(controllers)}")
    if args.trajectory is not None:
        trajectory_format(args.trajectory)  # a bad suffix fails before the run
    rows = []
    for folder, controller in zip(folders, controllers, strict=True):
        result = simulate(scenario, controller, args.seed)
        rows.append(result.metrics)
        if args.out is not None:  # the metrics are on disk before any video is attempted
            out = args.out if len(controllers) == 1 else args.out / folder
            out.mkdir(parents=True, exist_ok=True)
            (out / "metrics.json").write_text(json_text(result.metrics))
        if args.trajectory is not None:
            print(f"trajectory: {write_trajectory(result, args.trajectory)}")
    video_failed = args.video is not None and not _video(args, scenario, names[0])
    print(f"scenario {scenario.name}, seed {args.seed}")
    print(metrics_table(rows))
    print(SAFETY_WORDS)
    for row in rows:
        if row["diverged"]:
            print(f"{row['label']}: run failed: {row['failure']}")
    if args.out is not None:
        print(f"metrics written under {args.out}")
    return 1 if video_failed else 0


def _video(args: argparse.Namespace, scenario: Any, name: str) -> bool:
    """The same seeded run again, rendered; False (and one line on stderr) if it failed."""
    from controllers.registry import make_controller
    from testbed.media.render import record_run

    try:  # the metrics are kept either way
        record_run(scenario, _with_knob(make_controller(name.strip()), args.margin),
                   args.seed, args.video)
    except (TestbedError, OSError, RuntimeError) as exc:  # RuntimeError: FFmpeg's own
        print(f"error: video not written: {str(exc).splitlines()[0]}", file=sys.stderr)
        return False
    print(f"video: {args.video}")
    return True


def _show(args: argparse.Namespace) -> int:
    from testbed.campaign.manifest import json_text

    scenario = resolve(args)
    if args.json:
        print(json_text(scenario.to_dict()), end="")
        return 0
    for key, value in scenario.to_dict().items():
        print(f"{key}: {value}")
    print(f"obstacle centre (true): {scenario.obstacle_centre}")
    return 0


def designs(path: Path) -> list[Path]:
    """The sidecars ``path`` names: itself, or every ``NAME.json`` with a ``NAME.npz`` below it."""
    if path.is_dir():
        return sorted(p for p in path.rglob("*.json") if p.with_suffix(".npz").is_file())
    if path.suffix not in (".json", ".npz"):
        raise ControllerError(f"stamp takes NAME.json, NAME.npz or a folder, got {str(path)!r}")
    side = path.with_suffix(".json")
    if not side.is_file() or not side.with_suffix(".npz").is_file():
        raise ControllerError(f"{side} with {side.with_suffix('.npz').name}: no such design")
    return [side]


def _stamp(args: argparse.Namespace) -> int:
    from controllers.lti.spec import load_lti, stamp_sidecar

    sides = [s for path in args.paths for s in designs(path)]
    if not sides:
        raise ControllerError(f"no stored design (NAME.json with NAME.npz) under "
                              f"{', '.join(map(str, args.paths))}")
    bad = 0
    for side in sides:
        if args.check:
            try:
                load_lti(side, plant=side.with_suffix(".plant.npz").exists())
            except ControllerError as exc:
                print(f"not ok: {exc}")
                bad += 1
            else:
                print(f"ok: {side}")
        else:
            print(f"stamped: {stamp_sidecar(side)}")
    return 1 if bad else 0
