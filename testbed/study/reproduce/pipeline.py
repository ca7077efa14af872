"""The whole study, start to finish, and the report (``python -m testbed reproduce``).

Stages, in order, each timed (``reproduce.json`` and the report list the wall time of each):

1. ``synthesis``: only the designs whose files are missing from ``controllers/synthesized/``;
2. ``scenarios``: every registered scenario, every controller of the study, one seeded run;
3. ``matched``: every safety-aware design matched at P(violation) <= ``--level`` against the
   belief-aware ideal (:mod:`testbed.study.reproduce.stages`): the answer, the decisive table
   and the figure the report opens with;
4. ``comparison``: :func:`testbed.study.compare.study.run_study` on ``paper`` (single runs,
robustness,
   the Monte Carlo of ``--runs`` realizations; Tables II, IV, V and the claims ledger, judged
   also at matched safety on the matched study's data);
   ``falsification``: the worst case in the uncertainty box of each safety-aware design
   (:mod:`testbed.study.reproduce.stages`, ``--falsify-budget`` simulations each);
5. ``analysis``: :func:`testbed.study.robustness.analyze` (Table III, Fig. 8);
6. ``videos``: one mp4 per controller, and the side-by-side mp4 of ``dsa_mu``, ``mu_cbf``,
   ``mu``; the per-controller recordings are the runs the figures are drawn from;
7. ``figures``: :func:`testbed.study.figures.make_all_figures`;
8. ``report``: ``index.html`` and ``README.md`` (:mod:`testbed.study.report`).

``--quick`` is the small version for tests: at most ``QUICK_MC_RUNS`` Monte Carlo runs per
controller, every scenario cut to ``QUICK_DURATION_S`` with the
disturbance moved to 1-2 s (so it still lies inside the run), one timing seed, 160 x 120 videos
at 10 frames/s, and the analysis without its MuJoCo check run. Everything stochastic is seeded
from ``--seed``, so two reproductions with the same arguments write the same numbers
(``numbers.json``; timings and CPU times excluded).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable
from typing import Any, TypeVar

from testbed.errors import ReproduceError
from testbed.scenarios import Scenario
from testbed.scenarios.names import plain_name
from testbed.study.report import write_report
from testbed.study.report.layout import ROOT
from testbed.study.reproduce.reproduction import (
    COMPARISON,
    DEFAULT_RUNS,
    FIGURES,
    QUICK_DISTURBANCE_S,
    QUICK_DURATION_S,
    QUICK_MC_RUNS,
    ROBUSTNESS,
    VIDEOS,
    ReproduceConfig,
    Reproduction,
)
from testbed.study.reproduce.stages import (
    falsification_stage,
    matched_stage,
    regime_map_stage,
    theorems_stage,
)

__all__ = ["DEFAULT_RUNS", "QUICK_DURATION_S", "ReproduceConfig", "Reproduction",
           "missing_designs", "quick_variant", "reproduce"]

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
    from testbed.design.velocity.designs import DESIGNS

    return [n for n in DESIGNS if not all((SYNTHESIZED_DIR / f"{n}{ext}").is_file()
                                          for ext in (".npz", ".json", ".plant.npz"))]


def _synthesis(rep: Reproduction) -> None:
    from testbed.design.velocity.designs import synthesize_all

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
    from testbed.study.compare.study import run_study

    cfg = rep.config
    out = cfg.out / COMPARISON
    timing = (cfg.seed,) if cfg.quick else None
    extra: dict[str, Any] = {} if timing is None else {"timing_seeds": timing}
    runs = min(cfg.runs, QUICK_MC_RUNS) if cfg.quick else cfg.runs
    rep.comparison = run_study(rep.scenario, rep.controllers, out, runs=runs, seed=cfg.seed,
                               workers=cfg.workers, progress=cfg.progress,
                               matched=rep.matched or None, theorems=rep.theorems or None,
                               **extra)
    for key, value in rep.comparison.get("wall_s", {}).items():
        if key != "total_s":
            rep.stages_s[f"comparison: {key.removesuffix('_s').replace('_', ' ')}"] = value
    campaigns = sorted(p.parent for p in out.glob(f"*/{MANIFEST}"))
    preferred = out / f"montecarlo_{runs}"
    where = preferred if preferred in campaigns else (campaigns[0] if campaigns else None)
    if where is None:
        raise ReproduceError(f"run_study wrote no Monte Carlo campaign under {out}")
    rows = read_results(where).to_pylist()
    rep.mc_rows = [r for r in rows if r["controller"] in rep.controllers]


def _analysis(rep: Reproduction) -> None:
    from testbed.study.robustness import analyze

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
        side = record_side_by_side(rep.scenario, out / plain_name(
            f"{rep.scenario.name}_side_by_side.mp4"),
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
    rep.figures = {**rep.figures, **made}  # the matched study's (if any) stays first
    (out / "metrics.json").write_text(json.dumps(rep.run_metrics, indent=1) + "\n")


def reproduce(config: ReproduceConfig) -> Reproduction:
    """Run every stage and write the report under ``config.out`` (module docstring)."""
    from controllers.registry import resolve_controller
    from testbed.scenarios import SCENARIOS
    from testbed.study.compare.study import STUDY_CONTROLLERS

    if config.runs < 2:
        raise ReproduceError(f"--runs must be >= 2 (Table V has a standard deviation), "
                             f"got {config.runs}")
    names = tuple(config.controllers) if config.controllers else STUDY_CONTROLLERS
    for name in names:
        resolve_controller(name)  # unknown names fail before anything runs
    base = SCENARIOS.get("paper")
    scenario = quick_variant(base) if config.quick else base
    config.out.mkdir(parents=True, exist_ok=True)
    rep = Reproduction(config=config, scenario=scenario, controllers=names)
    st, pr = rep.stages_s, config.progress
    start = time.perf_counter()
    _timed(st, "synthesis", lambda: _synthesis(rep), pr)
    _timed(st, "scenarios", lambda: _scenarios(rep), pr)
    _timed(st, "matched", lambda: matched_stage(rep), pr)
    _timed(st, "falsification", lambda: falsification_stage(rep), pr)
    _timed(st, "theorems", lambda: theorems_stage(rep), pr)
    _timed(st, "comparison", lambda: _comparison(rep), pr)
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
