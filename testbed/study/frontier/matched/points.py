"""The runs of one knob value under one proposal, as stored campaigns (pinned, resumable).

A knob point of the search (controller ``NAME@M`` on a proposal scenario, ``runs`` runs of
campaign seed s) is a campaign under ``OUT/<proposal>/seed<s>/points/NAME@M/``
(:func:`testbed.study.frontier.campaign.point_rows`): chunks in lockstep on every CPU, each
stored as it finishes, inputs pinned, a rerun into the same folder resumes or reuses it and
refuses one whose inputs changed. ``<proposal>`` names the belief draw the scenario samples
(plain, or the importance-sampling proposal), with a digest of the whole scenario.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from testbed.errors import TestbedError
from testbed.scenarios import Scenario
from testbed.study.frontier.campaign import point_rows
from testbed.study.frontier.ideal import campaign_seeds, ideal_study
from testbed.study.frontier.rare import Evaluate, as_min_h

#: Runs below which a batch steps its physics on one thread: the threads meet at every control
#: period, and for a small batch that costs more than it saves (12 runs: 1.16 s on one
#: thread, 2.49 s on two; 100 runs: 9.2 s and 9.4 s, 2 shared cores).
ONE_THREAD_BELOW = 100


def physics_threads(runs: int) -> int | None:
    """Physics threads of a batch of ``runs`` runs: 1 for a small batch, else every CPU."""
    return 1 if runs < ONE_THREAD_BELOW else None


def proposal_folder(scenario: Scenario) -> str:
    """A folder name for ``scenario``: its name made safe, and 12 hex of its sha256."""
    digest = hashlib.sha256(json.dumps(scenario.to_dict(), sort_keys=True).encode()).hexdigest()
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in scenario.name)
    return f"{safe[:60]}-{digest[:12]}"


class PointRuns:
    """Runs one controller's knob points as campaigns under ``out`` and counts the runs.

    Parameters
    ----------
    out : str or Path
        The controller's folder of the search.
    name : str
        The controller (registry name or ``.npz`` path) whose knob is searched.
    workers : int
        Local worker processes per campaign (default 1: every chunk in this process on every
        CPU's physics thread, with no worker start-up, measured 2.1x faster than the default
        pool for a 200-run point of 3.1 s runs).
    chunk_size : int, optional
        Runs per chunk (default: every run of a point in one lockstep batch).
    warn : callable
        Receives the campaigns' warnings (a resume by other code, ...).

    """

    def __init__(self, out: str | Path, name: str, *, workers: int = 1,
                 chunk_size: int | None = None, warn: Callable[[str], None] = print) -> None:
        self.out, self.name, self.workers, self.warn = Path(out), name, workers, warn
        self.chunk_size = chunk_size
        #: Runs asked for, over every point (reused campaigns included).
        self.runs = 0
        #: One provenance record per campaign: folder, campaign seed, runs, code.
        self.campaigns: list[dict[str, object]] = []

    def min_h(self, scenario: Scenario, margin_m: float, runs: int, campaign_seed: int
              ) -> tuple[list[int], np.ndarray]:
        """The realization seeds and min h [m] (-inf for a failed run) of one point."""
        folder = self.out / proposal_folder(scenario) / f"seed{campaign_seed}"
        rows, provenance = point_rows(folder, scenario, self.name, margin_m, runs,
                                      campaign_seed, workers=self.workers,
                                      chunk_size=self.chunk_size or runs,
                                      threads=physics_threads(runs), warn=self.warn)
        self.runs += len(rows)
        self.campaigns.append({"campaign": provenance["campaign"], "campaign_seed": campaign_seed,
                               "runs": runs, "code": provenance["code"]})
        seeds = [int(r["seed"]) for r in rows]
        return seeds, as_min_h([None if r.get("diverged") else r.get("min_h_m") for r in rows])

    def evaluator(self, margin_m: float, runs: int, campaign_seed: int) -> Evaluate:
        """``evaluate(scenario, seeds)`` of :mod:`testbed.study.frontier.rare` on campaigns.

        ``seeds`` must be the realization seeds of ``runs`` runs of ``campaign_seed``.
        """
        expected = campaign_seeds(Scenario(name="seeds"), runs, campaign_seed)

        def evaluate(scenario: Scenario, seeds: Sequence[int]) -> np.ndarray:
            if [int(s) for s in seeds] != expected:
                raise TestbedError(f"the campaign evaluator runs the {runs} seeds of campaign "
                                   f"seed {campaign_seed}, got {len(seeds)} other seeds")
            return self.min_h(scenario, margin_m, runs, campaign_seed)[1]

        return evaluate


class IdealRuns(PointRuns):
    """The belief-aware ideal in :class:`PointRuns`' place: min h in closed form, no campaign.

    Its min h is a function of the belief draw alone
    (:func:`testbed.study.frontier.ideal.ideal_study`), so the same seeds give the same
    numbers as a campaign would, at no simulation cost; the search treats it like any design.
    """

    def __init__(self) -> None:
        super().__init__(Path("."), "ideal")

    def min_h(self, scenario: Scenario, margin_m: float, runs: int, campaign_seed: int
              ) -> tuple[list[int], np.ndarray]:
        """The seeds of ``runs`` runs of ``campaign_seed`` and the ideal's min h on them [m]."""
        seeds = campaign_seeds(scenario, runs, campaign_seed)
        self.runs += runs
        self.campaigns.append({"campaign": None, "campaign_seed": campaign_seed, "runs": runs,
                               "code": None})
        return seeds, np.asarray(ideal_study(scenario, seeds, [margin_m]).min_h_m[:, 0])
