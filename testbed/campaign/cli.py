"""Command line of the campaign engine: ``montecarlo`` and ``summarize``.

``testbed/cli.py`` wires these in with :func:`add_commands` and :func:`run_command`.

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
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

#: Columns of the printed summary: key, header, scale.
_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("rows", "runs", 1.0), ("failed", "failed", 1.0), ("diverged", "diverged", 1.0),
    ("collision_rate", "collision", 1.0), ("safety_violation_rate", "h<0", 1.0),
    ("rmse_mean_m", "RMSE [mm]", 1e3), ("rmse_std_m", "std [mm]", 1e3),
    ("rmse_p2_5_m", "p2.5 [mm]", 1e3), ("rmse_p97_5_m", "p97.5 [mm]", 1e3),
    ("min_clearance_m", "min clear [mm]", 1e3), ("cpu_ms_mean", "cpu [ms]", 1.0),
    ("cpu_ms_p95", "cpu p95 [ms]", 1.0), ("cpu_ms_max", "cpu max [ms]", 1.0),
)


def positive_int(text: str) -> int:
    """Argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _seed(text: str) -> int:
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"seed must be a non-negative integer, got {text!r}")
    return int(text)


def add_commands(subparsers: Any) -> None:
    """Add ``montecarlo`` and ``summarize`` to an ``argparse`` subparsers object."""
    mc = subparsers.add_parser("montecarlo", help="run or resume a Monte Carlo campaign")
    mc.add_argument("--out", type=Path, required=True, help="campaign directory")
    mc.add_argument("--runs", type=positive_int, help="runs per controller")
    mc.add_argument("--controllers", help="comma-separated names or NAME.npz paths, or 'all'")
    mc.add_argument("--scenario", help="registered name or path to a .json scenario")
    mc.add_argument("--scenario-file", metavar="FILE",
                    help="a .toml file of overrides on a base scenario (testbed/overrides.py)")
    mc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override one scenario value (repeatable)")
    mc.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    mc.add_argument("--seed", type=_seed, help="campaign seed (default 0)")
    mc.add_argument("--chunk-size", type=positive_int, help="runs per chunk (default 200)")
    mc.add_argument("--resume", action="store_true",
                    help="continue the campaign in --out, skipping the runs already stored")
    where = mc.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT")
    where.add_argument("--dask-local", type=positive_int, metavar="N",
                       help="start a Dask LocalCluster with N worker processes")
    where.add_argument("--workers", type=positive_int, help="local process-pool size")
    mc.add_argument("--no-progress", action="store_true", help="no progress bar")
    sm = subparsers.add_parser("summarize", help="summary tables of a campaign's results")
    sm.add_argument("out", type=Path, help="campaign directory")
    sm.add_argument("--json", action="store_true", help="print the summary as JSON")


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
    from controllers.registry import controller_names, make_controller
    from testbed.campaign.spec import DEFAULT_CHUNK_SIZE, CampaignSpec
    from testbed.campaign.store import load_manifest
    from testbed.errors import CampaignError, ResultsFileError

    stored = None
    if args.resume and (args.out / "campaign.json").is_file():
        try:
            stored = load_manifest(args.out)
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
    missing = [f"--{n}" for n in ("runs", "controllers") if getattr(args, n) is None]
    missing += [] if args.scenario or args.scenario_file else ["--scenario"]
    if missing:
        raise CampaignError(f"a new campaign needs {', '.join(missing)}")
    names = controller_names() if args.controllers == "all" else [
        n.strip() for n in args.controllers.split(",") if n.strip()]
    for name in names:
        make_controller(name)  # unknown names fail here, before anything is written
    return CampaignSpec(
        scenario=_with_duration(_scenario(args), args.duration),
        controllers=tuple(names), runs=args.runs, seed=args.seed or 0,
        chunk_size=args.chunk_size or DEFAULT_CHUNK_SIZE,
    )


