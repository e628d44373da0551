"""The shared request path of the solver endpoints: admission, body, thread, response."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
import time
from collections.abc import AsyncIterator, Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Any, TypeVar

import anyio
import orjson
from starlette.requests import Request
from starlette.responses import Response, StreamingResponse

from ..pipeline.clock import Clock, TimeBudget
from ..problems import CANCELLED, Problem, problem
from ..settings import Settings
from ..units import CLIENT_CLOSED
from .admission import Admission
from .body import parse_json, paused, read_limited

GEOJSON = "application/geo+json"
GEOJSON_SEQ = "application/geo+json-seq"  # RFC 8142
RS = b"\x1e"
MAX_FRAMES = 200  # frames of one streamed solve before they are thinned


def dump(doc: Any) -> bytes:
    """An answer's JSON, numpy values included."""
    return orjson.dumps(doc, option=orjson.OPT_SERIALIZE_NUMPY)


_SERIALISE_MARK = -1.0  # a placeholder no real timing can take


def _dump_timed(feature: dict[str, Any], timings: dict[str, float], t0: float) -> bytes:
    """Encode once, then write the serialise and total times into the bytes.

    The placeholders are encoded with a fixed width, so the splice is a byte
    replacement of the first occurrence of each, found after the diagnostics key.
    """
    timings["serialise"] = _SERIALISE_MARK
    timings["total"] = _SERIALISE_MARK
    body = dump(feature)
    serialise = round((time.perf_counter() - t0) * 1e3, 3)
    timings["serialise"] = serialise
    timings["total"] = round(sum(v for k, v in timings.items() if k != "total"), 3)
    key = b'"elapsed_ms":'
    at = body.rfind(key)
    head, tail = body[:at], body[at:]
    tail = tail.replace(b'"serialise":-1.0', b'"serialise":' + orjson.dumps(serialise), 1)
    tail = tail.replace(b'"total":-1.0', b'"total":' + orjson.dumps(timings["total"]), 1)
    return head + tail


Work = Callable[[Any, Settings, Clock, Callable[[], bool]], dict[str, Any]]


def _parse_and_work(
    work: Work, box: list[bytes], settings: Settings, clock: Clock, gone: threading.Event
) -> dict[str, Any]:
    clock.lap("read")  # the body read, a solve slot taken, and the hand-over to this thread
    return paused(_work, work, box, settings, clock, gone)


def _work(
    work: Work, box: list[bytes], settings: Settings, clock: Clock, gone: threading.Event
) -> dict[str, Any]:
    return work(parse_json(box.pop()), settings, clock, gone.is_set)


WATCH_EVERY_S = 0.05  # how often a client is asked whether it is still there


async def watch(request: Request, gone: threading.Event) -> None:
    """Set ``gone`` when the client hangs up, so the solve stops."""
    while not gone.is_set():
        if await request.is_disconnected():
            gone.set()
            return
        await anyio.sleep(WATCH_EVERY_S)


T = TypeVar("T")


async def watched(request: Request, gone: threading.Event, fn: Callable[..., T], *args: Any) -> T:
    """``fn(*args)`` in a worker thread, with ``gone`` set meanwhile if the client hangs up.

    The watch begins after :data:`WATCH_EVERY_S`, when it would first have slept: most answers
    are ready before, and then no watch was begun, nor ended, at all (a task and its
    cancellation cost about a third of a millisecond of the event loop a request)."""
    loop = asyncio.get_running_loop()
    task: asyncio.Task[None] | None = None

    def begin() -> None:
        nonlocal task
        task = loop.create_task(watch(request, gone))

    later = loop.call_later(WATCH_EVERY_S, begin)
    try:
        return await anyio.to_thread.run_sync(fn, *args)
    finally:
        later.cancel()
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task


JSON_TYPES = ("application/json", "application/geo+json")


def _check_media_type(request: Request) -> None:
    """415 unless the body says it is JSON.  A form or text/plain POST is
    also what a page on any site may send without a CORS preflight."""
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if media not in JSON_TYPES:
        raise problem(
            "Unsupported media type",
            f"the body must be sent as {' or '.join(JSON_TYPES)}, not {media[:60] or 'without a Content-Type'}",
        )


