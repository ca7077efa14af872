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
from testbed.campaign.resume import Plan, prepare
from testbed.campaign.signals import CampaignInterrupted, Interrupts, interrupts
from testbed.campaign.spec import DEFAULT_CHUNK_SIZE, MANIFEST, CampaignSpec, Chunk
from testbed.campaign.store import (
    CampaignLock,
    atomic_write,
    load_manifest,
    read_results,
    write_chunk,
)
from testbed.campaign.worker import run_chunk

__all__ = [
    "DEFAULT_CHUNK_SIZE", "MANIFEST", "CampaignInterrupted", "CampaignReport", "CampaignSpec",
    "Chunk", "DaskExecutor", "LocalExecutor", "atomic_write", "available_cpus", "load_manifest",
    "read_results", "run_campaign", "run_chunk",
]


@dataclass
class CampaignReport:
    """What a call to :func:`run_campaign` did.

    Attributes
    ----------
    spec : CampaignSpec
        The campaign (the stored one on resume).
    rows_written : int
        Rows (runs) stored by this call, re-run failed runs included.
    rows_total : int
        Rows stored in the directory in all, now.
    chunks_run : int
        Chunks run and stored by this call.
    retried : int
        Failed runs re-run by this call (``retry_failed``).

    """

    spec: CampaignSpec
    rows_written: int
    rows_total: int
    chunks_run: int
    retried: int = 0


def run_campaign(
    out: str | Path,
    spec: CampaignSpec | None = None,
    *,
    resume: bool = False,
    retry_failed: bool = False,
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
        Continue the campaign in ``out``, running only the chunks not stored yet (refused when a
        pinned input changed: see :mod:`testbed.campaign.pins`).
    retry_failed : bool
        With ``resume``: also re-run the failed runs of the stored chunks and replace their rows.
    executor : LocalExecutor or DaskExecutor, optional
        Where chunks run (default: a :class:`LocalExecutor`).
    progress : bool
        Show a progress bar of runs.
    on_chunk : callable, optional
        ``on_chunk(chunk, path)`` is called after each chunk file is in place.
    warn : callable
        Receives the warnings of a resume (quarantined or rebuilt files).

    Raises
    ------
    CampaignError
        If another process is writing ``out`` (its lock, ``campaign.lock``, names the holder),
        and every refusal of :func:`testbed.campaign.resume.prepare`.
    CampaignInterrupted
        On SIGINT or SIGTERM (a ``KeyboardInterrupt``): every finished chunk is stored, the
        workers are gone, and ``resume=True`` continues from the stored chunks.

    """
    out = Path(out)
    with CampaignLock(out, warn):  # one writer: a second campaign into ``out`` is refused
        return _run_locked(out, spec, resume, retry_failed, executor, progress, on_chunk, warn)


def _run_locked(out: Path, spec: CampaignSpec | None, resume: bool, retry_failed: bool,
                executor: LocalExecutor | DaskExecutor | None, progress: bool,
                on_chunk: Callable[[Chunk, Path], None] | None,
                warn: Callable[[str], None]) -> CampaignReport:
    """:func:`run_campaign` with the directory's lock held."""
    from tqdm import tqdm

    plan = prepare(out, spec, resume=resume, retry_failed=retry_failed, warn=warn)
    spec = plan.manifest.spec
    total = spec.runs * len(spec.controllers)
    todo = sorted(plan.todo, key=lambda c: (c.index, c.controller_index))  # controllers abreast
    retried = sum(len(c.runs) for c in todo if c.name in plan.stored)
    stored = total - sum(len(c.runs) for c in todo if c.name not in plan.stored)
    report = CampaignReport(spec, 0, stored, 0, retried)
    bar = tqdm(total=total, initial=stored - retried, unit="run", disable=not progress,
               smoothing=0.1, desc=f"{spec.scenario.name}, all {len(spec.controllers)} "
               "controllers")  # one bar, its ETA the whole campaign's
    try:
        with interrupts() as guard:
            store = _Store(out, plan, report, bar, guard, on_chunk)
            (executor or LocalExecutor()).run(todo, store, guard.protected)
    finally:
        bar.close()
    return report


class _Store:
    """``on_done`` of a campaign: store a finished chunk (signals wait), count it, report it."""

    def __init__(self, out: Path, plan: Plan, report: CampaignReport, bar: Any,
                 guard: Interrupts, on_chunk: Callable[[Chunk, Path], None] | None) -> None:
        self.out, self.plan, self.report, self.bar = out, plan, report, bar
        self.guard, self.on_chunk = guard, on_chunk

    def __call__(self, chunk: Chunk, rows: list[dict[str, Any]]) -> None:
        from testbed.runner.provenance import code_version

        for row in rows:  # the code this process runs, one version for every chunk it stores
            row["code_version"] = code_version()
        old = self.plan.stored.get(chunk.name)
        if old is not None:  # re-run failed runs: replace their rows in the stored chunk
            new = {r["run"]: r for r in rows}
            merged = [new.get(r["run"], r) for r in old]
        else:
            merged = rows
        with self.guard.protected():
            path = write_chunk(self.out, self.plan.manifest, chunk, merged)
        self.report.rows_written += len(rows)
        self.report.rows_total += 0 if old is not None else len(rows)
        self.report.chunks_run += 1
        self.bar.update(len(rows))
        if self.on_chunk is not None:
            self.on_chunk(chunk, path)
