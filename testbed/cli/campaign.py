"""Command line of the campaign engine: ``montecarlo`` and ``summarize``.

:mod:`testbed.cli` wires these in with :func:`add_command` and :func:`run_command`.

Examples::

    python -m testbed montecarlo --runs 1000 --controllers ctc,pd --scenario paper --out out/mc
    python -m testbed montecarlo --out out/mc --resume          # after a crash or Ctrl-C
    python -m testbed montecarlo ... --dask-local 2             # a real LocalCluster
    python -m testbed montecarlo ... --scheduler tcp://10.0.0.5:8786
    python -m testbed summarize out/mc
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from testbed.campaign.summary import format_summary, summarize
from testbed.cli.arguments import controllers_option, examples, positive_int, seed_int

#: What the summary's "success" counts, under its table and in its ``--help``.
SUCCESS_WORDS = ("success: a completed run (no failure, no divergence) without a violation "
                 "(min h < 0) and without a collision (min clearance < 0); "
                 "docs/formulation.md, Safety vocabulary")


def _workers(text: str) -> int:
    """Argparse type of ``--workers``: an integer >= 1, with a message naming the option."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"--workers (the local process-pool size) must be a "
                                         f"positive integer, got {text!r}")
    return value


def add_command(subparsers: Any) -> None:
    """Add ``montecarlo`` and ``summarize`` to an ``argparse`` subparsers object."""
    from testbed.study.compare.study import MONTE_CARLO_RUNS, STUDY_CONTROLLERS

    mc = subparsers.add_parser(
        "montecarlo", help="run or resume a Monte Carlo campaign",
        epilog=examples("montecarlo --runs 1000 --controllers mu,dsa_mu --scenario paper "
                        "--out out/mc", "montecarlo --out out/mc --resume",
                        "montecarlo --controllers mu_cbf@0.015 --scenario paper --out out/m1",
                        "summarize out/mc"))
    mc.add_argument("--out", type=Path, required=True, help="campaign directory")
    mc.add_argument("--runs", type=positive_int,
                    help=f"runs per controller (default {MONTE_CARLO_RUNS} for a new campaign, "
                    "as compare; on --resume the stored count)")
    controllers_option(mc, "comma-separated names, NAME@M or NAME.npz paths, or 'all' "
                       "(default for a new campaign: the comparison's "
                       + ",".join(STUDY_CONTROLLERS) + "; on --resume the stored ones)")
    mc.add_argument("--scenario", help="registered name or path to a .json scenario")
    mc.add_argument("--scenario-file", metavar="FILE",
                    help="a .toml file of overrides on a base scenario (testbed/overrides.py)")
    mc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override one scenario value (repeatable)")
    mc.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    mc.add_argument("--seed", type=seed_int, help="campaign seed (default 0)")
    mc.add_argument("--chunk-size", type=positive_int,
                    help="runs per chunk (default: about 100,000 control steps, at most 200)")
    mc.add_argument("--resume", action="store_true",
                    help="continue the campaign in --out, skipping the runs already stored")
    mc.add_argument("--retry-failed", action="store_true",
                    help="with --resume: re-run the failed runs and replace their rows")
    where = mc.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT")
    where.add_argument("--dask-local", type=positive_int, metavar="N",
                       help="start a Dask LocalCluster with N worker processes")
    where.add_argument("--workers", type=_workers, help="local process-pool size (>= 1)")
    mc.add_argument("--no-progress", action="store_true", help="no progress bar")
    sm = subparsers.add_parser(
        "summarize", help="summary tables of a campaign's results",
        epilog=examples("summarize out/mc", "summarize out/mc --json")
        + "\n\n" + SUCCESS_WORDS)
    sm.add_argument("out", type=Path, help="campaign directory")
    sm.add_argument("--json", action="store_true", help="print the summary as JSON")
    sm.add_argument("--out", dest="summary_out", type=Path, default=None, metavar="PATH",
                    help="write summary.json here (a folder, or a .json file) instead of into "
                    "the campaign directory (which may be read-only)")


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``args.command`` if it is one of ours; None for any other command."""
    if args.command == "montecarlo":
        return _montecarlo(args)
    if args.command == "summarize":
        return _summarize(args)
    return None


def _with_duration(scenario: Any, duration: float | None) -> Any:
    """The scenario cut (or extended) to ``duration`` [s], settle window clipped into it."""
    if duration is None:
        return scenario
    lo, hi = scenario.settle_window_s
    hi = min(hi, duration)
    lo = lo if lo < hi else 0.0
    return dataclasses.replace(scenario, duration_s=duration, settle_window_s=(lo, hi))


def _scenario(args: argparse.Namespace, stored: Any = None) -> Any:
    """The scenario of --scenario / --scenario-file / --set, else the stored one (resume)."""
    from testbed.errors import CampaignError
    from testbed.scenarios.resolve import resolve_scenario

    if args.scenario or args.scenario_file:
        return resolve_scenario(args.scenario, args.scenario_file, args.set)
    if args.set:
        raise CampaignError("--set needs --scenario or --scenario-file (overrides apply to a "
                            "base scenario, never twice to a stored one)")
    return stored


def _spec(args: argparse.Namespace) -> Any:
    """The spec of the arguments (None on a resume that takes the stored one as it is)."""
    from controllers.registry import check_knob, controller_names
    from testbed.campaign.spec import CampaignSpec
    from testbed.campaign.store import load_manifest
    from testbed.errors import CampaignError, ResultsFileError

    stored = None
    if args.resume and (args.out / "campaign.json").is_file():
        try:
            stored = load_manifest(args.out).spec
        except ResultsFileError:
            return None  # run_campaign rebuilds the manifest from the results files
    if stored is not None:
        return dataclasses.replace(
            stored,
            scenario=_with_duration(_scenario(args, stored.scenario), args.duration),
            controllers=tuple(args.controllers.split(",")) if args.controllers
            else stored.controllers,
            runs=args.runs or stored.runs,
            seed=stored.seed if args.seed is None else args.seed,
            chunk_size=args.chunk_size or stored.chunk_size,
        )
    if args.resume:
        return None
    if not (args.scenario or args.scenario_file):
        raise CampaignError("a new campaign needs --scenario")
    from testbed.study.compare.study import MONTE_CARLO_RUNS, STUDY_CONTROLLERS

    given = args.controllers or ",".join(STUDY_CONTROLLERS)
    names = controller_names() if given == "all" else [
        n.strip() for n in given.split(",") if n.strip()]
    for name in names:
        check_knob(name)  # unknown names and bad NAME@M fail here, before anything is written
    return CampaignSpec(
        scenario=_with_duration(_scenario(args), args.duration),
        controllers=tuple(names), runs=args.runs or MONTE_CARLO_RUNS, seed=args.seed or 0,
        chunk_size=args.chunk_size,
    )


def _montecarlo(args: argparse.Namespace) -> int:
    from testbed.campaign.signals import interrupts
    from testbed.errors import CampaignError

    if args.retry_failed and not args.resume:
        raise CampaignError("--retry-failed re-runs the failed runs of a stored campaign; "
                            "it needs --resume")

    try:
        with interrupts():  # SIGTERM, too, is a clean interrupt from the start
            report = _run(args, _spec(args))
    except KeyboardInterrupt as exc:
        what = str(exc) or "SIGINT"
        print(f"interrupted ({what}): the finished chunks are stored in {args.out}; continue "
              f"with `python -m testbed montecarlo --out {args.out} --resume`", file=sys.stderr)
        return 130
    total = report.spec.runs * len(report.spec.controllers)
    retried = f" ({report.retried} failed runs re-run)" if report.retried else ""
    print(f"{report.rows_written} runs done now{retried}, {report.rows_total} of {total} stored "
          f"in {args.out}; summary: python -m testbed summarize {args.out}")
    return 0


def _run(args: argparse.Namespace, spec: Any) -> Any:
    """Run the campaign of ``args`` on the executor they name; returns the report."""
    from testbed.campaign.executors import DaskExecutor, LocalExecutor
    from testbed.campaign.run import run_campaign

    options = {"resume": args.resume, "retry_failed": args.retry_failed,
               "progress": not args.no_progress,
               "warn": lambda message: print(message, file=sys.stderr)}
    if args.scheduler or args.dask_local:
        with DaskExecutor(args.scheduler, args.dask_local) as dask:
            return run_campaign(args.out, spec, executor=dask, **options)
    return run_campaign(args.out, spec, executor=LocalExecutor(args.workers), **options)


def _summarize(args: argparse.Namespace) -> int:
    """Print the summary; write ``summary.json`` where it can go (never into a running campaign)."""
    from testbed.campaign.manifest import json_text
    from testbed.campaign.store import atomic_write

    summary = summarize(args.out, warn=lambda message: print(message, file=sys.stderr))
    text = json_text(summary)

    def write(tmp: Path) -> None:
        tmp.write_text(text)

    target = args.summary_out
    if target is not None:
        target = target if target.suffix == ".json" else target / "summary.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(target, write)
    elif "running" in summary:
        print(f"note: a campaign is writing {args.out}: summary.json not written there (a "
              "snapshot is printed; --out PATH writes it elsewhere)", file=sys.stderr)
    else:
        try:
            atomic_write(args.out / "summary.json", write)
        except OSError as exc:  # a read-only copy of a campaign: print, do not fail
            print(f"note: summary.json not written into {args.out} ({exc.strerror}); pass "
                  "--out PATH to write it elsewhere", file=sys.stderr)
    print(text if args.json else f"{format_summary(summary)}\n{SUCCESS_WORDS}")
    return 0