async def read_body(request: Request, limit: int) -> bytes:
    """A JSON body of at most ``limit`` bytes, whole within the body timeout.

    Bodies are read before a solve slot is taken, so slow uploads hold a
    connection but never a slot."""
    settings: Settings = request.app.state.settings
    _check_media_type(request)
    try:
        with anyio.fail_after(settings.body_timeout_s):
            return await read_limited(request, limit)
    except TimeoutError:
        raise problem(
            "Request timeout", f"the request body did not arrive within {settings.body_timeout_s:g} s"
        ) from None


async def solve(request: Request, work: Work) -> Response:
    settings: Settings = request.app.state.settings
    admission: Admission = request.app.state.admission
    clock = Clock()
    box = [await read_body(request, settings.max_body_bytes)]
    async with admission.slot():
        gone = threading.Event()
        # Parsing a large body takes a while too: off the event loop with the
        # solve.  The bytes travel in a list so the thread can drop the last
        # reference once they are parsed.
        feature = await watched(request, gone, _parse_and_work, work, box, settings, clock, gone)
        if gone.is_set():
            raise CANCELLED
    t = time.perf_counter()
    props = feature["properties"]
    timings = {k: round(v, 3) for k, v in clock.marks.items()}
    props["diagnostics"]["elapsed_ms"] = timings
    body = _dump_timed(feature, timings, t)
    return Response(
        body, media_type=GEOJSON, headers=timed(request, timings, props["diagnostics"].get("sweeps"))
    )


def timed(request: Request, timings: dict[str, float], sweeps: int | None) -> dict[str, str]:
    """An answer's stages where operators read them: its access line (with its sweeps) and, the
    headers returned, the Server-Timing header browser dev tools show."""
    request.state.diagnostics = {"sweeps": sweeps, "elapsed_ms": timings}
    return {"Server-Timing": ", ".join(f"{k};dur={v}" for k, v in timings.items())}


Emit = Callable[[Any], None]
Frame = Callable[[str, Any], bytes]  # (kind, record) -> the bytes that carry it


def seq_frame(kind: str, rec: Any) -> bytes:
    """RFC 8142: an RS, the record's JSON, a newline; a late problem becomes the last record."""
    if kind == "problem":
        rec = {"type": "Feature", "geometry": None, "properties": {"problem": rec.body()}}
    return RS + dump(rec) + b"\n"


class Relay:
    """Records made in a worker thread, sent as the response body as they come.

    ``work(emit, offer)`` runs in its own thread.  ``emit(rec)`` waits until
    the record can be queued; ``offer(rec)`` waits for the reader to take the
    previous one until ``patience`` (the solve's deadline), then drops the
    frame and says so: at most one record waits, so a slow reader slows the
    solve, then thins the stream, and never grows the server's memory.  ``frame``
    makes each record's bytes (RS, JSON, LF by default).  A Problem raised
    before the first record is answered as a problem document with its own
    status; one raised later becomes the last record.  The client hanging up
    sets ``gone``, which the work polls to stop.  The work runs inside
    ``hold`` (a solve slot's lease, :meth:`Admission.lease`), which is left
    when the work ends, whatever happens."""

    def __init__(
        self,
        work: Callable[[Emit, Callable[[Any], bool]], None],
        hold: AbstractContextManager[Any] | None = None,
        gone: threading.Event | None = None,
        *,
        frame: Frame = seq_frame,
        media_type: str = GEOJSON_SEQ,
        head: bytes = b"",
        tail: Callable[[], bytes] | None = None,
    ) -> None:
        self.gone = gone or threading.Event()
        self.patience = float("inf")  # until when offer() waits for a slow reader
        self._q: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=1)
        self._work, self._hold = work, hold or nullcontext()
        self._frame, self._media, self._head, self._tail = frame, media_type, head, tail

    def _put(self, item: tuple[str, Any]) -> None:
        while not self.gone.is_set():
            try:
                self._q.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def _offer(self, rec: Any) -> bool:
        """Queue ``rec`` once the reader has taken the one before, waiting for it until
        ``patience`` (a monotonic instant) at most; False (the frame dropped) after that."""
        item = ("rec", self._frame("rec", rec))
        while not self.gone.is_set():
            wait = min(0.1, self.patience - time.monotonic())
            try:
                if wait <= 0:
                    self._q.put_nowait(item)
                else:
                    self._q.put(item, timeout=wait)
                return True
            except queue.Full:
                if wait <= 0:
                    return False
        return False

    def _run(self) -> None:
        try:
            with self._hold:
                self._work(lambda rec: self._put(("rec", self._frame("rec", rec))), self._offer)
        except Problem as p:
            self._put(("problem", p))
        except BaseException as e:
            logging.getLogger("ston.error").error("stream failed", exc_info=e)
            self._put(("problem", problem("Internal error", f"{type(e).__name__}: the server failed")))
        finally:
            self._put(("end", None))

    async def response(self) -> Response:
        threading.Thread(target=self._run, name="ston-stream", daemon=True).start()
        try:
            first = await anyio.to_thread.run_sync(self._q.get, abandon_on_cancel=True)
        except BaseException:
            self.gone.set()
            raise
        if first[0] == "problem":
            self.gone.set()
            raise first[1]
        return StreamingResponse(self._body(first), media_type=self._media)

    async def _body(self, first: tuple[str, Any]) -> AsyncIterator[bytes]:
        item = first
        try:
            if self._head:
                yield self._head
            while item[0] != "end":
                kind, rec = item
                if kind == "problem":
                    if rec.status == CLIENT_CLOSED:
                        return
                    rec = self._frame("problem", rec)
                yield rec
                item = await anyio.to_thread.run_sync(self._q.get, abandon_on_cancel=True)
            if self._tail is not None:
                yield self._tail()
        finally:
            self.gone.set()


