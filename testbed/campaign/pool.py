"""A small process pool for chunks that never outlives its campaign.

Each worker is a spawned process holding one end of a pipe: it receives a chunk, runs
:func:`testbed.campaign.worker.run_chunk` and sends the rows back. Workers ignore SIGINT (a
Ctrl-C reaches the whole process group; the main process decides) and exit when their parent
dies: a daemon thread polls ``os.getppid()`` twice a second, backed by Linux's parent-death
signal. The main process waits on the pipes with a timeout, so a signal is handled within a
fraction of a second; closing the pool kills the workers (the chunks in flight are lost, every
finished chunk has been delivered). A worker that dies is replaced and its chunk resubmitted,
a bounded number of times.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from testbed.campaign.spec import Chunk
from testbed.errors import CampaignError, TestbedError

#: Seconds between a worker's checks that its parent is alive.
PARENT_POLL_S = 0.5
#: Called with each finished chunk and its rows.
OnDone = Callable[[Chunk, list[dict[str, Any]]], None]


def _watch_parent(parent: int) -> None:
    """Exit the process as soon as its parent is gone (runs in a daemon thread)."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(70)


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (best effort, Linux only)."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


def serve(conn: Any, parent: int) -> None:
    """A worker's main function: run the chunks it receives until the pipe closes."""
    from testbed.campaign.worker import run_chunk

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        key, chunk, nthread = task
        try:
            reply: tuple[Any, ...] = ("rows", key, run_chunk(chunk, nthread))
        except TestbedError as exc:
            reply = ("error", key, f"chunk {chunk.name}: {exc}")
        except Exception as exc:  # noqa: BLE001 - reported to the main process, which stops
            reply = ("error", key, f"chunk {chunk.name}: {type(exc).__name__}: {exc}")
        conn.send(reply)


class _Worker:
    """One worker process and the main process's end of its pipe."""

    def __init__(self, context: Any) -> None:
        self.conn, child = context.Pipe(duplex=True)
        self.process = context.Process(target=serve, args=(child, os.getpid()), daemon=True,
                                       name="campaign-worker")
        self.process.start()
        child.close()
        self.chunk: Chunk | None = None

    def stop(self) -> None:
        """Kill the process at once and reap it."""
        if self.process.is_alive():
            self.process.kill()
        self.process.join(2.0)
        self.conn.close()


class WorkerPool:
    """``size`` worker processes running chunks; use as a context manager (exit kills them).

    Parameters
    ----------
    size : int
        Worker processes (>= 1).
    nthread : int
        Physics threads of each chunk's lockstep batch.
    retries : int
        Times a chunk is resubmitted after its worker died.
    protect : callable, optional
        A context-manager factory that defers signals (worker starts run inside it).

    """

    def __init__(self, size: int, nthread: int = 1, retries: int = 2,
                 protect: Callable[[], Any] | None = None) -> None:
        import multiprocessing

        self.size, self.nthread, self.retries = size, nthread, retries
        self._context = multiprocessing.get_context("spawn")  # no fork of a threaded process
        self._protect = protect or contextlib.nullcontext
        self.workers: list[_Worker] = []

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def pids(self) -> list[int]:
        """Process ids of the live workers."""
        return [w.process.pid for w in self.workers if w.process.pid is not None]

    def close(self) -> None:
        """Kill every worker (chunks in flight are lost; finished ones were delivered)."""
        with self._protect():  # a second Ctrl-C must not leave a worker running
            workers, self.workers = self.workers, []
            for worker in workers:
                worker.stop()

    def run(self, chunks: Sequence[Chunk], on_done: OnDone) -> None:
        """Run every chunk, calling ``on_done(chunk, rows)`` in this process as each finishes.

        Raises
        ------
        CampaignError
            When a chunk raised in its worker, or lost its worker more than ``retries`` times.

        """
        from multiprocessing.connection import wait

        pending, tries = deque(chunks), dict.fromkeys((c.name for c in chunks), 0)
        while pending or any(w.chunk is not None for w in self.workers):
            self._assign(pending)
            busy = {w.conn: w for w in self.workers if w.chunk is not None}
            sentinels = {w.process.sentinel: w for w in busy.values()}
            for ready in wait([*busy, *sentinels], timeout=0.5):
                worker = busy.get(ready) or sentinels[ready]
                if worker in self.workers and worker.chunk is not None:
                    self._receive(worker, pending, tries, on_done)

    def _assign(self, pending: deque[Chunk]) -> None:
        """Give each idle worker a chunk, starting workers up to ``size``."""
        while pending:
            idle = [w for w in self.workers if w.chunk is None]
            if not idle and len(self.workers) < self.size:
                with self._protect():
                    self.workers.append(_Worker(self._context))
                continue
            if not idle:
                return
            chunk = pending.popleft()
            try:
                idle[0].conn.send((chunk.name, chunk, self.nthread))
                idle[0].chunk = chunk
            except OSError:  # the idle worker is gone: replace it
                pending.appendleft(chunk)
                idle[0].stop()
                self.workers.remove(idle[0])

    def _receive(self, worker: _Worker, pending: deque[Chunk], tries: dict[str, int],
                 on_done: OnDone) -> None:
        """Deliver the worker's finished chunk, or resubmit it when the worker died."""
        chunk = worker.chunk
        assert chunk is not None
        try:
            kind, _, payload = worker.conn.recv()
        except (EOFError, OSError):
            worker.chunk = None
            worker.stop()
            self.workers.remove(worker)
            tries[chunk.name] += 1
            if tries[chunk.name] > self.retries:
                raise CampaignError(f"chunk {chunk.name} lost its worker {tries[chunk.name]} "
                                    f"times (exit code {worker.process.exitcode})") from None
            pending.appendleft(chunk)
            return
        worker.chunk = None
        if kind == "error":
            raise CampaignError(payload)
        on_done(chunk, payload)
