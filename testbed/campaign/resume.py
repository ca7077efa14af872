"""Opening a campaign directory: a new campaign, or the resume of a stored one.

On resume the stored spec wins, a damaged manifest is rebuilt from the copy in the chunk files,
crash debris is removed and damaged chunk files are quarantined; what is left to run is every
chunk without a good file, so no row is ever written twice.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from testbed.campaign.spec import MANIFEST, QUARANTINE, RESULTS, CampaignSpec, Chunk
from testbed.campaign.store import (
    iter_parts,
    load_manifest,
    manifest_from_parts,
    quarantine,
    read_part,
    remove_tmp_files,
    write_manifest,
)
from testbed.errors import CampaignError, ResultsFileError


def prepare(out: Path, spec: CampaignSpec | None, *, resume: bool,
            warn: Callable[[str], None] = print) -> tuple[CampaignSpec, list[Chunk]]:
    """Create or reopen a campaign directory; returns the spec and the chunks still to run.

    On ``resume`` the stored spec wins (``spec`` may be None; if given it must match),
    temporary files of a crash are removed, unreadable chunk files are quarantined (with a
    warning) and their chunks run again. Without ``resume`` the directory must hold no campaign.

    Raises
    ------
    CampaignError
        On a new campaign in a used directory (or without a spec), nothing to resume, or a
        ``spec`` that differs from the stored one.
    ResultsFileError
        If the manifest is damaged and no chunk file holds a readable copy.

    """
    out.mkdir(parents=True, exist_ok=True)
    has_campaign = (out / MANIFEST).exists() or any(iter_parts(out))
    if not resume:
        if has_campaign:
            raise CampaignError(f"{out} already holds a campaign; pass --resume to continue it "
                                "or choose another --out")
        if spec is None:
            raise CampaignError("a new campaign needs controllers, runs and a scenario")
        write_manifest(out, spec)
        (out / RESULTS).mkdir(exist_ok=True)
        return spec, spec.chunks()
    if not has_campaign:
        raise CampaignError(f"nothing to resume in {out}: it holds no campaign")
    stored = _stored_spec(out, warn)
    if spec is not None and spec != stored:
        raise CampaignError(f"--resume with other settings than the campaign in {out}: stored "
                            f"{_describe(stored)}, given {_describe(spec)}")
    done = _sweep(out, stored, warn)
    return stored, [c for c in stored.chunks() if c.name not in done]


def _stored_spec(out: Path, warn: Callable[[str], None]) -> CampaignSpec:
    """The manifest of ``out``; a damaged one is quarantined and rebuilt from the chunk files."""
    try:
        return load_manifest(out)
    except ResultsFileError as exc:
        rebuilt = manifest_from_parts(out)
        if rebuilt is None:
            raise
        quarantine(out, out / MANIFEST, str(exc))
        write_manifest(out, rebuilt)
        warn(f"warning: {MANIFEST} was damaged; rebuilt it from the results files "
             f"(old copy in {QUARANTINE}/)")
        return rebuilt


def _sweep(out: Path, spec: CampaignSpec, warn: Callable[[str], None]) -> set[str]:
    """Remove crash debris, quarantine bad chunk files; returns the names of the good chunks."""
    remove_tmp_files(out)
    done = set()
    for part in iter_parts(out):
        try:
            read_part(part, spec)
            done.add(part.stem)
        except ResultsFileError as exc:
            moved = quarantine(out, part, str(exc))
            warn(f"warning: {part.name} is unreadable; moved to {moved}, its runs run again")
    return done


def _describe(spec: CampaignSpec) -> str:
    """One line naming every setting of ``spec`` (for error messages)."""
    return (f"scenario {spec.scenario.name!r}, controllers {list(spec.controllers)}, "
            f"runs {spec.runs}, seed {spec.seed}, chunk size {spec.chunk_size}")
