"""Monte Carlo campaigns: run or resume one, each finished chunk stored at once.

:func:`run_campaign` ties the parts together: :mod:`testbed.campaign.spec` (what runs),
:mod:`testbed.campaign.resume` (a new or reopened directory), :mod:`testbed.campaign.store`
(its crash-safe Parquet files), :mod:`testbed.campaign.executors` (local or Dask) and
:mod:`testbed.campaign.worker` (one chunk). The other names imported here are re-exported for
the importers of this module.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed.campaign.executors import DaskExecutor, LocalExecutor, available_cpus
from testbed.campaign.resume import prepare
from testbed.campaign.spec import DEFAULT_CHUNK_SIZE, MANIFEST, CampaignSpec, Chunk
from testbed.campaign.store import atomic_write, load_manifest, read_results, write_chunk
from testbed.campaign.worker import run_chunk

__all__ = [
    "DEFAULT_CHUNK_SIZE", "MANIFEST", "CampaignReport", "CampaignSpec", "Chunk", "DaskExecutor",
    "LocalExecutor", "atomic_write", "available_cpus", "load_manifest", "read_results",
    "run_campaign", "run_chunk",
]


@dataclass
class CampaignReport:
    """What a call to :func:`run_campaign` did.

    Attributes
    ----------
    spec : CampaignSpec
        The campaign (the stored one on resume).
    rows_written : int
        Rows (runs) stored by this call.
    rows_total : int
        Rows stored in the directory in all, now.
    chunks_run : int
        Chunks run and stored by this call.

    """

    spec: CampaignSpec
    rows_written: int
    rows_total: int
    chunks_run: int


def run_campaign(
    out: str | Path,
    spec: CampaignSpec | None = None,
    *,
    resume: bool = False,
    executor: LocalExecutor | DaskExecutor | None = None,
    progress: bool = True,
    on_chunk: Callable[[Chunk, Path], None] | None = None,
    warn: Callable[[str], None] = print,
) -> CampaignReport:
    """Run (or resume) a campaign into ``out``; each finished chunk is stored at once.

    Parameters
    ----------
    out : str or Path
        Campaign directory.
    spec : CampaignSpec, optional
        The campaign; may be None on ``resume`` (the stored one is used; if given it must match).
    resume : bool
        Continue the campaign in ``out``, running only the chunks not stored yet.
    executor : LocalExecutor or DaskExecutor, optional
        Where chunks run (default: a :class:`LocalExecutor`).
    progress : bool
        Show a progress bar of runs.
    on_chunk : callable, optional
        ``on_chunk(chunk, path)`` is called after each chunk file is in place.
    warn : callable
        Receives the warnings of a resume (quarantined or rebuilt files).

    Notes
    -----
    On Ctrl-C the chunks already stored stay valid; ``resume=True`` continues from them.

    """
    from tqdm import tqdm

    out = Path(out)
    spec, todo = prepare(out, spec, resume=resume, warn=warn)
    total = spec.runs * len(spec.controllers)
    done = total - sum(len(c.runs) for c in todo)
    report = CampaignReport(spec, 0, done, 0)
    bar = tqdm(total=total, initial=done, unit="run", disable=not progress, smoothing=0.1,
               desc=f"{spec.scenario.name}")

    def store(chunk: Chunk, rows: list[dict[str, Any]]) -> None:
        path = write_chunk(out, spec, chunk, rows)
        report.rows_written += len(rows)
        report.rows_total += len(rows)
        report.chunks_run += 1
        bar.update(len(rows))
        if on_chunk is not None:
            on_chunk(chunk, path)

    try:
        (executor or LocalExecutor()).run(todo, store)
    finally:
        bar.close()
    return report
