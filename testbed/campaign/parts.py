"""Chunk files: typed Parquet tables that are written atomically and verify themselves.

A chunk's rows go to ``DIR/results/c<controller>-<chunk>.parquet``, written to a temporary file,
flushed to disk, hashed and renamed into place (the caller records the file's sha256 in the
manifest before the rename, :func:`write_part`), so a crash or Ctrl-C leaves only whole chunk
files (and maybe a temporary file, ignored and removed on resume). Each file also carries, in
its schema metadata, its chunk name, a copy of the campaign (spec and pins) and ``digest``: the
sha256 of that copy, the chunk name and the rows, and its pages carry Parquet's CRC checksums.
So a file checks itself even when the manifest is gone (:func:`read_part`). Damaged files are
moved to ``DIR/quarantine/``, never deleted.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from testbed.campaign.pins import sha256_file
from testbed.campaign.spec import QUARANTINE, RESULTS
from testbed.errors import ResultsFileError

_TMP_MARK = ".tmp-"
#: Arrow types of the columns whose type cannot be read off one value (None, empty lists).
_TYPES: dict[str, pa.DataType] = {
    "run": pa.int64(), "chunk": pa.int64(), "seed": pa.int64(), "scenario": pa.string(),
    "controller": pa.string(), "command_level": pa.string(), "failure": pa.string(),
    "collision": pa.bool_(), "safety_violation": pa.bool_(), "diverged": pa.bool_(),
    "mass_scale": pa.list_(pa.float64()), "inertia_scale": pa.list_(pa.float64()),
    "knob": pa.string(), "knob_m": pa.float64(), "label": pa.string(), "regime": pa.string(),
    "design_regime": pa.string(), "robot": pa.string(), "code_version": pa.string(),
}


def _arrow_type(key: str, values: Sequence[Any]) -> pa.DataType:
    """Arrow type of column ``key``: fixed for known keys, else read off its non-null values."""
    if key in _TYPES:
        return _TYPES[key]
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if present and all(isinstance(v, str) for v in present):
        return pa.string()
    if present and all(isinstance(v, (list, tuple)) for v in present):
        return pa.list_(pa.float64())
    return pa.float64()


def rows_to_table(rows: Sequence[dict[str, Any]], metadata: dict[str, str]) -> pa.Table:
    """A typed Arrow table of rows (columns in first-seen order, missing values null).

    Parameters
    ----------
    rows : sequence of dict
        Metrics rows (units in the key names).
    metadata : dict of str to str
        Schema metadata of the table.

    """
    keys: dict[str, None] = {}
    for row in rows:
        keys.update(dict.fromkeys(row))
    columns = {k: [r.get(k) for r in rows] for k in keys}
    schema = pa.schema([pa.field(k, _arrow_type(k, v)) for k, v in columns.items()],
                       metadata=metadata)
    return pa.Table.from_pydict(columns, schema=schema)


def digest(campaign: str, chunk: str, table: pa.Table) -> str:
    """sha256 of a chunk's campaign copy, name and rows (canonical JSON of every value)."""
    text = json.dumps(table.to_pylist(), sort_keys=True, separators=(",", ":"), allow_nan=True,
                      default=repr)
    return hashlib.sha256("\n".join((campaign, chunk, text)).encode()).hexdigest()


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], None],
                 before_rename: Callable[[Path], None] | None = None) -> None:
    """``write(tmp)`` then fsync and rename to ``path``: readers see all of it or none.

    Parameters
    ----------
    path : Path
        Final file.
    write : callable
        Writes the whole content to the temporary path it is given (same folder as ``path``).
    before_rename : callable, optional
        Called with the flushed temporary file just before it is renamed into place.

    """
    tmp = path.with_name(f".{path.name}{_TMP_MARK}{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        if before_rename is not None:
            before_rename(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    _fsync_dir(path.parent)


def iter_parts(out: Path) -> Iterator[Path]:
    """The chunk files under ``out/results``, sorted (temporary files left by a crash excluded)."""
    folder = out / RESULTS
    if folder.is_dir():
        yield from sorted(p for p in folder.glob("*.parquet") if _TMP_MARK not in p.name)


def write_part(out: Path, name: str, rows: list[dict[str, Any]], campaign: str,
               record: Callable[[str], None]) -> Path:
    """Store rows as chunk file ``name`` atomically; ``record(sha256)`` runs before the rename.

    Parameters
    ----------
    out : Path
        Campaign directory.
    name : str
        Chunk name (file stem).
    rows : list of dict
        The chunk's rows, in run order.
    campaign : str
        JSON of the campaign (spec and pins), copied into the file's metadata.
    record : callable
        Receives the finished file's sha256 (the manifest stores it before the file appears).

    """
    table = rows_to_table(rows, {"chunk": name, "campaign": campaign})
    table = table.replace_schema_metadata(
        {**table.schema.metadata, b"digest": digest(campaign, name, table).encode()})
    path = out / RESULTS / f"{name}.parquet"
    atomic_write(path, lambda tmp: pq.write_table(table, tmp, write_page_checksum=True),
                 lambda tmp: record(sha256_file(tmp)))
    return path


def recovery(path: Path) -> str:
    """The recovery phrase of a bad chunk file's error message."""
    return (f"recover with `python -m testbed montecarlo --resume --out {path.parent.parent}`, "
            f"which moves it to {QUARANTINE}/ and re-runs its runs")


def read_part(path: Path, checksum: str | None = None) -> pa.Table:
    """One chunk file, verified: its sha256 (when given), page checksums and digest.

    Parameters
    ----------
    path : Path
        The chunk file.
    checksum : str, optional
        The sha256 the manifest holds for it.

    Raises
    ------
    ResultsFileError
        With the file, what is wrong and the way to recover.

    """
    recover = recovery(path)
    if checksum is not None and (found := sha256_file(path)) != checksum:
        raise ResultsFileError(f"results file {path} fails its checksum (sha256 {found[:12]}..., "
                               f"campaign.json holds {checksum[:12]}...); {recover}")
    try:
        table = pq.read_table(path, page_checksum_verification=True)
    except (pa.ArrowException, OSError) as exc:
        reason = " ".join(str(exc).split())
        raise ResultsFileError(f"results file {path} is unreadable ({reason}); {recover}") from exc
    meta = table.schema.metadata or {}
    try:
        campaign, stored = meta[b"campaign"].decode(), meta[b"digest"].decode()
        ok = stored == digest(campaign, meta[b"chunk"].decode(), table)
    except Exception:  # noqa: BLE001 - a damaged schema can fail in many ways: not verified
        ok = False
    if not ok:
        raise ResultsFileError(f"results file {path} fails its content digest (its rows or "
                               f"metadata changed after it was written); {recover}")
    missing = [c for c in ("run", "controller", "seed") if c not in table.column_names]
    if missing:
        raise ResultsFileError(f"results file {path} lacks columns {missing}; {recover}")
    return table


def part_campaign(table: pa.Table) -> str:
    """The campaign JSON a chunk table (from :func:`read_part`) carries."""
    return (table.schema.metadata or {})[b"campaign"].decode()


def quarantine(out: Path, path: Path, reason: str) -> Path:
    """Move a bad file to ``out/quarantine/`` (never delete it), with the reason beside it.

    Returns
    -------
    Path
        Where the file went (numbered if a file of that name is already there).

    """
    folder = out / QUARANTINE
    folder.mkdir(exist_ok=True)
    target = folder / path.name
    n = 1
    while target.exists():
        target, n = folder / f"{path.stem}.{n}{path.suffix}", n + 1
    shutil.move(str(path), target)
    target.with_name(target.name + ".reason.txt").write_text(reason + "\n")
    return target


def remove_tmp_files(out: Path) -> None:
    """Delete the temporary files a crash left under ``out/results`` (never whole chunk files)."""
    for tmp in (out / RESULTS).glob(f"*{_TMP_MARK}*"):
        tmp.unlink()
