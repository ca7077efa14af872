"""Clean interrupts: SIGINT and SIGTERM become :class:`CampaignInterrupted` in the main thread.

While a campaign runs, both signals raise :class:`CampaignInterrupted` (a ``KeyboardInterrupt``)
at once, except inside :meth:`Interrupts.protected` (storing a chunk, starting a worker), where
the signal waits until the block ends. So an interrupt never tears a chunk file or the
manifest, and loses at most the runs in flight. The previous handlers come back afterwards.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: Signals that interrupt a campaign.
SIGNALS = (signal.SIGINT, signal.SIGTERM)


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
