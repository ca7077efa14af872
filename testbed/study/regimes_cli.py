"""The command line's regime options: ``--force``, the regime gate, ``synthesize --regime``.

- ``--force`` on ``run``, ``compare`` and ``montecarlo``: run a stored design of another regime
  than the scenario's (:mod:`testbed.runner.regime`); without it that is an error.
- :func:`gate`: bare names become the scenario's regime's own designs where stored.
- ``synthesize --regime NAME`` / ``--scenario S``: :mod:`testbed.design.regime_synthesis`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from testbed.campaign.cli import seed_int

Resolve = Callable[[argparse.Namespace], Any]


def force_option(parser: argparse.ArgumentParser) -> None:
    """``--force``."""
    parser.add_argument("--force", action="store_true",
                        help="run stored designs of another regime than the scenario's "
                        "(docs/regimes.md)")


def gate(scenario: Any, names: Sequence[str] | str, force: bool) -> list[str]:
    """The names resolved to the scenario's regime; another regime's design refused unless force.

    ``"all"``: every controller that runs in the scenario (the others named on stderr). The
    mismatches ``force`` lets through are printed on stderr.
    """
    from testbed.runner.regime import regime_gate, runnable_names

    if names == "all":
        names, skipped = runnable_names(scenario)
        for line in skipped:
            print(f"all: skipped {line}", file=sys.stderr)
    resolved, notes = regime_gate(scenario, names, force=force)
    for note in notes:
        print(note, file=sys.stderr)
    return resolved


def montecarlo_gate(args: argparse.Namespace, resolve: Resolve) -> None:
    """``montecarlo`` with a scenario and named controllers: :func:`gate` them first."""
    if args.command != "montecarlo" or not (args.scenario or args.scenario_file) or (
            not args.controllers):
        return
    names = "all" if args.controllers == "all" else args.controllers.split(",")
    args.controllers = ",".join(gate(resolve(args), names, args.force))


def synthesize_options(parser: argparse.ArgumentParser) -> None:
    """``--regime`` and ``--scenario`` / ``--set`` of ``synthesize``."""
    parser.add_argument("--regime", default=None,
                        help="synthesize for a registered regime (paper, paper_soft, "
                        "paper_fast, paper_torque), stored under controllers/synthesized/REGIME")
    parser.add_argument("--scenario", default=None,
                        help="synthesize for this scenario's regime (any settings)")
    parser.add_argument("--scenario-file", default=None, metavar="FILE", help=argparse.SUPPRESS)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a value of --scenario (e.g. actuation.kv_scale=0.1)")


def synthesize(args: argparse.Namespace, resolve: Resolve) -> dict[str, float] | None:
    """``synthesize --regime`` / ``--scenario``: the regime's timings; None without either."""
    from testbed.errors import TestbedError

    if args.regime is None and args.scenario is None:
        return None
    if args.regime is not None and args.scenario is not None:
        raise TestbedError("give --regime NAME or --scenario S, not both")
    from testbed.design.regime_synthesis import synthesize_regime
    from testbed.scenarios.regime import regime_scenario

    scenario = regime_scenario(args.regime) if args.regime else resolve(args)
    return synthesize_regime(scenario, None if args.only is None else (args.only,), args.out)


def _count(text: str) -> int:
    """A whole number >= 0 (``--runs``)."""
    value = int(text) if text.strip().lstrip("+").isdigit() else -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def add_sweep_command(subparsers: Any,
                      scenario_options: Callable[[argparse.ArgumentParser], None]) -> None:
    """``sweep``: degradation (Table IV) per controller over regimes or over one scenario axis."""
    sw = subparsers.add_parser(
        "sweep", help="degradation under +-20 %% masses per controller, over regimes "
        "(--regimes) or a scenario axis (--axis KEY=V1,V2,...); table, figures, regime map")
    scenario_options(sw)
    sw.add_argument("--regimes", default=None,
                    help="comma-separated registered regimes, e.g. paper,paper_soft,paper_fast "
                    "(each on its obstacle-free twin)")
    sw.add_argument("--axis", default=None, metavar="KEY=V1,V2,...",
                    help="one --set key and its values on --scenario (e.g. "
                    "actuation.kv_scale=1,0.3,0.1,0.03)")
    sw.add_argument("--controllers", default=None,
                    help="comma-separated names (default ctc,mpc,hinf,mu,mu_cbf,dsa_mu,"
                    "dsa_mu_task)")
    sw.add_argument("--runs", type=_count, default=8,
                    help="random interior mass/inertia samples besides the 8 corners (default 8)")
    sw.add_argument("--seed", type=seed_int, default=0, help="noise seed (default 0)")
    sw.add_argument("--out", type=Path, default=Path("out/sweep"), help="output directory")


def run_sweep_command(args: argparse.Namespace, resolve: Resolve) -> int | None:
    """Run ``sweep``; None for any other command."""
    if args.command != "sweep":
        return None
    from testbed.errors import TestbedError
    from testbed.scenarios.overrides import parse_value
    from testbed.study.regimes import regime_study
    from testbed.study.sweep import SWEEP_CONTROLLERS, axis_points, run_sweep
    from testbed.study.sweep_files import write_sweep

    names = SWEEP_CONTROLLERS if args.controllers is None else tuple(
        n.strip() for n in args.controllers.split(",") if n.strip())
    if (args.regimes is None) == (args.axis is None):
        raise TestbedError("sweep needs --regimes R1,R2,... or --axis KEY=V1,V2,... (one of them)")
    if args.regimes is not None:
        regimes = [r.strip() for r in args.regimes.split(",") if r.strip()]
        regime_study(regimes, args.out, names, interior=args.runs, seed=args.seed)
    else:
        key, sep, values = args.axis.partition("=")
        if not sep or not values.strip():
            raise TestbedError(f"--axis needs KEY=V1,V2,..., got {args.axis!r}")
        points = axis_points(resolve(args), key.strip(),
                             [parse_value(v) for v in values.split(",")])
        write_sweep(run_sweep(points, names, interior=args.runs, seed=args.seed, progress=True),
                    args.out)
    print(f"written under {args.out}: sweep.md, sweep.json, sweep_*.png"
          + (", regime_map.md" if args.regimes else ""))
    return 0