def wants_stream(request: Request) -> bool:
    return GEOJSON_SEQ in request.headers.get("accept", "")


StreamWork = Callable[
    [Any, Settings, Clock, Callable[[], bool], Callable[[int, float, Any], None]], dict[str, Any]
]


async def solve_stream(request: Request, work: StreamWork) -> Response:
    """The anytime algorithm over the wire: the string after every sweep (or
    every ``options.stream_every``), thinned to every k-th past MAX_FRAMES,
    then the answer as ``solve`` gives it.

    Frames count against STON_MAX_SNAPSHOT_VERTICES as snapshots do: once
    the next would pass it, the step doubles; and a frame is made only when
    the previous one has been written, so a slow reader gets fewer frames."""
    settings: Settings = request.app.state.settings
    admission: Admission = request.app.state.admission
    clock = Clock()
    box = [await read_body(request, settings.max_body_bytes)]
    lease = await admission.lease()
    relay: Relay

    def run(emit: Emit, offer: Callable[[Any], bool]) -> None:
        clock.lap("read")
        doc = parse_json(box.pop())
        opts = doc.get("options") if isinstance(doc, dict) else None
        ms = opts.get("deadline_ms") if isinstance(opts, dict) else None
        ms = ms if type(ms) is int and ms >= 1 else None  # an invalid one is the parse's to refuse
        relay.patience = TimeBudget.asked(ms, settings.default_deadline_ms, settings.max_deadline_ms).deadline
        every = opts.get("stream_every", 1) if isinstance(opts, dict) else 1
        state = {"every": every if type(every) is int and every >= 1 else 1, "frames": 0, "dropped": 0}
        budget = [settings.max_snapshot_vertices]

        def progress(sweep: int, length: float, coordinates: Callable[[], Any]) -> None:
            if sweep % state["every"] or budget[0] <= 0:
                return
            coords = coordinates()
            if len(coords) > budget[0]:
                state["every"] *= 2  # the vertex budget is running out: thinner from here on
                return
            frame = {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": {"sweep": sweep, "length_m": length},
            }
            if not offer(frame):
                state["dropped"] += 1  # the reader has not taken the last one yet
                return
            budget[0] -= len(coords)
            state["frames"] += 1
            if state["frames"] % MAX_FRAMES == 0:
                state["every"] *= 2  # a long run: every other frame from here on

        feature = work(doc, settings, clock, relay.gone.is_set, progress)
        props = feature["properties"]
        props["diagnostics"]["elapsed_ms"] = clock.elapsed_ms()
        props["diagnostics"]["stream"] = dict(state)
        emit(feature)

    relay = Relay(run, lease)
    return await relay.response()