def _montecarlo(args: argparse.Namespace) -> int:
    from testbed.campaign.executors import DaskExecutor, LocalExecutor
    from testbed.campaign.run import run_campaign

    spec = _spec(args)
    progress = not args.no_progress
    try:
        if args.scheduler or args.dask_local:
            with DaskExecutor(args.scheduler, args.dask_local) as dask:
                report = run_campaign(args.out, spec, resume=args.resume, executor=dask,
                                      progress=progress)
        else:
            report = run_campaign(args.out, spec, resume=args.resume,
                                  executor=LocalExecutor(args.workers), progress=progress)
    except KeyboardInterrupt:
        print(f"interrupted: the finished chunks are stored in {args.out}; continue with "
              f"`python -m testbed montecarlo --out {args.out} --resume`", file=sys.stderr)
        return 130
    total = report.spec.runs * len(report.spec.controllers)
    print(f"{report.rows_written} runs done now, {report.rows_total} of {total} stored in "
          f"{args.out}; summary: python -m testbed summarize {args.out}")
    return 0


def summarize(out: str | Path) -> dict[str, Any]:
    """Per-controller summary of a campaign, computed from its results files.

    Returns ``{"scenario", "runs", "controllers": {name: stats}}``; stats hold the row count,
    failed/diverged counts, collision and h < 0 rates, RMSE mean, std and 95 % interval
    (2.5 and 97.5 percentiles) [m], the minimum clearance [m] and controller CPU time per
    step [ms] (mean of run means, mean of run p95s, max).
    """
    from testbed.campaign.store import load_manifest, read_results

    out = Path(out)
    spec = load_manifest(out)
    table = read_results(out)
    data = table.to_pydict()
    result: dict[str, Any] = {"scenario": spec.scenario.name, "runs": spec.runs,
                              "controllers": {}}
    for name in spec.controllers:
        idx = [i for i, c in enumerate(data.get("controller", [])) if c == name]

        def col(key: str, idx: list[int] = idx) -> np.ndarray:
            values = data.get(key, [None] * len(data.get("run", [])))
            return np.array([values[i] for i in idx if values[i] is not None], dtype=float)

        rmse = col("rmse_m")
        stats: dict[str, Any] = {
            "rows": len(idx), "missing": spec.runs - len(idx),
            "failed": sum(data["failure"][i] is not None for i in idx) if idx else 0,
            "diverged": int(col("diverged").sum()),
            "collision_rate": _mean(col("collision")),
            "safety_violation_rate": _mean(col("safety_violation")),
            "rmse_mean_m": _mean(rmse),
            "rmse_std_m": float(np.std(rmse, ddof=1)) if rmse.size > 1 else None,
            "rmse_p2_5_m": float(np.percentile(rmse, 2.5)) if rmse.size else None,
            "rmse_p97_5_m": float(np.percentile(rmse, 97.5)) if rmse.size else None,
            "min_clearance_m": _min(col("min_clearance_m")), "min_h_m": _min(col("min_h_m")),
            "cpu_ms_mean": _mean(col("cpu_ms_mean")), "cpu_ms_p95": _mean(col("cpu_ms_p95")),
            "cpu_ms_max": float(col("cpu_ms_max").max()) if col("cpu_ms_max").size else None,
        }
        result["controllers"][name] = stats
    return result


def _mean(values: np.ndarray) -> float | None:
    return float(np.mean(values)) if values.size else None


def _min(values: np.ndarray) -> float | None:
    return float(np.min(values)) if values.size else None


def format_summary(summary: dict[str, Any]) -> str:
    """Plain-text table of :func:`summarize` output."""
    header = ["controller"] + [h for _, h, _ in _COLUMNS]
    body = []
    for name, stats in summary["controllers"].items():
        cells = [name]
        for key, _, scale in _COLUMNS:
            value = stats.get(key)
            ok = value is not None and not (isinstance(value, float) and math.isnan(value))
            cells.append(f"{value * scale:.4g}" if ok else "-")
        body.append(cells)
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True))
             for r in [header, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    missing = {n: s["missing"] for n, s in summary["controllers"].items() if s["missing"]}
    title = f"scenario {summary['scenario']}, {summary['runs']} runs per controller"
    note = [f"incomplete: {missing} runs missing; continue with --resume"] if missing else []
    return "\n".join([title, *lines, *note])


def _summarize(args: argparse.Namespace) -> int:
    from testbed.campaign.store import atomic_write

    summary = summarize(args.out)
    text = json.dumps(summary, indent=2) + "\n"

    def write(tmp: Path) -> None:
        tmp.write_text(text)

    atomic_write(args.out / "summary.json", write)
    print(text if args.json else format_summary(summary))
    return 0
