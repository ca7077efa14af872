"""The manifest ``DIR/campaign.json``: the spec, the pins of its inputs and every chunk's checksum.

The manifest is rewritten atomically each time a chunk is stored (its sha256 goes in before
the chunk file is renamed into place). Every chunk file holds a copy of the spec and pins, so a
deleted or damaged manifest is rebuilt from the chunk files (:func:`manifest_from_parts`): the
checksums are then those of the chunk files that pass their own digest.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from testbed.campaign.parts import atomic_write, iter_parts, part_campaign, read_part
from testbed.campaign.pins import sha256_file
from testbed.campaign.spec import MANIFEST, SCHEMA_VERSION, CampaignSpec, Chunk
from testbed.errors import CampaignError, ResultsFileError, TestbedError


@dataclass
class Manifest:
    """A campaign as stored: what runs, what its inputs were, which chunk files are good.

    Attributes
    ----------
    spec : CampaignSpec
        What runs.
    pins : dict
        ``{"scenario_sha256": str, "controllers": {name: pin}}`` (:mod:`testbed.campaign.pins`).
    checksums : dict of str to str
        sha256 of every stored chunk file, by chunk name.

    """

    spec: CampaignSpec
    pins: dict[str, Any]
    checksums: dict[str, str] = field(default_factory=dict)

    def head(self) -> str:
        """JSON of the spec and pins (the copy each chunk file carries)."""
        return json.dumps({**self.spec.to_dict(), "pins": self.pins}, sort_keys=True)

    def chunks(self) -> list[Chunk]:
        """Every chunk, each building its controller from the pinned source."""
        return self.spec.chunks(self.pins["controllers"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``campaign.json``)."""
        return {**self.spec.to_dict(), "pins": self.pins, "checksums": dict(self.checksums)}

    @classmethod
    def from_dict(cls, data: Any, where: str, *, checksums: bool = True) -> Manifest:
        """Rebuild from :meth:`to_dict` output (or a chunk's copy: ``checksums=False``).

        Raises
        ------
        ResultsFileError
            On missing or malformed pins or checksums, or a bad spec.

        """
        if not isinstance(data, dict):
            raise ResultsFileError(f"{where}: expected a JSON object, got {type(data).__name__}")
        data = dict(data)
        pins, sums = data.pop("pins", None), data.pop("checksums", {} if not checksums else None)
        spec = CampaignSpec.from_dict(data, where)
        ok = (isinstance(pins, dict) and isinstance(pins.get("scenario_sha256"), str)
              and isinstance(pins.get("controllers"), dict)
              and set(pins["controllers"]) == set(spec.controllers)
              and all(isinstance(p, dict) and isinstance(p.get("files"), dict)
                      for p in pins["controllers"].values()))
        if not ok:
            raise ResultsFileError(f"{where}: missing or malformed 'pins'")
        if not isinstance(sums, dict) or not all(isinstance(v, str) for v in sums.values()):
            raise ResultsFileError(f"{where}: missing or malformed 'checksums'")
        return cls(spec, pins, dict(sums))


#: Key under which :func:`json_text` names the values it wrote as null (not finite).
NONFINITE = "nonfinite"


def json_text(data: dict[str, Any], *, indent: int | None = 2,
              default: Callable[[Any], Any] | None = None) -> str:
    """JSON text of ``data`` that every reader parses: never ``NaN`` or ``Infinity``.

    A number that is not finite is written as ``null``, and named under the top-level key
    ``"nonfinite"`` with what it was: ``{"min_clearance_m": null, ..., "nonfinite":
    {"min_clearance_m": "Infinity"}}`` (a nested key as its dotted path, a list item as
    ``key[i]``). numpy scalars and arrays become plain numbers and lists; anything else JSON
    cannot write goes to ``default``, as in :func:`json.dumps`.
    """
    flags: dict[str, str] = {}
    clean = _finite(data, "", flags)
    if flags:
        clean = {**clean, NONFINITE: flags}
    return json.dumps(clean, indent=indent, allow_nan=False, default=default) + "\n"


