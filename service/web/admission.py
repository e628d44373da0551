"""Solve slots: how many solves one worker runs at once, and who waits for the next.

A solve is CPU-bound Python, so a worker runs only as many at once as it
has slots (``STON_MAX_IN_FLIGHT``, by default one; the service scales by
running a worker per core, see :mod:`service.web.launcher`).  More at once would
not finish sooner: they take turns at the GIL, and every one of them is
slower.  A request that finds
the slots full waits in a first-come, first-served queue of at most
``STON_MAX_QUEUE`` for at most ``STON_MAX_QUEUE_WAIT_MS``; past either it
gets 503 with ``Retry-After`` at once, never a slow answer that is worse for
everyone.  Batches together hold at most ``STON_BATCH_SHARE`` of the slots
(at least one), and each gives its slot back between routes and queues
again, so a single request waits for one route at most.

Waiting costs no thread: a request waits on the event loop, a batch's
worker thread on an event.  Every slot is taken and given back by one
context manager, :meth:`Admission.slot` (async) or :meth:`Admission.held`
(from a thread).
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Iterator
from contextlib import AbstractContextManager, asynccontextmanager, contextmanager
from dataclasses import dataclass, field
from typing import Literal

from ..problems import Problem, problem

Kind = Literal["single", "batch"]


@dataclass
class _Waiter:
    kind: Kind
    wake: Callable[[], None]
    granted: bool = False
    abandoned: bool = False
    since: float = field(default_factory=time.monotonic)


class Admission:
    """The slots of one worker, and the queue for them.

    ``slots`` solves run at once, ``batch_slots`` of them at most for
    batches; ``queue`` requests may wait, each ``max_wait_s`` at most."""

    def __init__(self, slots: int, batch_slots: int, queue: int, max_wait_s: float) -> None:
        self.slots = max(1, slots)
        self.batch_slots = max(1, min(batch_slots, self.slots))
        self.queue_limit = max(0, queue)
        self.max_wait_s = max_wait_s
        self.in_flight = 0
        self.batches = 0
        self._lock = threading.Lock()
        self._queue: deque[_Waiter] = deque()

    # -- the bookkeeping, under the lock --

    def _free(self, kind: Kind) -> bool:
        return self.in_flight < self.slots and (kind == "single" or self.batches < self.batch_slots)

    def _take(self, kind: Kind) -> None:
        self.in_flight += 1
        if kind == "batch":
            self.batches += 1

    def _grant(self) -> None:
        """Wake waiters in order while slots are free; a batch that must wait for the batch
        share lets the singles behind it go first."""
        for w in list(self._queue):
            if self.in_flight >= self.slots:
                return
            if w.abandoned:
                self._queue.remove(w)
                continue
            if self._free(w.kind):
                self._queue.remove(w)
                self._take(w.kind)
                w.granted = True
                w.wake()

    def _enqueue(self, kind: Kind, wake: Callable[[], None]) -> _Waiter | None:
        """Take a slot at once (None), or queue for one; 503 when the queue is full."""
        with self._lock:
            if not self._queue and self._free(kind):
                self._take(kind)
                return None
            if len(self._queue) >= self.queue_limit:
                raise self._busy()
            w = _Waiter(kind, wake)
            self._queue.append(w)
            return w

    def _abandon(self, w: _Waiter) -> bool:
        """Leave the queue; True when a slot was granted meanwhile (and is now the caller's)."""
        with self._lock:
            if w.granted:
                return True
            w.abandoned = True
            if w in self._queue:
                self._queue.remove(w)
            return False

    def _busy(self) -> Problem:
        return problem(
            "Service busy",
            f"{self.in_flight} requests are being solved and {len(self._queue)} are waiting, the most this "
            f"worker takes ({self.slots} at once, {self.queue_limit} waiting, {self.max_wait_s:g} s each); "
            "retry shortly",
            headers={"Retry-After": "1"},
        )

    def release(self, kind: Kind = "single") -> None:
        with self._lock:
            self.in_flight -= 1
            if kind == "batch":
                self.batches -= 1
            self._grant()

    # -- the two ways in --

    async def acquire(self, kind: Kind = "single") -> None:
        """A slot for a request on the event loop: at once, after a wait in line, or 503."""
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()

        def settle() -> None:
            if not fut.done():
                fut.set_result(None)

        def wake() -> None:
            loop.call_soon_threadsafe(settle)

        w = self._enqueue(kind, wake)
        if w is None:
            return
        try:
            await asyncio.wait_for(asyncio.shield(fut), self.max_wait_s)
        except TimeoutError:
            if not self._abandon(w):
                raise self._busy() from None
            # Granted just as the wait ran out: the slot is this request's after all.
        except asyncio.CancelledError:  # the client went away while waiting
            if self._abandon(w):
                self.release(kind)
            raise

    def acquire_blocking(self, kind: Kind, stop: Callable[[], bool], until: float) -> bool:
        """A slot for a worker thread (a batch between its routes): False when ``stop()``
        turns true or the monotonic instant ``until`` passes first."""
        ev = threading.Event()
        try:
            w = self._enqueue(kind, ev.set)
        except Problem:
            w = None
            while not ev.is_set():  # the queue is full: poll for room, as patient as the batch is
                if stop() or time.monotonic() >= until:
                    return False
                try:
                    w = self._enqueue(kind, ev.set)
                    break
                except Problem:
                    time.sleep(0.01)
        if w is None:
            return True
        while not ev.wait(0.05):
            if stop() or time.monotonic() >= until:
                if self._abandon(w):
                    self.release(kind)
                return False
        return True

    @asynccontextmanager
    async def slot(self, kind: Kind = "single") -> AsyncIterator[None]:
        await self.acquire(kind)
        try:
            yield
        finally:
            self.release(kind)

    async def lease(self, kind: Kind = "single") -> AbstractContextManager[None]:
        """A slot taken now, on the event loop, for work that outlives the handler (a stream's):
        the returned context, entered in the worker thread, gives it back on leaving."""
        await self.acquire(kind)
        return _Lease(self, kind)

    @contextmanager
    def held(self, kind: Kind, stop: Callable[[], bool], until: float) -> Iterator[bool]:
        """A slot from a thread, given back on leaving; yields False (holding none) if it never came."""
        got = self.acquire_blocking(kind, stop, until)
        try:
            yield got
        finally:
            if got:
                self.release(kind)

    def stats(self) -> dict[str, int]:
        with self._lock:
            return {
                "slots": self.slots,
                "in_flight": self.in_flight,
                "batches": self.batches,
                "waiting": len(self._queue),
            }


class _Lease:
    """A slot already taken, given back once when the context is left."""

    def __init__(self, admission: Admission, kind: Kind) -> None:
        self._admission, self._kind, self._held = admission, kind, True
        self._lock = threading.Lock()

    def __enter__(self) -> None:
        return None

    def __exit__(self, *_: object) -> None:
        with self._lock:
            held, self._held = self._held, False
        if held:
            self._admission.release(self._kind)
