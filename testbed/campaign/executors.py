"""Where chunks run: this machine (:class:`LocalExecutor`) or Dask (:class:`DaskExecutor`).

An executor has one method, ``run(chunks, on_done)``: it runs every chunk with
:func:`testbed.campaign.worker.run_chunk` and calls ``on_done(chunk, rows)`` in this process as
each one finishes, in any order. A chunk whose worker died is resubmitted whole, a bounded
number of times; its rows are only ever delivered once.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from testbed.campaign.spec import Chunk
from testbed.campaign.worker import run_chunk
from testbed.errors import CampaignError, TestbedError

if TYPE_CHECKING:
    from concurrent.futures import Future

#: Called with each finished chunk and its rows.
OnDone = Callable[[Chunk, list[dict[str, Any]]], None]


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask, so ``taskset`` is respected)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _batched(make: Callable[[str], Any], has_batched: Callable[[Any], bool], name: str) -> bool:
    """Whether controller ``name`` has a vectorized (lockstep) form."""
    try:
        return has_batched(make(name))
    except TestbedError:
        return False  # run by run, where the error becomes each run's failure row


class LocalExecutor:
    """The default executor: this machine.

    Lockstep chunks run one after another in this process (physics on every CPU); the chunks
    of controllers without a vectorized form then run on a process pool, run by run.

    Parameters
    ----------
    workers : int, optional
        Pool processes (default: the CPUs this process may use).
    threads : int, optional
        Physics threads of a lockstep chunk (default: the CPUs this process may use).
    retries : int
        Times a chunk is resubmitted after its worker process died.

    """

    def __init__(self, workers: int | None = None, threads: int | None = None,
                 retries: int = 2) -> None:
        self.workers = workers or available_cpus()
        self.threads = threads or available_cpus()
        self.retries = retries

    def run(self, chunks: Sequence[Chunk], on_done: OnDone) -> None:
        """Run every chunk, calling ``on_done(chunk, rows)`` as each finishes."""
        from controllers.registry import make_controller
        from testbed.runner.batched import has_batched

        kinds = {c.controller: _batched(make_controller, has_batched, c.controller)
                 for c in chunks}
        for chunk in (c for c in chunks if kinds[c.controller]):
            on_done(chunk, run_chunk(chunk, nthread=self.threads))
        rest = [c for c in chunks if not kinds[c.controller]]
        if rest:
            self._pool(rest, on_done)

    def _pool(self, chunks: Sequence[Chunk], on_done: OnDone) -> None:
        """Run ``chunks`` on a spawned process pool, a fresh pool after each worker death."""
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        pending, tries = list(chunks), dict.fromkeys((c.name for c in chunks), 0)
        context = multiprocessing.get_context("spawn")  # no fork of a threaded process
        while pending:
            with ProcessPoolExecutor(self.workers, mp_context=context) as pool:
                futures = {pool.submit(run_chunk, c, 1): c for c in pending}
                try:
                    pending = self._collect(futures, tries, on_done)
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise

    def _collect(self, futures: dict[Future[Any], Chunk], tries: dict[str, int],
                 on_done: OnDone) -> list[Chunk]:
        """Deliver each finished chunk; returns the chunks whose worker died, to resubmit.

        Raises
        ------
        CampaignError
            When a chunk has lost its worker more than ``retries`` times.

        """
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        lost: list[Chunk] = []
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for future in finished:
                chunk = futures.pop(future)
                try:
                    rows = future.result()
                except BrokenProcessPool:
                    tries[chunk.name] += 1
                    if tries[chunk.name] > self.retries:
                        raise CampaignError(f"chunk {chunk.name} lost its worker "
                                            f"{tries[chunk.name]} times") from None
                    lost.append(chunk)
                    continue
                on_done(chunk, rows)
        return lost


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
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        self.client = self._cluster = None

    def worker_pids(self) -> dict[str, int]:
        """Process id of every worker, by worker address."""
        return dict(self.client.run(os.getpid))

    def run(self, chunks: Sequence[Chunk], on_done: OnDone) -> None:
        """Run every chunk on the cluster, calling ``on_done(chunk, rows)`` as each finishes.

        Raises
        ------
        CampaignError
            Outside the ``with`` block, or when a chunk failed more than ``retries`` times.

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
