"""``python -m testbed sweep``: degradation (Table IV) per controller over regimes or one axis."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from testbed.cli.arguments import (
    controllers_option,
    examples,
    resolve,
    scenario_options,
    seed_int,
)
from testbed.study.regimes.sweep import FOREIGN_NOTE


def _count(text: str) -> int:
    """A whole number >= 0 (``--runs``)."""
    value = int(text) if text.strip().lstrip("+").isdigit() else -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def add_command(subparsers: Any) -> None:
    """``sweep``: degradation (Table IV) per controller over regimes or over one scenario axis."""
    sw = subparsers.add_parser(
        "sweep", help="degradation under +-20 %% masses per controller, over regimes "
        "(--regimes) or a scenario axis (--axis KEY=V1,V2,...); table, figures, regime map",
        epilog=examples("sweep --regimes paper,paper_soft,paper_fast,paper_torque --runs 8 "
                        "--out out/regimes",
                        "sweep --scenario paper_free --axis actuation.kv_scale=1,0.3,0.1,0.03 "
                        "--out out/kv") + "\n\n" + FOREIGN_NOTE)
    scenario_options(sw)
    sw.add_argument("--regimes", default=None,
                    help="comma-separated registered regimes, e.g. paper,paper_soft,paper_fast "
                    "(each on its obstacle-free twin)")
    sw.add_argument("--axis", default=None, metavar="KEY=V1,V2,...",
                    help="one --set key and its values on --scenario (e.g. "
                    "actuation.kv_scale=1,0.3,0.1,0.03)")
    controllers_option(sw, "comma-separated names (default ctc,mpc,hinf,mu,mu_cbf,dsa_mu,"
                       "dsa_mu_task)")
    sw.add_argument("--runs", type=_count, default=8,
                    help="random interior mass/inertia samples besides the 8 corners (default 8)")
    sw.add_argument("--seed", type=seed_int, default=0, help="noise seed (default 0)")
    sw.add_argument("--out", type=Path, default=Path("out/sweep"), help="output directory")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``sweep``; None for any other command."""
    if args.command != "sweep":
        return None
    from testbed.errors import TestbedError
    from testbed.scenarios.overrides import parse_value
    from testbed.study.regimes.files import write_sweep
    from testbed.study.regimes.regime_map import regime_study
    from testbed.study.regimes.sweep import SWEEP_CONTROLLERS, axis_points, run_sweep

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
