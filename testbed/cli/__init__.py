"""Command line: ``python -m testbed COMMAND ...`` (also installed as ``dsamu-testbed``).

One module per subcommand, each with ``add_command(subparsers)`` and ``run_command(args)``
(None for a command that is not its own). Errors the user can fix (unknown names, bad values,
missing files) print one line on stderr and exit with status 2, without a traceback; so does a
failed synthesis step of the robust toolkit. Ctrl-C prints one line and exits with status 130.
The command line renders offscreen (:mod:`testbed.offscreen`, imported before MuJoCo).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import testbed.offscreen  # noqa: F401, I001  (before anything imports MuJoCo)
from controllers.robust.errors import RobustError
from testbed.cli import (
    campaign,
    compare,
    falsify,
    frontier,
    regimes,
    reproduce,
    run,
    sweep,
    synthesize,
    violation,
)
from testbed.errors import TestbedError

#: The subcommand modules, in the order ``--help`` lists them.
COMMANDS = (run, synthesize, compare, campaign, frontier, violation, sweep, falsify,
            reproduce)


def parser() -> argparse.ArgumentParser:
    """The parser of every subcommand."""
    top = argparse.ArgumentParser(prog="python -m testbed", description=__doc__)
    sub = top.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.add_command(sub)
    regimes.force_option(sub.choices["montecarlo"])
    return top


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = parser().parse_args(argv)
    try:
        regimes.montecarlo_gate(args)
        for module in COMMANDS:
            if (status := module.run_command(args)) is not None:
                return status
        raise TestbedError(f"unknown command {args.command!r}")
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
