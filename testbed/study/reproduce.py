"""``python -m testbed reproduce``: the whole study, start to finish, and the report.

Stages, in order, each timed (``reproduce.json`` and the report list the wall time of each):

1. ``synthesis``: only the designs whose files are missing from ``controllers/synthesized/``;
2. ``scenarios``: every registered scenario, every controller of the study, one seeded run;
3. ``frontier``: the matched-safety sweep on ``paper`` (``--frontier-runs`` seeds per knob
   value; :mod:`testbed.study.reproduce_stages`), the table and figure the report leads with;
4. ``comparison``: :func:`testbed.study.compare.run_study` on ``paper`` (single runs, robustness,
   the Monte Carlo of ``--runs`` realizations; Tables II, IV, V and the claims ledger, judged
   also at matched safety on the frontier's data);
   ``falsification``: the worst case in the uncertainty box of each safety-aware design
   (:mod:`testbed.study.reproduce_stages`, ``--falsify-budget`` simulations each);
5. ``analysis``: :func:`testbed.design.analysis.analyze` (Table III, Fig. 8);
6. ``videos``: one mp4 per controller, and the side-by-side mp4 of ``dsa_mu``, ``mu_cbf``,
   ``mu``; the per-controller recordings are the runs the figures are drawn from;
7. ``figures``: :func:`testbed.study.figures.make_all_figures`;
8. ``report``: ``index.html`` and ``README.md`` (:mod:`testbed.study.report`).

``--quick`` is the small version for tests: every scenario cut to ``QUICK_DURATION_S`` with the
disturbance moved to 1-2 s (so it still lies inside the run), one timing seed, 160 x 120 videos
at 10 frames/s, and the analysis without its MuJoCo check run. Everything stochastic is seeded
from ``--seed``, so two reproductions with the same arguments write the same numbers
(``numbers.json``; timings and CPU times excluded).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from testbed.campaign.cli import positive_int
from testbed.errors import ReproduceError
from testbed.scenarios import Scenario
from testbed.study.report import write_report
from testbed.study.report.layout import ROOT
from testbed.study.reproduce_stages import falsification_stage, frontier_stage, regime_map_stage
from testbed.study.reproduction import (
    COMPARISON,
    DEFAULT_FALSIFY_BUDGET,
    DEFAULT_FRONTIER_RUNS,
    DEFAULT_RUNS,
    FIGURES,
    QUICK_DISTURBANCE_S,
    QUICK_DURATION_S,
    ROBUSTNESS,
    VIDEOS,
    ReproduceConfig,
    Reproduction,
)

__all__ = ["DEFAULT_RUNS", "QUICK_DURATION_S", "ReproduceConfig", "Reproduction", "add_command",
           "config_from_args", "missing_designs", "parse_size", "quick_variant", "reproduce",
           "run_command"]

T = TypeVar("T")


def quick_variant(scenario: Scenario) -> Scenario:
    """``scenario`` cut to ``QUICK_DURATION_S``, its disturbance (if any) moved to 1-2 s."""
    lo, hi = QUICK_DISTURBANCE_S
    dist = scenario.disturbance
    if dist.enabled:
        dist = dataclasses.replace(dist, start_s=lo, end_s=hi)
    return dataclasses.replace(scenario, name=f"{scenario.name}_quick",
                               duration_s=QUICK_DURATION_S, disturbance=dist,
                               settle_window_s=(hi, QUICK_DURATION_S))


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


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _timed(stages: dict[str, float], name: str, fn: Callable[[], T], progress: bool) -> T:
    if progress:
        print(f"[reproduce] {name} ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    value = fn()
    stages[name] = time.perf_counter() - t0
    if progress:
        print(f"[reproduce] {name}: {stages[name]:.1f} s", file=sys.stderr, flush=True)
    return value


def missing_designs() -> list[str]:
    """Designs whose stored files (``.npz``, ``.json``, ``.plant.npz``) are not all present."""
    from controllers.registry import SYNTHESIZED_DIR
    from testbed.design.designs import DESIGNS

    return [n for n in DESIGNS if not all((SYNTHESIZED_DIR / f"{n}{ext}").is_file()
                                          for ext in (".npz", ".json", ".plant.npz"))]


def _synthesis(rep: Reproduction) -> None:
    from testbed.design.designs import synthesize_all

    missing = missing_designs()
    if missing:
        synthesize_all(tuple(missing), verbose=rep.config.progress)
    rep.synthesized = missing


def _scenarios(rep: Reproduction) -> None:
    from controllers.registry import make_controller
    from testbed.runner import simulate
    from testbed.scenarios import SCENARIOS

    for base in SCENARIOS:
        scenario = quick_variant(base) if rep.config.quick else base
        rep.scenarios[base.name] = {
            n: simulate(scenario, make_controller(n), rep.config.seed).metrics
            for n in rep.controllers}


def _comparison(rep: Reproduction) -> None:
    from testbed.campaign.run import MANIFEST, read_results
    from testbed.study.compare import run_study

    cfg = rep.config
    out = cfg.out / COMPARISON
    timing = (cfg.seed,) if cfg.quick else None
    extra: dict[str, Any] = {} if timing is None else {"timing_seeds": timing}
    rep.comparison = run_study(rep.scenario, rep.controllers, out, runs=cfg.runs, seed=cfg.seed,
                               workers=cfg.workers, progress=cfg.progress,
                               frontier=rep.frontier or None, **extra)
    for key, value in rep.comparison.get("wall_s", {}).items():
        if key != "total_s":
            rep.stages_s[f"comparison: {key.removesuffix('_s').replace('_', ' ')}"] = value
    campaigns = sorted(p.parent for p in out.glob(f"*/{MANIFEST}"))
    preferred = out / f"montecarlo_{cfg.runs}"
    where = preferred if preferred in campaigns else (campaigns[0] if campaigns else None)
    if where is None:
        raise ReproduceError(f"run_study wrote no Monte Carlo campaign under {out}")
    rows = read_results(where).to_pylist()
    rep.mc_rows = [r for r in rows if r["controller"] in rep.controllers]


def _analysis(rep: Reproduction) -> None:
    from testbed.design.analysis import analyze

    rep.robustness = analyze(rep.config.out / ROBUSTNESS, measure=not rep.config.quick)


def _videos(rep: Reproduction) -> dict[str, Any]:
    from testbed.media.videos import SIDE_BY_SIDE, record_controllers, record_side_by_side

    cfg = rep.config
    out = cfg.out / VIDEOS
    recorded = record_controllers(rep.scenario, rep.controllers, out, seed=cfg.seed,
                                  fps=cfg.video_fps, size=cfg.video_size)
    runs = {}
    for name, (result, info) in recorded.items():
        runs[name] = result
        rep.run_metrics[name] = result.metrics
        rep.videos[name] = {"path": str(info.path.relative_to(cfg.out)),
                            "n_frames": info.n_frames, "width": info.width,
                            "height": info.height, "fps": info.fps,
                            "render_ms_median": info.render_ms_median}
    names = tuple(n for n in SIDE_BY_SIDE if n in rep.controllers)
    if names:
        side = record_side_by_side(rep.scenario, out / f"{rep.scenario.name}_side_by_side.mp4",
                                   names, seed=cfg.seed, fps=cfg.video_fps, size=cfg.video_size)
        rep.videos["side_by_side"] = {
            "path": str(side.path.relative_to(cfg.out)), "names": list(side.names),
            "n_frames": side.n_frames, "width": side.width, "height": side.height,
            "fps": side.fps, "render_ms_median": side.render_ms_median}
    return runs


def _figures(rep: Reproduction, runs: dict[str, Any]) -> None:
    from testbed.study.figures import make_all_figures

    out = rep.config.out / FIGURES
    made = make_all_figures(runs, rep.robustness or None, rep.mc_rows or None, out)
    rep.figures = {**rep.figures, **made}  # the frontier's (if any) stays first
    (out / "metrics.json").write_text(json.dumps(rep.run_metrics, indent=1) + "\n")


def reproduce(config: ReproduceConfig) -> Reproduction:
    """Run every stage and write the report under ``config.out`` (module docstring)."""
    from controllers.registry import make_controller
    from testbed.scenarios import SCENARIOS
    from testbed.study.compare import STUDY_CONTROLLERS

    if config.runs < 2:
        raise ReproduceError(f"--runs must be >= 2 (Table V has a standard deviation), "
                             f"got {config.runs}")
    names = tuple(config.controllers) if config.controllers else STUDY_CONTROLLERS
    for name in names:
        make_controller(name)  # unknown names fail before anything runs
    base = SCENARIOS.get("paper")
    scenario = quick_variant(base) if config.quick else base
    config.out.mkdir(parents=True, exist_ok=True)
    rep = Reproduction(config=config, scenario=scenario, controllers=names)
    st, pr = rep.stages_s, config.progress
    start = time.perf_counter()
    _timed(st, "synthesis", lambda: _synthesis(rep), pr)
    _timed(st, "scenarios", lambda: _scenarios(rep), pr)
    _timed(st, "frontier", lambda: frontier_stage(rep), pr)
    _timed(st, "comparison", lambda: _comparison(rep), pr)
    _timed(st, "falsification", lambda: falsification_stage(rep), pr)
    _timed(st, "regimes", lambda: regime_map_stage(rep, ROOT / "docs" / "regimes"), pr)
    _timed(st, "analysis", lambda: _analysis(rep), pr)
    runs = _timed(st, "videos", lambda: _videos(rep), pr)
    _timed(st, "figures", lambda: _figures(rep, runs), pr)
    st["report"] = 0.0  # placeholder so the report lists it; measured below
    t0 = time.perf_counter()
    write_report(rep, total_s=time.perf_counter() - start)
    st["report"] = time.perf_counter() - t0
    st["total"] = time.perf_counter() - start
    write_report(rep, total_s=st["total"])  # again, with its own time in the table (cheap)
    return rep


def add_command(subparsers: Any) -> None:
    """Add ``reproduce`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("reproduce", help="the whole study and its report (index.html, "
                              "README.md)")
    p.add_argument("--out", type=Path, default=Path("report"),
                   help="report directory (default report/)")
    p.add_argument("--runs", type=positive_int, default=DEFAULT_RUNS,
                   help=f"Monte Carlo runs per controller (default {DEFAULT_RUNS})")
    p.add_argument("--frontier-runs", type=positive_int, default=DEFAULT_FRONTIER_RUNS,
                   help=f"seeds per knob value of the matched-safety sweep (default "
                   f"{DEFAULT_FRONTIER_RUNS}; docs/comparison.md holds the 1000-run sweep)")
    p.add_argument("--falsify-budget", type=positive_int, default=DEFAULT_FALSIFY_BUDGET,
                   help=f"simulations of each falsification search (default "
                   f"{DEFAULT_FALSIFY_BUDGET}; docs/falsification.md)")
    p.add_argument("--regimes-from", type=Path, default=None, metavar="DIR",
                   help="a stored regime sweep whose regime map the report shows (default: "
                   "docs/regimes/ of the repository, when present)")
    p.add_argument("--quick", action="store_true",
                   help=f"small and fast: {QUICK_DURATION_S} s runs, 160x120 videos at 10 fps")
    p.add_argument("--fps", type=_positive_float, default=None,
                   help="video frame rate [1/s] (default 30, quick 10)")
    p.add_argument("--size", type=parse_size, default=None, metavar="WxH",
                   help="video panel size [px] (default 640x480, quick 160x120)")
    p.add_argument("--seed", type=int, default=0, help="run and campaign seed (default 0)")
    p.add_argument("--controllers", default=None,
                   help="comma-separated names (default: the study's, "
                   "testbed.study.compare.STUDY_CONTROLLERS)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="Monte Carlo process-pool size (>= 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress output")


def config_from_args(args: argparse.Namespace) -> ReproduceConfig:
    """The :class:`ReproduceConfig` of parsed ``reproduce`` arguments."""
    if args.seed < 0:
        raise ReproduceError(f"--seed must be a non-negative integer, got {args.seed}")
    names = None if args.controllers is None else tuple(
        n.strip() for n in args.controllers.split(",") if n.strip())
    return ReproduceConfig(out=args.out, runs=args.runs, quick=args.quick, fps=args.fps,
                           size=args.size, seed=args.seed, controllers=names,
                           workers=args.workers, progress=not args.no_progress,
                           frontier_runs=args.frontier_runs, falsify_budget=args.falsify_budget,
                           regimes_from=args.regimes_from)


def run_command(args: argparse.Namespace) -> int | None:
    """Run ``args.command`` if it is ``reproduce``; None for any other command."""
    if args.command != "reproduce":
        return None
    config = config_from_args(args)
    rep = reproduce(config)
    print("wall time [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in rep.stages_s.items()))
    print(f"written: {config.out / 'index.html'}, {config.out / 'README.md'}")
    return 0
