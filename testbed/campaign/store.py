"""The campaign directory: manifest and Parquet chunk files that survive crashes.

A chunk's rows go to ``DIR/results/c<controller>-<chunk>.parquet``, written to a temporary
file, flushed to disk and renamed into place. A crash or Ctrl-C leaves only whole chunk files
(and maybe a temporary file, ignored and removed), so a resume (:mod:`testbed.campaign.resume`)
re-runs exactly the missing chunks, with the same composition, and no row is ever written
twice. Every chunk file carries a copy of the manifest in its metadata; damaged files are moved
to ``DIR/quarantine/``, never deleted.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from testbed.campaign.spec import MANIFEST, QUARANTINE, RESULTS, CampaignSpec, Chunk
from testbed.errors import CampaignError, ResultsFileError, TestbedError

_TMP_MARK = ".tmp-"
#: Arrow types of the columns whose type cannot be read off one value (None, empty lists).
_TYPES: dict[str, pa.DataType] = {
    "run": pa.int64(), "chunk": pa.int64(), "seed": pa.int64(), "scenario": pa.string(),
    "controller": pa.string(), "command_level": pa.string(), "failure": pa.string(),
    "collision": pa.bool_(), "safety_violation": pa.bool_(), "diverged": pa.bool_(),
    "mass_scale": pa.list_(pa.float64()), "inertia_scale": pa.list_(pa.float64()),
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


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` then fsync and rename to ``path``: readers see all of it or none.

    Parameters
    ----------
    path : Path
        Final file.
    write : callable
        Writes the whole content to the temporary path it is given (same folder as ``path``).

    """
    tmp = path.with_name(f".{path.name}{_TMP_MARK}{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def iter_parts(out: Path) -> Iterator[Path]:
    """The chunk files under ``out/results``, sorted (temporary files left by a crash excluded)."""
    folder = out / RESULTS
    if folder.is_dir():
        yield from sorted(p for p in folder.glob("*.parquet") if _TMP_MARK not in p.name)


def read_part(path: Path, spec: CampaignSpec | None = None) -> pa.Table:
    """One chunk file, checked: readable, identifying columns, rows that fit the campaign.

    Parameters
    ----------
    path : Path
        The chunk file.
    spec : CampaignSpec, optional
        When given, the rows must be exactly the runs of the chunk named by the file.

    Raises
    ------
    ResultsFileError
        With the file, what is wrong and the way to recover.

    """
    recover = (f"recover with `python -m testbed montecarlo --resume --out {path.parent.parent}`"
               f", which moves it to {QUARANTINE}/ and re-runs its runs")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise ResultsFileError(f"results file {path} is unreadable ({exc}); {recover}") from exc
    missing = [c for c in ("run", "controller", "seed") if c not in table.column_names]
    if missing:
        raise ResultsFileError(f"results file {path} lacks columns {missing}; {recover}")
    if spec is not None:
        _check_fits(path, table, spec, recover)
    return table


def _check_fits(path: Path, table: pa.Table, spec: CampaignSpec, recover: str) -> None:
    """Raise ResultsFileError unless ``table`` holds the runs of chunk ``path.stem`` of ``spec``."""
    meta = table.schema.metadata or {}
    chunk = {c.name: c for c in spec.chunks()}.get(path.stem)
    expected = [] if chunk is None else [(chunk.controller, r, s)
                                         for r, s in zip(chunk.runs, chunk.seeds, strict=True)]
    found = list(zip(table["controller"].to_pylist(), table["run"].to_pylist(),
                     table["seed"].to_pylist(), strict=True))
    if found != expected or meta.get(b"chunk") != path.stem.encode():
        raise ResultsFileError(
            f"results file {path} does not hold the runs of chunk {path.stem} of this "
            f"campaign ({len(found)} rows, {len(expected)} expected); {recover}")


def read_results(out: str | Path) -> pa.Table:
    """Every row of the campaign in ``out``, checked; sorted by controller index and run.

    Raises
    ------
    ResultsFileError
        On an unreadable manifest or chunk file, or rows that do not fit the campaign.

    """
    out = Path(out)
    spec = load_manifest(out)
    tables = [read_part(p, spec) for p in iter_parts(out)]
    if not tables:
        return pa.table({"run": pa.array([], pa.int64())})
    table = pa.concat_tables(tables, promote_options="permissive")
    order = {name: i for i, name in enumerate(spec.controllers)}
    index = np.array([order[c] for c in table["controller"].to_pylist()])
    return table.take(np.lexsort((np.asarray(table["run"]), index)))


def load_manifest(out: Path) -> CampaignSpec:
    """The campaign spec stored in ``out/campaign.json``.

    Raises
    ------
    CampaignError
        If ``out`` holds no manifest.
    ResultsFileError
        If it is damaged (the message names the recovery: ``--resume`` rebuilds it from the copy
        in every chunk file).

    """
    path = out / MANIFEST
    if not path.is_file():
        raise CampaignError(f"{out} holds no campaign ({MANIFEST} missing)")
    try:
        return CampaignSpec.from_dict(json.loads(path.read_text()), str(path))
    except (json.JSONDecodeError, UnicodeDecodeError, TestbedError) as exc:
        raise ResultsFileError(
            f"{path} is damaged ({exc}); the results are intact: recover with "
            f"`python -m testbed montecarlo --resume --out {out}`, which rebuilds it from the "
            f"copy stored in every results file"
        ) from exc


def manifest_from_parts(out: Path) -> CampaignSpec | None:
    """The spec copied into the first readable chunk file's metadata; None if there is none."""
    for part in iter_parts(out):
        try:
            meta = pq.read_schema(part).metadata or {}
            return CampaignSpec.from_dict(json.loads(meta[b"campaign"]), str(part))
        except (pa.ArrowException, OSError, KeyError, ValueError, TestbedError):
            continue
    return None


def write_manifest(out: Path, spec: CampaignSpec) -> None:
    """Write ``out/campaign.json`` atomically."""
    text = json.dumps(spec.to_dict(), indent=2) + "\n"

    def write(tmp: Path) -> None:
        tmp.write_text(text)

    atomic_write(out / MANIFEST, write)


def write_chunk(out: Path, spec: CampaignSpec, chunk: Chunk, rows: list[dict[str, Any]]) -> Path:
    """Store a finished chunk's rows atomically, with the manifest in its metadata.

    Returns
    -------
    Path
        The chunk file, ``out/results/<chunk.name>.parquet``.

    """
    meta = {"chunk": chunk.name, "campaign": json.dumps(spec.to_dict())}
    table = rows_to_table(rows, meta)
    path = out / RESULTS / f"{chunk.name}.parquet"
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))
    return path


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
