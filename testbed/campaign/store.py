"""The campaign directory as a whole: store a chunk, read every row back, verified.

``DIR/campaign.json`` (:mod:`testbed.campaign.manifest`) and ``DIR/results/*.parquet``
(:mod:`testbed.campaign.parts`). Storing a chunk records its file's sha256 in the manifest
before the file appears; reading checks every file against that checksum, its own digest and the
runs its name stands for. A missing manifest is rebuilt from the chunk files. The names of
:mod:`testbed.campaign.parts` and :mod:`testbed.campaign.manifest` are re-exported here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from testbed.campaign.manifest import (
    Manifest,
    check_fits,
    load_manifest,
    manifest_from_parts,
    write_manifest,
)
from testbed.campaign.parts import (
    atomic_write,
    iter_parts,
    quarantine,
    read_part,
    recovery,
    remove_tmp_files,
    rows_to_table,
    write_part,
)
from testbed.campaign.spec import MANIFEST, Chunk
from testbed.errors import CampaignError, ResultsFileError

__all__ = [
    "Manifest", "atomic_write", "check_fits", "iter_parts", "load_manifest", "manifest_from_parts",
    "open_manifest", "quarantine", "read_part", "read_results", "remove_tmp_files",
    "rows_to_table", "verified_part", "write_chunk", "write_manifest",
]


def open_manifest(out: Path, warn: Callable[[str], None] | None = None) -> Manifest:
    """The manifest of ``out``; when ``campaign.json`` was deleted, rebuilt from the chunks.

    Parameters
    ----------
    out : Path
        Campaign directory.
    warn : callable, optional
        Receives one line when the manifest was rebuilt; when given, the rebuilt manifest is
        also written to ``campaign.json``.

    Raises
    ------
    CampaignError
        If ``out`` holds neither a manifest nor a chunk file that verifies.
    ResultsFileError
        If the manifest is damaged (``--resume`` rebuilds it).

    """
    if (out / MANIFEST).exists() or not any(iter_parts(out)):
        return load_manifest(out)
    rebuilt = manifest_from_parts(out)
    if rebuilt is None:
        raise CampaignError(f"{out} holds no campaign: {MANIFEST} is missing and no results "
                            f"file holds a readable copy of it")
    manifest, rejected = rebuilt
    if warn is not None:
        write_manifest(out, manifest)
        warn(f"warning: {MANIFEST} was missing; rebuilt it from {len(manifest.checksums)} "
             f"results files" + (f" ({len(rejected)} not verified)" if rejected else ""))
    return manifest


def verified_part(path: Path, manifest: Manifest,
                  chunks: dict[str, Chunk] | None = None) -> pa.Table:
    """One chunk file checked against the manifest: checksum, digest and runs.

    Raises
    ------
    ResultsFileError
        With the file, what is wrong and the way to recover.

    """
    checksum = manifest.checksums.get(path.stem)
    if checksum is None:
        raise ResultsFileError(f"results file {path} has no checksum in {MANIFEST} (it is not "
                               f"a chunk this campaign stored); {recovery(path)}")
    table = read_part(path, checksum)
    check_fits(path, table, chunks or {c.name: c for c in manifest.chunks()})
    return table


def read_results(out: str | Path, manifest: Manifest | None = None) -> pa.Table:
    """Every row of the campaign in ``out``, verified; sorted by controller index and run.

    Parameters
    ----------
    out : str or Path
        Campaign directory.
    manifest : Manifest, optional
        Its manifest (default: read, or rebuilt in memory when ``campaign.json`` is missing).

    Raises
    ------
    ResultsFileError
        On a damaged manifest, or a chunk file that fails its checksum or digest, is
        unreadable or does not hold the runs its name says.

    """
    out = Path(out)
    manifest = manifest or open_manifest(out)
    chunks = {c.name: c for c in manifest.chunks()}
    tables = [verified_part(p, manifest, chunks) for p in iter_parts(out)]
    if not tables:
        return pa.table({"run": pa.array([], pa.int64())})
    table = pa.concat_tables(tables, promote_options="permissive")
    order = {name: i for i, name in enumerate(manifest.spec.controllers)}
    index = np.array([order[c] for c in table["controller"].to_pylist()])
    return table.take(np.lexsort((np.asarray(table["run"]), index)))


def write_chunk(out: Path, manifest: Manifest, chunk: Chunk,
                rows: list[dict[str, Any]]) -> Path:
    """Store a finished chunk's rows atomically; its sha256 enters the manifest first.

    Returns
    -------
    Path
        The chunk file, ``out/results/<chunk.name>.parquet``.

    """
    def record(sha256: str) -> None:
        manifest.checksums[chunk.name] = sha256
        write_manifest(out, manifest)

    return write_part(out, chunk.name, rows, manifest.head(), record)
