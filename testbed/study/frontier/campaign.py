"""Each frontier point as its own stored campaign: pinned, resumable, pooled, Ctrl-C safe.

A point (one controller at one knob value over the N campaign seeds) is the campaign of the one
controller ``NAME@M`` (:func:`controllers.registry.make_controller`: ``NAME`` with its knob at M
metres) under ``OUT/points/NAME@M/``. So the frontier gets what every campaign has
(:mod:`testbed.campaign`): chunks in lockstep on a worker pool of every CPU, each chunk stored as
it finishes, SIGINT/SIGTERM safe, and inputs pinned in the manifest: the controller (factory and
the sha256 of the stored files it loads), the resolved scenario's sha256 and the code (package
version and the sha256 of the testbed's sources). A later sweep into the same folder resumes
each point where it stopped, reuses finished points, and refuses a point whose controller files,
scenario or run count changed (choose another ``--out``); a resume by other code is named in a
warning, and each point's provenance (campaign folder, code) is kept in ``frontier.json``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from testbed.campaign.manifest import load_manifest
from testbed.campaign.run import MANIFEST, CampaignSpec, LocalExecutor, read_results, run_campaign
from testbed.scenarios import Scenario
from testbed.scenarios.names import plain_name

#: Subfolder of the frontier's output folder holding one campaign per point.
POINTS_DIR = "points"


def point_name(name: str, margin: float) -> str:
    """The controller of a point: ``NAME@M`` with M the knob [m] as Python writes the float."""
    return f"{name}@{float(margin)!r}"


def point_folder(out: str | Path, name: str, margin: float) -> Path:
    """``OUT/points/NAME@M``, one plain name (:func:`testbed.scenarios.names.plain_name`)."""
    return Path(out) / POINTS_DIR / plain_name(point_name(name, margin))


def point_rows(out: str | Path, scenario: Scenario, name: str, margin: float, runs: int,
               seed: int, *, workers: int | None = None, chunk_size: int | None = None,
               threads: int | None = None, progress: bool = False,
               warn: Callable[[str], None] = print
               ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run (or resume, or reuse) one point's campaign; its rows in seed order and provenance.

    ``workers`` = 1 runs the chunks in this process, each batch on every CPU's physics
    thread (no worker start-up: the right choice for many small campaigns); ``chunk_size``
    defaults to the campaign's (:func:`testbed.campaign.spec.default_chunk_size`); ``threads``
    is each batch's physics threads (default: the CPUs shared out among the workers).

    Raises
    ------
    CampaignError
        When the stored point's runs, seed, scenario or controller files differ from these.

    """
    where = point_folder(out, name, margin)
    spec = CampaignSpec(scenario, (point_name(name, margin),), runs, seed,
                        **({} if chunk_size is None else {"chunk_size": chunk_size}))
    run_campaign(where, spec, resume=(where / MANIFEST).exists(),
                 executor=LocalExecutor(workers, threads), progress=progress, warn=warn)
    rows = read_results(where).to_pylist()
    pins = load_manifest(where).pins
    return rows, {"campaign": str(where), "code": pins.get("code"),
                  "controller": pins["controllers"].get(point_name(name, margin))}
