"""Clean interrupts: a campaign's SIGINT and SIGTERM as exceptions; file sets replaced whole.

While a campaign runs, both signals raise :class:`CampaignInterrupted` (a ``KeyboardInterrupt``)
at once, except inside :meth:`Interrupts.protected` (storing a chunk, starting a worker), where
the signal waits until the block ends. So an interrupt never tears a chunk file or the
manifest, and loses at most the runs in flight. The previous handlers come back afterwards.

A result of several files (a JSON, its Markdown, a figure, a replayable scenario) must never be
left a mix of two runs either. :func:`write_together` writes every file into a fresh folder
beside them, then moves each into place with ``os.replace``, SIGINT and SIGTERM held until the
last move (:func:`held`), so an interrupted write leaves the previous complete set (the staging
folder is removed) and a completed one the new set. Only a SIGKILL or a power cut during the
moves themselves (microseconds) can mix them; every set therefore names its run
(:data:`RUN_ID_FILE`), and :func:`check_together` refuses a folder whose files name two runs.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from testbed.errors import TestbedError

#: Signals that interrupt a campaign.
SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: The marker file of a set of result files: the run id its files belong to, one line.
RUN_ID_FILE = "run_id.txt"


class CampaignInterrupted(KeyboardInterrupt):
    """The campaign was stopped by a signal (``signum``); the finished chunks are stored."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Interrupts:
    """Signal handling of one campaign; use :func:`interrupts` to install it."""

    def __init__(self) -> None:
        self._depth = 0
        self._pending: int | None = None

    def handle(self, signum: int, frame: FrameType | None) -> None:
        """The handler: raise now, or remember the signal inside a protected block."""
        if self._depth:
            self._pending = signum
            return
        raise CampaignInterrupted(signum)

    @contextmanager
    def protected(self) -> Iterator[None]:
        """A block that a signal does not interrupt; it raises at the block's end instead."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if not self._depth and self._pending is not None:
            signum, self._pending = self._pending, None
            raise CampaignInterrupted(signum)


@contextmanager
def interrupts() -> Iterator[Interrupts]:
    """Install the campaign's handlers of SIGINT and SIGTERM (main thread only) for a block."""
    guard = Interrupts()
    if threading.current_thread() is not threading.main_thread():
        yield guard  # signals are delivered to the main thread only: nothing to install
        return
    previous = {s: signal.signal(s, guard.handle) for s in SIGNALS}
    try:
        yield guard
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextmanager
def held() -> Iterator[None]:
    """SIGINT and SIGTERM noted, not acted on, inside the block; raised again after it.

    For a write outside a campaign (:meth:`Interrupts.protected` is a campaign's own). Python
    handlers run on the main thread only, so elsewhere this holds nothing. (A signal
    mask would not do: another thread of the process, a BLAS or MuJoCo worker, takes it.)
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = {s: signal.signal(s, lambda signum, _frame: caught.append(signum))
           for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for signum in dict.fromkeys(caught):
            signal.raise_signal(signum)  # to the handler that was in place


def write_together(out: str | Path, writers: Mapping[str, Callable[[Path], object]],
                   run_id: str) -> dict[str, Path]:
    """Write files ``writers`` (name -> ``write(path)``) into ``out`` as one set of ``run_id``.

    Parameters
    ----------
    out : str or Path
        The folder (created if missing). Files of other names in it are left alone.
    writers : mapping
        Each file's name (a plain name, no folder) and the function that writes it to a path
        (what it returns is ignored).
    run_id : str
        The run the set belongs to; written to :data:`RUN_ID_FILE` last.

    Returns
    -------
    dict
        The path of every file by name, :data:`RUN_ID_FILE` included.

    Raises
    ------
    TestbedError
        A name is not a plain file name.

    """
    out = Path(out)
    for name in writers:
        if not name or Path(name).name != name or name in (".", "..", RUN_ID_FILE):
            raise TestbedError(f"a result file name must be a plain file name other than "
                               f"{RUN_ID_FILE!r}; got {name!r}")
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    try:
        for name, write in writers.items():
            write(stage / name)
        (stage / RUN_ID_FILE).write_text(run_id + "\n", encoding="utf-8")
        with held():
            (out / RUN_ID_FILE).unlink(missing_ok=True)  # no set is named while they move
            for name in writers:
                os.replace(stage / name, out / name)
            os.replace(stage / RUN_ID_FILE, out / RUN_ID_FILE)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return {**{name: out / name for name in writers}, RUN_ID_FILE: out / RUN_ID_FILE}


def run_id_line(run_id: str) -> str:
    """The line by which a text file of a set names its run: ``Run id: `RUN_ID`.``."""
    return f"Run id: `{run_id}`."


def named_run(path: str | Path) -> str | None:
    """The run id ``path`` names in its :func:`run_id_line`; None without one (or no file)."""
    try:
        match = re.search(r"Run id: `([0-9a-f]{12})`", Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    return match.group(1) if match else None


def read_run_id(out: str | Path) -> str | None:
    """The run id of the set in ``out``; None when it has none (never written, or mid-move)."""
    try:
        return (Path(out) / RUN_ID_FILE).read_text(encoding="utf-8").strip() or None
    except FileNotFoundError:
        return None


def check_together(out: str | Path, found: Mapping[str, str | None]) -> str | None:
    """The set's run id, checked against the run id each file names (``found``: name -> id).

    The set's id is :data:`RUN_ID_FILE`'s; a folder without one (written before sets were
    named, or cut during its moves) is judged by its files alone: they must agree. A file
    that names no run (None) is not judged.

    Raises
    ------
    TestbedError
        A file names another run than the set, or the files name different runs.

    """
    named = {name: rid for name, rid in found.items() if rid is not None}
    want = read_run_id(out) or next(iter(named.values()), None)
    mixed = {name: rid for name, rid in named.items() if rid != want}
    if mixed:
        raise TestbedError(f"{out}: files of two runs are mixed: the set is run {want}, but "
                           + ", ".join(f"{n} is run {r}" for n, r in sorted(mixed.items()))
                           + "; rerun the command that made them")
    return want
