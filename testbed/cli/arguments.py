"""What several subcommands parse the same way: counts, seeds, sizes and the scenario options."""

from __future__ import annotations

import argparse
from typing import Any


def positive_int(text: str) -> int:
    """Argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def seed_int(text: str) -> int:
    """Argparse type of every ``--seed``: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"seed must be a non-negative integer, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """Argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def probability(text: str) -> float:
    """Argparse type: a probability strictly between 0 and 1 (a level, a confidence)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in (0, 1), got {text!r}")
    return value


def margin_value(text: str) -> float:
    """Argparse type of ``--margin``: the knobs' one rule (:func:`controllers.knobs.check_margin`).

    The controller's own (h_act > 0) applies when it is built.
    """
    from controllers.knobs import parse_margin
    from testbed.errors import ControllerError

    try:
        return parse_margin(text, "--margin")
    except ControllerError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parse_size(text: str) -> tuple[int, int]:
    """``WxH`` -> (W, H) [px]; both positive and even (H.264)."""
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH in pixels, e.g. 640x480, got "
                                         f"{text!r}") from None
    if w < 16 or h < 16 or w % 2 or h % 2:
        raise argparse.ArgumentTypeError(f"size must be even and >= 16 px each (H.264), "
                                         f"got {text!r}")
    return w, h


def scenario_options(parser: argparse.ArgumentParser) -> None:
    """``--scenario``, ``--scenario-file`` and ``--set`` (:mod:`testbed.scenarios.overrides`)."""
    parser.add_argument("--scenario", default=None,
                        help="registered name or path to a .json file (or --scenario-file)")
    parser.add_argument("--scenario-file", default=None, metavar="FILE",
                        help="a .toml file of overrides on a base scenario, or a whole .json one")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one scenario value (repeatable), e.g. "
                        "--set mass_scale=[1.2,1.2,1.2] --set duration=3")


def resolve(args: argparse.Namespace) -> Any:
    """The :class:`~testbed.scenarios.Scenario` of the parsed scenario options."""
    from testbed.scenarios.resolve import resolve_scenario

    return resolve_scenario(args.scenario, args.scenario_file, args.set)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every subcommand's ``--help``: the examples epilog kept as written, each default stated.

    An option with a default (not None, False or an empty list) whose help does not already
    say "default" gets "(default: VALUE)" appended.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        quiet = action.default in (None, False, [], argparse.SUPPRESS) or not action.option_strings
        if quiet or "default" in text or text == argparse.SUPPRESS:
            return action.help
        return f"{text} (default: %(default)s)"


def examples(*lines: str) -> str:
    """The examples epilog of a subcommand: one ``python -m testbed ...`` command per line."""
    return "examples:\n" + "\n".join(f"  python -m testbed {line}" for line in lines)


def controllers_option(parser: argparse.ArgumentParser, help: str, *, required: bool = False,
                       default: str | None = None, dest: str = "controllers") -> None:
    """``--controllers`` (``--controller`` kept as its alias), stored as ``args.<dest>``."""
    parser.add_argument("--controllers", "--controller", dest=dest, required=required,
                        default=default, metavar="NAMES" if dest == "controllers" else "NAME",
                        help=help)
