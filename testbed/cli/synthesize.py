"""``synthesize`` (identify, cover, D-K into ``controllers/synthesized/``) and ``analyze``.

``synthesize --regime NAME`` / ``--scenario S``: :mod:`testbed.design.velocity.synthesis` (the
regime's plant; docs/regimes.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from testbed.cli.arguments import examples, resolve


def add_command(subparsers: Any) -> None:
    """Add ``synthesize`` and ``analyze`` to an ``argparse`` subparsers object."""
    syn = subparsers.add_parser("synthesize",
                                help="identify the plant and synthesize the LTI designs",
                                epilog=examples("synthesize", "synthesize --only dsa_mu",
                                                "synthesize --regime paper_soft",
                                                "synthesize --scenario paper --set "
                                                "actuation.kv_scale=0.1"))
    syn.add_argument("--only", default=None,
                     help="one design (hinf, mu, dsa_mu, dsa_mu_literal, dsa_mu_task)")
    syn.add_argument("--out", type=Path, default=None,
                     help="directory (default: controllers/synthesized[/REGIME])")
    _regime_options(syn)
    ana = subparsers.add_parser("analyze", help="Table III and Fig. 8 of the stored designs",
                                epilog=examples("analyze --out results"))
    ana.add_argument("--out", type=Path, default=Path("results"), help="output directory")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``synthesize`` or ``analyze``; None for any other command."""
    if args.command == "synthesize":
        from testbed.design.velocity.designs import DESIGNS, synthesize_all

        names = DESIGNS if args.only is None else (args.only,)
        timings = _regime_synthesis(args) or synthesize_all(names, args.out)
        print("wall time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()))
        return 0
    if args.command == "analyze":
        from testbed.study.robustness import analyze

        analyze(args.out)
        print((args.out / "robustness.md").read_text())
        print(f"written: {args.out / 'robustness.md'}, robustness.json, mu_bounds.png")
        return 0
    return None


def _regime_options(parser: argparse.ArgumentParser) -> None:
    """``--regime`` and ``--scenario`` / ``--set`` of ``synthesize``."""
    parser.add_argument("--regime", default=None,
                        help="synthesize for a registered regime (paper, paper_soft, "
                        "paper_fast, paper_torque), stored under controllers/synthesized/REGIME")
    parser.add_argument("--scenario", default=None,
                        help="synthesize for this scenario's regime (any settings)")
    parser.add_argument("--scenario-file", default=None, metavar="FILE", help=argparse.SUPPRESS)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a value of --scenario (e.g. actuation.kv_scale=0.1)")


def _regime_synthesis(args: argparse.Namespace) -> dict[str, float] | None:
    """``synthesize --regime`` / ``--scenario``: the regime's timings; None without either."""
    from testbed.errors import TestbedError

    if args.regime is None and args.scenario is None:
        return None
    if args.regime is not None and args.scenario is not None:
        raise TestbedError("give --regime NAME or --scenario S, not both")
    from testbed.design.velocity.synthesis import synthesize_regime
    from testbed.scenarios.regime import regime_scenario

    scenario = regime_scenario(args.regime) if args.regime else resolve(args)
    return synthesize_regime(scenario, None if args.only is None else (args.only,), args.out)
