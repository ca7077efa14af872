"""What one reproduction is: its options, what it produced, and where it writes them.

Shared by :mod:`testbed.study.reproduce.pipeline` (which fills a :class:`Reproduction` stage by
stage) and :mod:`testbed.study.report` (which writes it out), so that neither imports the other's
module for these.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from testbed.scenarios import Scenario
from testbed.study.compare.study import MONTE_CARLO_RUNS
from testbed.study.frontier.matched.records import P_STAR, SearchSettings
from testbed.study.frontier.matched.study import TRACKING_RUNS

#: Monte Carlo runs per controller of the default reproduction (the paper's Table V has 1000:
#: ``--runs 1000``; the committed reference report states what it used).
DEFAULT_RUNS = MONTE_CARLO_RUNS
#: Simulations per design of the falsification stage (``--falsify-budget``).
DEFAULT_FALSIFY_BUDGET = 60
#: The matched study in ``--quick`` mode: a smoke run of the strongest and the paper's DSA-mu
#: and cascade (12-run blocks, one per value, a 5 mm grid), and its tracking runs.
QUICK_DESIGNS = ("dsa_mu_task", "mu_cbf_aw", "dsa_mu", "mu_cbf")
QUICK_SEARCH: dict[str, Any] = {"block_runs": 12, "search_runs": 12, "max_blocks": 1,
                                 "min_hits": 1, "min_effective": 1.0, "resolution_m": 5e-3,
                                 "step_m": 5e-3}
QUICK_TRACKING_RUNS = 4
#: Most Monte Carlo runs per controller in ``--quick`` mode (a smoke run: ``--runs`` above it
#: is cut to it).
QUICK_MC_RUNS = 20
#: Length of every scenario in ``--quick`` mode [s] (covers the obstacle arc, 1.54-2.46 s).
QUICK_DURATION_S = 2.5
#: Disturbance window in ``--quick`` mode [s], and the settling window after it.
QUICK_DISTURBANCE_S = (1.0, 2.0)
#: Video frame rate [1/s]: default and ``--quick``.
DEFAULT_FPS, QUICK_FPS = 30.0, 10.0
#: Video panel (width, height) [px]: default and ``--quick``.
DEFAULT_SIZE, QUICK_SIZE = (640, 480), (160, 120)
#: Subdirectories of the report.
FIGURES, VIDEOS, COMPARISON, ROBUSTNESS = "figures", "videos", "comparison", "robustness"
MATCHED = "matched"


@dataclass(frozen=True)
class ReproduceConfig:
    """Options of one reproduction (the command line's, see :func:`~.reproduce.add_command`).

    Attributes
    ----------
    out : Path
        Report directory.
    runs : int
        Monte Carlo runs per controller.
    quick : bool
        The small version for tests (module :mod:`testbed.study.reproduce.pipeline`).
    fps : float or None
        Video frame rate [1/s]; None: 30, quick 10.
    size : tuple of int or None
        Video panel (width, height) [px]; None: 640 x 480, quick 160 x 120.
    seed : int
        Run and campaign seed.
    controllers : tuple of str or None
        Controller names; None: the study's (:data:`testbed.study.compare.study.STUDY_CONTROLLERS`).
    workers : int or None
        Monte Carlo process-pool size.
    progress : bool
        Progress output on stderr.
    level : float
        The violation level p* of the matched study (``--level``).
    block_runs : int
        Runs per block of the matched study's estimates (``--block-runs``).
    tracking_runs : int
        Full-length runs behind each matched design's RMSE (``--tracking-runs``).
    falsify_budget : int
        Simulations of each falsification search (``testbed.study.reproduce.stages``).
    regimes_from : Path or None
        A stored regime sweep (``sweep.json`` with its ``regime_map``) whose map the report
        shows; None: the repository's ``docs/regimes/`` when present.

    """

    out: Path
    runs: int = DEFAULT_RUNS
    quick: bool = False
    fps: float | None = None
    size: tuple[int, int] | None = None
    seed: int = 0
    controllers: tuple[str, ...] | None = None
    workers: int | None = None
    progress: bool = False
    level: float = P_STAR
    block_runs: int = SearchSettings.block_runs
    tracking_runs: int = TRACKING_RUNS
    falsify_budget: int = DEFAULT_FALSIFY_BUDGET
    regimes_from: Path | None = None

    @property
    def video_fps(self) -> float:
        """Frame rate of the videos [1/s]."""
        return self.fps if self.fps is not None else (QUICK_FPS if self.quick else DEFAULT_FPS)

    @property
    def video_size(self) -> tuple[int, int]:
        """(width, height) of one video panel [px]."""
        return self.size if self.size is not None else (
            QUICK_SIZE if self.quick else DEFAULT_SIZE)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, with the resolved fps [1/s] and size [px]."""
        d = dataclasses.asdict(self)
        d.update(out=str(self.out), fps=self.video_fps, size=list(self.video_size),
                 regimes_from=None if self.regimes_from is None else str(self.regimes_from),
                 controllers=None if self.controllers is None else list(self.controllers))
        return d


@dataclass
class Reproduction:
    """What a reproduction produced (also written to ``reproduce.json`` / ``numbers.json``).

    Attributes
    ----------
    config : ReproduceConfig
        Its options.
    scenario : Scenario
        The scenario of the comparison, videos and figures (``paper``, or its quick variant).
    controllers : tuple of str
        The controllers of the study.
    stages_s : dict
        Wall time of each stage [s].
    synthesized : list of str
        Designs synthesized by this reproduction (their files were missing).
    scenarios : dict
        {scenario: {controller: metrics of one seeded run}}.
    comparison : dict
        The dict of :func:`testbed.study.compare.study.run_study` (ledger included).
    mc_rows : list of dict
        The Monte Carlo campaign's rows of the study's controllers.
    robustness : dict
        The output of :func:`testbed.study.robustness.analyze` (Table III, Fig. 8).
    videos : dict
        {name: path (relative to ``config.out``), frames, size [px], fps [1/s]}.
    run_metrics : dict
        {controller: metrics of the recorded run the figures are drawn from}.
    figures : dict
        {figure name: :class:`testbed.study.figures.FigureFiles`} (the matched study's first).
    matched : dict
        The matched study (:func:`testbed.study.frontier.matched.study.matched_study`).
    theorems : dict
        The theorems' checks (:func:`testbed.study.theorems.record.theorems_record`).
    falsification : list of dict
        One ``falsify.json`` per searched design (:mod:`testbed.study.reproduce.stages`).
    regime_map : dict
        ``{"source": path, "entries": [...]}``: the regime map of a stored regime sweep
        (``python -m testbed sweep --regimes ...``; ``--regimes-from``), empty if none.

    """

    config: ReproduceConfig
    scenario: Scenario
    controllers: tuple[str, ...]
    stages_s: dict[str, float] = field(default_factory=dict)
    synthesized: list[str] = field(default_factory=list)
    scenarios: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    comparison: dict[str, Any] = field(default_factory=dict)
    mc_rows: list[dict[str, Any]] = field(default_factory=list)
    robustness: dict[str, Any] = field(default_factory=dict)
    videos: dict[str, dict[str, Any]] = field(default_factory=dict)
    run_metrics: dict[str, dict[str, Any]] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)
    matched: dict[str, Any] = field(default_factory=dict)
    theorems: dict[str, Any] = field(default_factory=dict)
    falsification: list[dict[str, Any]] = field(default_factory=list)
    regime_map: dict[str, Any] = field(default_factory=dict)
