"""The command line's regime gate: ``--force`` and a stored design meeting a scenario.

- ``--force`` on ``run``, ``compare`` and ``montecarlo``: run a stored design of another regime
  than the scenario's (:mod:`testbed.runner.regime`); without it that is an error.
- :func:`gate`: bare names become the scenario's regime's own designs where stored.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from testbed.cli.arguments import resolve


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


def montecarlo_gate(args: argparse.Namespace) -> None:
    """``montecarlo`` with a scenario and named controllers: :func:`gate` them first."""
    if args.command != "montecarlo" or not (args.scenario or args.scenario_file) or (
            not args.controllers):
        return
    names = "all" if args.controllers == "all" else args.controllers.split(",")
    args.controllers = ",".join(gate(resolve(args), names, args.force))
