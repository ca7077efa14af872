"""Where chunks run: this machine (:class:`LocalExecutor`) or Dask (:class:`DaskExecutor`).

An executor has one method, ``run(chunks, on_done, protect=None)``: it runs every chunk with
:func:`testbed.campaign.worker.run_chunk` (a lockstep batch of its runs, whatever the
controller) and calls ``on_done(chunk, rows)`` in this process as each one finishes, in any
order. A chunk whose worker died is resubmitted whole, a bounded number of times; its rows are
only ever delivered once. A chunk that raised in its worker (a pinned controller that changed)
stops the campaign.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence
from typing import Any

from testbed.arm.model import CONTROL_PERIOD_S
from testbed.campaign.pool import OnDone, WorkerPool
from testbed.campaign.spec import Chunk
from testbed.campaign.worker import run_chunk
from testbed.errors import CampaignError, TestbedError

#: System-steps below which a default local executor runs the chunks in this process.
SMALL_WORK_STEPS = 100_000


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask, so ``taskset`` is respected)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class LocalExecutor:
    """The default executor: this machine, every chunk in lockstep on a pool of processes.

    Each chunk runs :func:`testbed.campaign.worker.run_chunk` (one lockstep batch of its runs)
    in a worker process of a :class:`testbed.campaign.pool.WorkerPool`. With one worker, one
    chunk to run, or (``workers`` not given) less work than :data:`SMALL_WORK_STEPS`, the chunks
    run in this process instead: a worker takes seconds to start (it imports the controllers).

    Parameters
    ----------
    workers : int, optional
        Pool processes (default: the CPUs this process may use).
    threads : int, optional
        Physics threads of each chunk's batch (default: the CPUs shared out among the workers).
    retries : int
        Times a chunk is resubmitted after its worker process died.

    Raises
    ------
    CampaignError
        On ``workers`` or ``threads`` below 1.

    """

    def __init__(self, workers: int | None = None, threads: int | None = None,
                 retries: int = 2) -> None:
        for name, value in (("workers", workers), ("threads", threads)):
            if value is not None and (not isinstance(value, int) or value < 1):
                raise CampaignError(f"--{name} must be an integer >= 1, got {value!r}")
        self.workers = workers or available_cpus()
        self.threads = threads
        self.retries = retries
        self._explicit = workers is not None

    def run(self, chunks: Sequence[Chunk], on_done: OnDone,
            protect: Callable[[], Any] | None = None) -> None:
        """Run every chunk, calling ``on_done(chunk, rows)`` as each finishes.

        Parameters
        ----------
        chunks : sequence of Chunk
            The chunks, in the order they should start.
        on_done : callable
            ``on_done(chunk, rows)``, called in this process.
        protect : callable, optional
            A context-manager factory that defers signals (used while a worker starts).

        """
        steps = sum(len(c.runs) * c.scenario.duration_s / CONTROL_PERIOD_S for c in chunks)
        small = not self._explicit and steps < SMALL_WORK_STEPS
        if self.workers == 1 or len(chunks) <= 1 or small:
            for chunk in chunks:
                on_done(chunk, run_chunk(chunk, nthread=self.threads or available_cpus()))
            return
        size = min(self.workers, len(chunks))
        nthread = self.threads or max(1, available_cpus() // size)
        with WorkerPool(size, nthread, self.retries, protect) as pool:
            pool.run(chunks, on_done)


class DaskExecutor:
    """Chunks as tasks on a Dask distributed cluster; use as a context manager.

    Parameters
    ----------
    address : str, optional
        Scheduler address ``tcp://HOST:PORT`` of a running cluster.
    local_workers : int, optional
        Start a real ``LocalCluster`` with this many single-threaded worker processes instead.
    retries : int
        Times the engine resubmits a chunk whose task failed or whose worker was lost
        (on top of Dask's own rescheduling of tasks from lost workers).

    Raises
    ------
    CampaignError
        Unless exactly one of ``address`` and ``local_workers`` is given (and >= 1); on entry,
        if the scheduler cannot be reached.

    """

    def __init__(self, address: str | None = None, local_workers: int | None = None,
                 retries: int = 3) -> None:
        if (address is None) == (local_workers is None):
            raise CampaignError("DaskExecutor needs exactly one of address or local_workers")
        if local_workers is not None and local_workers < 1:
            raise CampaignError(f"--dask-local needs >= 1 workers, got {local_workers}")
        self.address, self.local_workers, self.retries = address, local_workers, retries
        self.client: Any = None
        self._cluster: Any = None

    def __enter__(self) -> DaskExecutor:
        import logging

        from distributed import Client, LocalCluster

        try:
            if self.local_workers is not None:
                self._cluster = LocalCluster(
                    n_workers=self.local_workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=logging.ERROR)
                self.client = Client(self._cluster)
            else:
                self.client = Client(self.address, timeout=10)
        except (OSError, TimeoutError) as exc:
            self.__exit__(None, None, None)
            raise CampaignError(f"cannot reach the Dask scheduler {self.address}: {exc}") from exc
        return self

    def __exit__(self, *exc: object) -> None:
        quick = bool(exc) and isinstance(exc[1], KeyboardInterrupt)  # interrupted: hurry
        with contextlib.suppress(Exception):
            if self.client is not None:
                self.client.close(timeout=1 if quick else None)
            if self._cluster is not None:
                self._cluster.close(timeout=2 if quick else None)
        self.client = self._cluster = None

    def worker_pids(self) -> dict[str, int]:
        """Process id of every worker, by worker address."""
        return dict(self.client.run(os.getpid))

    def run(self, chunks: Sequence[Chunk], on_done: OnDone,
            protect: Callable[[], Any] | None = None) -> None:
        """Run every chunk on the cluster, calling ``on_done(chunk, rows)`` as each finishes.

        Raises
        ------
        CampaignError
            Outside the ``with`` block, when a chunk raised a testbed error (a pinned controller
            that changed), or when a chunk failed more than ``retries`` times.

        """
        from distributed import as_completed

        if self.client is None:
            raise CampaignError("DaskExecutor.run outside its `with` block")
        tries = dict.fromkeys((c.name for c in chunks), 0)
        futures = {self._submit(c, 0): c for c in chunks}
        queue = as_completed(list(futures))
        for future in queue:
            chunk = futures.pop(future)
            try:
                rows = future.result()
            except TestbedError as exc:
                raise CampaignError(f"chunk {chunk.name}: {exc}") from exc
            except Exception as exc:  # noqa: BLE001 - KilledWorker, lost connection, ...
                tries[chunk.name] += 1
                if tries[chunk.name] > self.retries:
                    raise CampaignError(f"chunk {chunk.name} failed {tries[chunk.name]} times; "
                                        f"last error: {type(exc).__name__}: {exc}") from exc
                retry = self._submit(chunk, tries[chunk.name])
                futures[retry] = chunk
                queue.add(retry)
                continue
            finally:
                future.release()
            on_done(chunk, rows)

    def _submit(self, chunk: Chunk, attempt: int) -> Any:
        """Submit ``chunk`` as task ``chunk-<name>-<attempt>`` (impure: never deduplicated)."""
        return self.client.submit(run_chunk, chunk, 1, key=f"chunk-{chunk.name}-{attempt}",
                                  pure=False)
