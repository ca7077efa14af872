"""The campaign directory as a whole: its one writer, a chunk stored, every row read back, verified.

``DIR/campaign.json`` (:mod:`testbed.campaign.manifest`) and ``DIR/results/*.parquet``
(:mod:`testbed.campaign.parts`). Storing a chunk records its file's sha256 in the manifest
before the file appears; reading checks every file against that checksum, its own digest and the
runs its name stands for. A missing manifest is rebuilt from the chunk files. The names of
:mod:`testbed.campaign.parts` and :mod:`testbed.campaign.manifest` are re-exported here.

One writer at a time: a campaign (new or resumed) holds ``DIR/campaign.lock``
(:class:`CampaignLock`), an exclusive ``flock`` on a file that names its holder (pid, host,
start time). A second writer is refused in one line naming the holder. The kernel drops the lock
of a process that dies (SIGKILL included), so a lock file left behind is taken over by the next
writer, with one warning line naming the dead holder. :func:`lock_holder` tells a reader
(``summarize``) whether a campaign is writing, without holding the lock.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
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
from testbed.campaign.spec import LOCK, MANIFEST, Chunk
from testbed.errors import CampaignError, ResultsFileError

__all__ = [
    "LOCK", "CampaignLock", "Manifest", "atomic_write", "check_fits", "iter_parts",
    "load_manifest", "lock_holder", "manifest_from_parts", "open_manifest", "quarantine",
    "read_part", "read_results", "remove_tmp_files", "rows_to_table", "verified_part",
    "write_chunk", "write_manifest",
]
_PROBE_WAIT_S = 2.0  # a writer retries a lock held for an instant (a reader's probe) this long


def _alive(pid: Any) -> bool:
    """Whether process ``pid`` runs on this host (a zombie counts: it still holds its pid)."""
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # alive, another user's
    return True


def _holder(fd: int) -> dict[str, Any] | None:
    """What a lock file records of its holder (None: nothing readable)."""
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def describe_holder(holder: dict[str, Any] | None) -> str:
    """``pid 123 on host, started 2025-01-01T00:00:00Z`` (or what is known of it)."""
    if not holder:
        return "a process that has not recorded itself yet"
    return (f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}, started "
            f"{holder.get('started', '?')}")


class CampaignLock:
    """``with CampaignLock(out): ...`` writes ``out`` alone.

    On entry a CampaignError (one line, naming the holder) if another live process holds it.
    """

    def __init__(self, out: Path, warn: Callable[[str], None] = print) -> None:
        self.out, self.path, self.warn = Path(out), Path(out) / LOCK, warn
        self.fd: int | None = None

    def __enter__(self) -> CampaignLock:
        self.out.mkdir(parents=True, exist_ok=True)
        deadline = time.monotonic() + _PROBE_WAIT_S
        while self.fd is None:
            self._try(deadline)
        return self

    def _try(self, deadline: float) -> None:
        """One attempt: lock the file at ``self.path``, or wait a moment, or refuse."""
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        except FileExistsError:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CLOEXEC)
            except FileNotFoundError:
                return  # released and removed meanwhile: try again
        except OSError as exc:
            raise CampaignError(f"cannot lock {self.out} for writing ({exc.strerror}: "
                                f"{self.path})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = _holder(fd)
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise CampaignError(f"cannot lock {self.out} for writing ({exc.strerror}); "
                                    "use a local directory for --out") from None
            if time.monotonic() < deadline:  # maybe a reader's probe, or a holder starting up
                time.sleep(0.05)
                return
            raise CampaignError(
                f"{self.out} is in use: a campaign is writing it ({describe_holder(holder)}); "
                f"wait for it to end (or stop it), or choose another --out") from None
        if not _same_file(fd, self.path):  # its holder removed it as we locked it: start over
            os.close(fd)
            return
        previous = _holder(fd)
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
        os.fsync(fd)
        self.fd = fd
        if previous:
            self.warn(f"warning: took over the lock of {self.out} left by "
                      f"{describe_holder(previous)}, which is no longer running (killed or "
                      "crashed); its finished chunks are kept")

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.fd is None:
            return
        if _same_file(self.fd, self.path):
            self.path.unlink(missing_ok=True)  # still held: no one else can have locked it
        os.close(self.fd)
        self.fd = None


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except OSError:
        return False


def lock_holder(out: Path) -> dict[str, Any] | None:
    """The holder of ``out``'s lock if a campaign is writing ``out`` now, else None.

    A probe, never a wait: a shared lock tried and dropped at once (a writer starting at that
    instant retries). A lock file that cannot be opened (a read-only copy of another user's
    directory) is judged by its pid, on this host.
    """
    path = Path(out) / LOCK
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    except OSError:
        try:
            holder = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        live = (isinstance(holder, dict) and holder.get("host") == socket.gethostname()
                and _alive(holder.get("pid")))
        return holder if live else None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return _holder(fd) or {}
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None  # a lock file left by a dead writer: nobody holds it
    finally:
        os.close(fd)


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
        note = ""
        try:
            with CampaignLock(out, warn):  # written back only when no campaign writes ``out``
                write_manifest(out, manifest)
        except (CampaignError, OSError) as exc:
            note = f" (not written back: {exc})"
        warn(f"warning: {MANIFEST} was missing; rebuilt it from {len(manifest.checksums)} "
             f"results files" + (f" ({len(rejected)} not verified)" if rejected else "") + note)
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
