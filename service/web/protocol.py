"""uvicorn's h11 protocol with the timeouts a public server needs.

uvicorn closes a keep-alive connection that stays idle after a response,
but a connection that never completes its request headers (it sends nothing,
or one byte every few seconds) is held for ever, and so is one whose client
stops reading the response.  Here:

- the request headers must arrive within ``STON_HEADER_TIMEOUT_S`` of the
  connection opening, or of the previous response ending;
- a response the client does not read for ``STON_WRITE_TIMEOUT_S`` (the
  transport's buffer stays full) closes the connection.

The body's own read timeout is the application's (:mod:`service.web.runner`),
and the connection cap is uvicorn's ``limit_concurrency`` (see
:mod:`service.web.launcher`).  uvicorn answers 503 to any request that
arrives while the cap is reached, probes included, however many of the
connections are idle; so a new connection that reaches the cap closes the
connection that has waited longest for its request headers instead.
Connections that only wait cannot then keep ``/healthz`` out: a probe's
connection is the newest, and sends its headers at once.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from uvicorn.protocols.http.h11_impl import H11Protocol

from ..settings import get_settings

log = logging.getLogger("ston.access")


class GuardedH11Protocol(H11Protocol):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        s = get_settings()
        self._header_timeout = s.header_timeout_s
        self._write_timeout = s.write_timeout_s
        self._header_timer: asyncio.TimerHandle | None = None
        self._write_timer: asyncio.TimerHandle | None = None
        self._waiting_since: float | None = None  # when it began to wait for request headers

    def _close(self, why: str) -> None:
        self._waiting_since = None  # closing: no longer one to make room by
        if not self.transport.is_closing():
            client = f"{self.client[0]}:{self.client[1]}" if self.client else "?"
            log.info("connection closed", extra={"fields": {"client": client, "reason": why}})
            self.transport.abort()

    def _arm_header_timer(self) -> None:
        self._waiting_since = self.loop.time()
        self._cancel(self._header_timer)
        self._header_timer = self.loop.call_later(
            self._header_timeout, self._close, f"no complete request headers within {self._header_timeout} s"
        )

    @staticmethod
    def _cancel(timer: asyncio.TimerHandle | None) -> None:
        if timer is not None:
            timer.cancel()

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_header_timer()
        self._make_room()

    def _make_room(self) -> None:
        """At the cap, close the connection that has waited longest for request headers."""
        cap = self.limit_concurrency
        if cap is None or len(self.connections) < cap:
            return
        waiting = [
            c
            for c in self.connections
            if c is not self
            and isinstance(c, GuardedH11Protocol)
            and c._waiting_since is not None
            and not c.transport.is_closing()
        ]
        if waiting:
            min(waiting, key=lambda c: c._waiting_since or 0.0)._close(
                "waited longest for request headers when a new connection reached the cap"
            )

    def handle_events(self) -> None:
        before = self.cycle
        super().handle_events()
        if self.cycle is not None and self.cycle is not before:
            self._cancel(self._header_timer)  # a request's headers are in
            self._header_timer = None
            self._waiting_since = None

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_header_timer()

    def pause_writing(self) -> None:
        super().pause_writing()
        self._cancel(self._write_timer)
        self._write_timer = self.loop.call_later(
            self._write_timeout, self._close, f"the client read nothing for {self._write_timeout} s"
        )

    def resume_writing(self) -> None:
        super().resume_writing()
        self._cancel(self._write_timer)
        self._write_timer = None

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel(self._header_timer)
        self._cancel(self._write_timer)
        super().connection_lost(exc)