def _finite(value: Any, where: str, flags: dict[str, str]) -> Any:
    """``value`` with non-finite numbers replaced by None, each noted in ``flags``."""
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    if isinstance(value, dict):
        return {k: _finite(v, f"{where}.{k}" if where else str(k), flags)
                for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v, f"{where}[{i}]", flags) for i, v in enumerate(value)]
    if isinstance(value, float) and not math.isfinite(value):
        flags[where] = "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
        return None
    return value


def load_manifest(out: Path) -> Manifest:
    """The manifest stored in ``out/campaign.json``.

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
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        data = None
    version = data.get("schema_version") if isinstance(data, dict) else None
    if isinstance(version, int) and version < SCHEMA_VERSION:
        raise ResultsFileError(f"{path} was written by an older testbed (schema_version "
                               f"{version}, this one reads {SCHEMA_VERSION}: no pinned inputs or "
                               f"checksums); start a new campaign in another --out")
    try:
        return Manifest.from_dict(json.loads(path.read_text()), str(path))
    except (json.JSONDecodeError, UnicodeDecodeError, TestbedError) as exc:
        raise ResultsFileError(
            f"{path} is damaged ({exc}); the results are intact: recover with "
            f"`python -m testbed montecarlo --resume --out {out}`, which rebuilds it from the "
            f"copy stored in every results file"
        ) from exc


def write_manifest(out: Path, manifest: Manifest | CampaignSpec) -> None:
    """Write ``out/campaign.json`` atomically (a bare spec is pinned now, without chunks)."""
    if isinstance(manifest, CampaignSpec):
        from testbed.campaign.pins import make_pins

        manifest = Manifest(manifest, make_pins(manifest.scenario, manifest.controllers))
    text = json.dumps(manifest.to_dict(), indent=2, allow_nan=False) + "\n"  # finite scenario

    def write(tmp: Path) -> None:
        tmp.write_text(text)

    atomic_write(out / MANIFEST, write)


def check_fits(path: Path, table: pa.Table, chunks: dict[str, Chunk]) -> None:
    """Raise ResultsFileError unless ``table`` holds exactly the runs of chunk ``path.stem``."""
    from testbed.campaign.parts import recovery

    meta = table.schema.metadata or {}
    chunk = chunks.get(path.stem)
    expected = [] if chunk is None else [(chunk.controller, r, s)
                                         for r, s in zip(chunk.runs, chunk.seeds, strict=True)]
    found = list(zip(table["controller"].to_pylist(), table["run"].to_pylist(),
                     table["seed"].to_pylist(), strict=True))
    if found != expected or meta.get(b"chunk") != path.stem.encode():
        raise ResultsFileError(
            f"results file {path} does not hold the runs of chunk {path.stem} of this "
            f"campaign ({len(found)} rows, {len(expected)} expected); {recovery(path)}")


def adopt(part: Path, manifest: Manifest, chunks: dict[str, Chunk]) -> None:
    """Record the sha256 of a chunk file that has none, if it passes its digest and fits.

    Raises
    ------
    ResultsFileError
        If the file fails its digest, carries another campaign or holds other runs.

    """
    from testbed.campaign.parts import recovery

    table = read_part(part)
    if json.dumps(json.loads(part_campaign(table)), sort_keys=True) != manifest.head():
        raise ResultsFileError(f"results file {part} belongs to another campaign; "
                               f"{recovery(part)}")
    check_fits(part, table, chunks)
    manifest.checksums[part.stem] = sha256_file(part)


def manifest_from_parts(out: Path) -> tuple[Manifest, list[Path]] | None:
    """The manifest rebuilt from the chunk files; None if no chunk file verifies.

    The spec and pins are the copy in the first chunk file that passes its digest; every chunk
    file that passes its digest, carries the same copy and holds the runs its name says is
    adopted with its current sha256 (:func:`adopt`). Returns the manifest and the files not
    adopted.
    """
    manifest: Manifest | None = None
    chunks: dict[str, Chunk] = {}
    rejected = []
    for part in iter_parts(out):
        try:
            if manifest is None:
                copy = json.loads(part_campaign(read_part(part)))
                manifest = Manifest.from_dict(copy, str(part), checksums=False)
                chunks = {c.name: c for c in manifest.chunks()}
            adopt(part, manifest, chunks)
        except (TestbedError, ValueError, KeyError):
            rejected.append(part)
    return None if manifest is None else (manifest, rejected)
