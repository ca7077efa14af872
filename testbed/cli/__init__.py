"""Command line: ``python -m testbed COMMAND ...`` (also installed as ``dsamu-testbed``).

One module per subcommand, each with ``add_command(subparsers)`` and ``run_command(args)``
(None for a command that is not its own). Errors the user can fix (unknown names, bad values,
missing files) print one line on stderr and exit with status 2, without a traceback; so does a
failed synthesis step of the robust toolkit. Ctrl-C or SIGTERM prints one line and exits with
status 130.
The command line renders offscreen (:mod:`testbed.offscreen`, imported before MuJoCo).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType

import testbed.offscreen  # noqa: F401, I001  (before anything imports MuJoCo)
from controllers.robust.errors import RobustError
from testbed.campaign.signals import CampaignInterrupted
from testbed.cli import (
    campaign,
    compare,
    falsify,
    frontier,
    matched,
    regimes,
    reproduce,
    run,
    sweep,
    synthesize,
    violation,
)
from testbed.cli.arguments import HelpFormatter
from testbed.errors import TestbedError

#: The subcommand modules, in the order ``--help`` lists them.
COMMANDS = (run, synthesize, compare, campaign, frontier, violation, matched, sweep,
            falsify, reproduce)


def parser() -> argparse.ArgumentParser:
    """The parser of every subcommand."""
    top = argparse.ArgumentParser(prog="python -m testbed", description=__doc__)
    sub = top.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        module.add_command(sub)
    regimes.force_option(sub.choices["montecarlo"])
    for command in sub.choices.values():  # examples kept as written, every default stated
        command.formatter_class = HelpFormatter
    return top


def _terminate(signum: int, frame: FrameType | None) -> None:
    """SIGTERM handler of every command: an interrupt like Ctrl-C (one line, status 130)."""
    raise CampaignInterrupted(signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    args = parser().parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        regimes.montecarlo_gate(args)
        for module in COMMANDS:
            if (status := module.run_command(args)) is not None:
                return status
        raise TestbedError(f"unknown command {args.command!r}")
    except (TestbedError, RobustError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (CampaignInterrupted)
        what = f" ({exc})" if isinstance(exc, CampaignInterrupted) else ""
        print(f"interrupted{what}", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


if __name__ == "__main__":
    sys.exit(main())
