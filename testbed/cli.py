"""Command line: ``python -m testbed COMMAND ...`` (also installed as ``dsamu-testbed``).

Errors the user can fix (unknown names, bad values, missing files) print one line on stderr and
exit with status 2, without a traceback; so does a failed synthesis step of the robust toolkit.
Ctrl-C prints one line and exits with status 130. The command line renders offscreen: it sets
``MUJOCO_GL=egl`` (unless set) before anything imports MuJoCo.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from controllers.robust.errors import RobustError  # noqa: E402
from testbed.campaign import cli as campaign_cli  # noqa: E402
from testbed.errors import TestbedError  # noqa: E402
from testbed.study import falsify_cli, frontier_cli, regimes_cli, reproduce  # noqa: E402

#: Metrics shown in the printed table, with their display unit and scale.
_TABLE: tuple[tuple[str, str, float], ...] = (
    ("rmse_m", "RMSE [mm]", 1e3),
    ("max_error_m", "max err [mm]", 1e3),
    ("settling_time_s", "settle [s]", 1.0),
    ("min_h_m", "min h [mm]", 1e3),
    ("min_clearance_m", "min clear [mm]", 1e3),
    ("collision", "collision", 1.0),
    ("diverged", "diverged", 1.0),
    ("tv_u", "TV(u)", 1.0),
    ("cpu_ms_mean", "cpu mean [ms]", 1.0),
    ("cpu_ms_p95", "cpu p95 [ms]", 1.0),
    ("cpu_ms_max", "cpu max [ms]", 1.0),
)


def _format(value: Any, scale: float) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return f"{value * scale:.4g}"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """A plain-text table of metrics, one row per run."""
    header = ["controller"] + [label for _, label, _ in _TABLE]
    body = [[str(r["controller"])] + [_format(r.get(k), s) for k, _, s in _TABLE] for r in rows]
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    lines = [
        "  ".join(cell.rjust(w) for cell, w in zip(line, widths, strict=True))
        for line in [header, *body]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _scenario_options(parser: argparse.ArgumentParser) -> None:
    """``--scenario``, ``--scenario-file`` and ``--set`` (see ``testbed/overrides.py``)."""
    parser.add_argument("--scenario", default=None,
                        help="registered name or path to a .json file (or --scenario-file)")
    parser.add_argument("--scenario-file", default=None, metavar="FILE",
                        help="a .toml file of overrides on a base scenario, or a whole .json one")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one scenario value (repeatable), e.g. "
                        "--set mass_scale=[1.2,1.2,1.2] --set duration=3")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m testbed", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="show the scenarios and controllers")
    run = sub.add_parser("run", help="run controller(s) on a scenario and print the metrics")
    _scenario_options(run)
    run.add_argument(
        "--controller", required=True,
        help="registered name, path to NAME.npz, a comma-separated list, or 'all'",
    )
    run.add_argument("--seed", type=campaign_cli.seed_int, default=0,
                     help="realization seed (default 0)")
    run.add_argument("--margin", type=float, default=None, metavar="M",
                     help="the controller's safety knob [m]: h_act of a safety signal, d_m of a "
                     "CBF filter or MPC (controllers/knobs.py)")
    run.add_argument("--out", type=Path, default=None, help="directory for metrics.json")
    run.add_argument("--video", type=Path, default=None, help="write an mp4 of the run here")
    regimes_cli.force_option(run)
    syn = sub.add_parser("synthesize", help="identify the plant and synthesize the LTI designs")
    syn.add_argument("--only", default=None, help="one design (hinf, mu, dsa_mu, dsa_mu_literal)")
    syn.add_argument("--out", type=Path, default=None,
                     help="directory (default: controllers/synthesized[/REGIME])")
    regimes_cli.synthesize_options(syn)
    ana = sub.add_parser("analyze", help="Table III and Fig. 8 of the stored designs")
    ana.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    cmp = sub.add_parser("compare", help="the Sec. V study: Tables II, IV, V and the claims ledger")
    _scenario_options(cmp)
    cmp.add_argument("--controllers", default=None,
                     help="comma-separated names (default: ctc,mpc,hinf,mu,mu_cbf,dsa_mu,"
                     "dsa_mu_literal,dsa_mu_task,mu_cbf_aw,pd_repulsive)")
    cmp.add_argument("--runs", type=campaign_cli.positive_int, default=100,
                     help="Monte Carlo runs (default 100)")
    cmp.add_argument("--seed", type=campaign_cli.seed_int, default=0,
                     help="run and campaign seed (default 0)")
    cmp.add_argument("--out", type=Path, default=Path("out/compare"), help="output directory")
    cmp.add_argument("--workers", type=campaign_cli.positive_int, default=None,
                     help="process-pool size")
    cmp.add_argument("--frontier", type=Path, default=None, metavar="DIR",
                     help="a matched-safety sweep of the same scenario (DIR/frontier.json of "
                     "`frontier`): the ledger then judges the claims at matched safety")
    cmp.add_argument("--no-progress", action="store_true", help="no progress bar")
    regimes_cli.force_option(cmp)
    show = sub.add_parser("show", help="print the fully resolved scenario")
    _scenario_options(show)
    show.add_argument("--json", action="store_true", help="as JSON (Scenario.to_dict())")
    campaign_cli.add_commands(sub)
    regimes_cli.force_option(sub.choices["montecarlo"])
    frontier_cli.add_command(sub, _scenario_options)
    regimes_cli.add_sweep_command(sub, _scenario_options)
    falsify_cli.add_command(sub, _scenario_options)
    reproduce.add_command(sub)
    return parser


def _resolve(args: argparse.Namespace) -> Any:
    from testbed.scenarios.resolve import resolve_scenario

    return resolve_scenario(args.scenario, args.scenario_file, args.set)


def _cmd_list() -> int:
    from controllers.registry import controller_names
    from testbed.scenarios import SCENARIOS

    print("scenarios:")
    for name in SCENARIOS.names(None):  # the study set, then the regimes (docs/regimes.md)
        print(f"  {name:17s} {SCENARIOS.get(name).description}")
    print("controllers:")
    for name in controller_names():
        print(f"  {name}")
    from controllers.regime_store import regime_names
    from controllers.registry import SYNTHESIZED_DIR

    print("controllers of other regimes (docs/regimes.md):")
    for name in regime_names(SYNTHESIZED_DIR):
        print(f"  {name}")
    return 0


def _with_knob(controller: Any, margin: float | None) -> Any:
    from controllers.knobs import with_margin

    return controller if margin is None else with_margin(controller, margin)


def _cmd_run(args: argparse.Namespace) -> int:
    from controllers.registry import make_controller
    from testbed.runner import simulate
    scenario = _resolve(args)
    names = regimes_cli.gate(scenario, "all" if args.controller == "all"
                             else args.controller.split(","), args.force)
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
    print(format_table(rows))
    for row in rows:
        if row["diverged"]:
            print(f"{row['controller']}: run failed: {row['failure']}")
    if args.out is not None:
        print(f"metrics written under {args.out}")
    return 1 if video_failed else 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from testbed.study.compare import STUDY_CONTROLLERS, run_study
    from testbed.study.frontier_files import read_frontier

    scenario = _resolve(args)
    names = STUDY_CONTROLLERS if args.controllers is None else tuple(
        n.strip() for n in args.controllers.split(",") if n.strip())
    names = tuple(regimes_cli.gate(scenario, names, args.force))
    frontier = None if args.frontier is None else read_frontier(args.frontier, scenario)
    result = run_study(scenario, names, args.out, runs=args.runs, seed=args.seed,
                       workers=args.workers, progress=not args.no_progress, frontier=frontier)
    verdicts = [e["verdict"] for e in result["ledger"]]
    print(f"scenario {scenario.name}: {len(verdicts)} claims, "
          + ", ".join(f"{v} {verdicts.count(v)}" for v in ("holds", "does not hold",
                                                           "not comparable")))
    print(f"written: {args.out / 'comparison.md'}, {args.out / 'comparison.json'} "
          f"({result['wall_s']['total_s']:.0f} s)")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    scenario = _resolve(args)
    if args.json:
        print(json.dumps(scenario.to_dict(), indent=2))
        return 0
    for key, value in scenario.to_dict().items():
        print(f"{key}: {value}")
    print(f"obstacle centre (true): {scenario.obstacle_centre}")
    return 0


def _cmd_synthesize(args: argparse.Namespace) -> int:
    from testbed.design.designs import DESIGNS, synthesize_all

    names = DESIGNS if args.only is None else (args.only,)
    timings = regimes_cli.synthesize(args, _resolve) or synthesize_all(names, args.out)
    print("wall time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()))
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from testbed.design.analysis import analyze

    analyze(args.out)
    print((args.out / "robustness.md").read_text())
    print(f"written: {args.out / 'robustness.md'}, robustness.json, mu_bounds.png")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = _parser().parse_args(argv)
    try:
        regimes_cli.montecarlo_gate(args, _resolve)
        if (status := regimes_cli.run_sweep_command(args, _resolve)) is not None:
            return status
        for module in (campaign_cli, frontier_cli, falsify_cli, reproduce):
            if (status := module.run_command(args)) is not None:
                return status
        if args.command == "list":
            return _cmd_list()
        if args.command == "synthesize":
            return _cmd_synthesize(args)
        if args.command == "analyze":
            return _cmd_analyze(args)
        if args.command == "compare":
            return _cmd_compare(args)
        if args.command == "show":
            return _cmd_show(args)
        return _cmd_run(args)
    except (TestbedError, RobustError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
