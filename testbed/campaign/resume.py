"""Opening a campaign directory: a new campaign, or the resume of a stored one.

A new campaign pins its inputs (:mod:`testbed.campaign.pins`). On resume the stored spec wins,
the pinned inputs must be unchanged, a deleted or damaged manifest is rebuilt from the copy in
the chunk files, crash debris is removed and chunk files that fail their checksum or digest are
quarantined; what is left to run is every chunk without a good file (and, with
``retry_failed``, the failed runs of the stored chunks), so no row is ever stored twice.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from testbed.campaign.manifest import Manifest, adopt, manifest_from_parts, write_manifest
from testbed.campaign.parts import iter_parts, quarantine, remove_tmp_files
from testbed.campaign.pins import code_pin, describe_changes, make_pins, repin
from testbed.campaign.spec import MANIFEST, QUARANTINE, RESULTS, CampaignSpec, Chunk
from testbed.campaign.store import load_manifest, verified_part
from testbed.errors import CampaignError, ResultsFileError


@dataclass
class Plan:
    """What a call to :func:`prepare` found and what is left to run.

    Attributes
    ----------
    manifest : Manifest
        The campaign (the stored one on resume).
    todo : list of Chunk
        Chunks to run: whole missing chunks, and failed runs of stored chunks to re-run.
    stored : dict of str to list of dict
        The stored rows of each chunk whose failed runs re-run (merged with the new rows).

    """

    manifest: Manifest
    todo: list[Chunk]
    stored: dict[str, list[dict[str, Any]]] = field(default_factory=dict)


def prepare(out: Path, spec: CampaignSpec | None, *, resume: bool, retry_failed: bool = False,
            warn: Callable[[str], None] = print) -> Plan:
    """Create or reopen a campaign directory; returns the campaign and what is left to run.

    Raises
    ------
    CampaignError
        On a new campaign in a used directory (or without a spec), nothing to resume, a ``spec``
        that differs from the stored one, or a pinned input (controller file, stored controller
        data, package version, scenario) that changed since the campaign started.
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
        if retry_failed:
            raise CampaignError("--retry-failed re-runs the failed runs of a stored campaign; "
                                "it needs --resume")
        manifest = Manifest(spec, make_pins(spec.scenario, spec.controllers))
        write_manifest(out, manifest)
        (out / RESULTS).mkdir(exist_ok=True)
        return Plan(manifest, manifest.chunks())
    if not has_campaign:
        raise CampaignError(f"nothing to resume in {out}: it holds no campaign")
    manifest = _stored(out, warn)
    _check_unchanged(out, manifest, spec, warn)
    done = _sweep(out, manifest, warn)
    write_manifest(out, manifest)
    plan = Plan(manifest, [c for c in manifest.chunks() if c.name not in done])
    if retry_failed:
        _add_failed(out, plan, done)
    return plan


def _stored(out: Path, warn: Callable[[str], None]) -> Manifest:
    """The manifest of ``out``; a deleted or damaged one is rebuilt from the chunk files."""
    try:
        return load_manifest(out)
    except (ResultsFileError, CampaignError) as exc:
        rebuilt = manifest_from_parts(out)
        if rebuilt is None:
            raise
        damaged = (out / MANIFEST).exists()
        if damaged:
            quarantine(out, out / MANIFEST, str(exc))
        write_manifest(out, rebuilt[0])
        warn(f"warning: {MANIFEST} was {'damaged' if damaged else 'missing'}; rebuilt it from "
             f"the results files" + (f" (old copy in {QUARANTINE}/)" if damaged else ""))
        return rebuilt[0]


def _check_unchanged(out: Path, manifest: Manifest, spec: CampaignSpec | None,
                     warn: Callable[[str], None]) -> None:
    """Refuse other settings than the stored ones, and pinned inputs that changed."""
    stored = manifest.spec
    if spec is not None and spec != stored:
        raise CampaignError(f"--resume with other settings than the campaign in {out}: "
                            f"{_differences(stored, spec)}")
    changes = describe_changes(manifest.pins, repin(manifest.pins, stored.scenario))
    if changes:
        raise CampaignError(f"cannot resume {out}: since the campaign started, "
                            f"{'; '.join(changes)}; restore it or start a new campaign")
    code, now = manifest.pins.get("code"), code_pin()
    if code is not None and code != now:
        warn(f"warning: resuming {out} with other code than it started with (source sha256 "
             f"{code['source_sha256'][:12]} -> {now['source_sha256'][:12]}): the stored chunks "
             "keep their results")


def _sweep(out: Path, manifest: Manifest, warn: Callable[[str], None]) -> set[str]:
    """Remove crash debris, quarantine bad chunk files; returns the names of the good chunks.

    A chunk file without a checksum (written by this campaign, adopted when the manifest was
    rebuilt from other files) is adopted when it passes its own digest.
    """
    remove_tmp_files(out)
    chunks, done = {c.name: c for c in manifest.chunks()}, set()
    for part in iter_parts(out):
        try:
            if part.stem not in manifest.checksums:
                adopt(part, manifest, chunks)
            verified_part(part, manifest, chunks)
            done.add(part.stem)
        except ResultsFileError as exc:
            manifest.checksums.pop(part.stem, None)
            moved = quarantine(out, part, str(exc))
            warn(f"warning: {part.name} failed verification; moved to {moved}, its runs run again")
    for name in set(manifest.checksums) - done:
        del manifest.checksums[name]  # recorded, but the file never landed (crash) or is gone
    return done


def _add_failed(out: Path, plan: Plan, done: set[str]) -> None:
    """Add the failed (raised, not diverged) runs of every stored chunk to the plan."""
    chunks = {c.name: c for c in plan.manifest.chunks()}
    for name in sorted(done):
        rows = verified_part(out / RESULTS / f"{name}.parquet", plan.manifest, chunks).to_pylist()
        failed = {r["run"] for r in rows if r.get("failure") is not None and not r.get("diverged")}
        if failed:
            plan.todo.append(chunks[name].only(failed))
            plan.stored[name] = rows


def _differences(stored: CampaignSpec, given: CampaignSpec) -> str:
    """What differs between two specs, one phrase per setting (for error messages)."""
    out = []
    for key in ("controllers", "runs", "seed", "chunk_size"):
        a, b = getattr(stored, key), getattr(given, key)
        if a != b:
            out.append(f"{key.replace('_', ' ')} stored {list(a) if key == 'controllers' else a}"
                       f", given {list(b) if key == 'controllers' else b}")
    old, new = stored.scenario.to_dict(), given.scenario.to_dict()
    fields = [k for k in old if old[k] != new.get(k)]
    if fields:
        out.append("scenario differs in " + ", ".join(
            f"{k} ({old[k]!r} stored, {new.get(k)!r} given)" for k in fields))
    return "; ".join(out)
