"""Reading and parsing request bodies within a budget.

The body is read chunk by chunk and refused with 413 as soon as it passes
the limit, whether the client sent a Content-Length or chunked it, so a huge
upload never sits in memory.  JSON is parsed by orjson, which rejects NaN,
Infinity and numbers that overflow a double; those get a 422 that points at
the value, everything else unparseable gets a 400.

A parsed body is a great many small objects, none of them in a reference
cycle.  Python's cyclic collector walked them again and again while they were
made and read: 85% of the parse of a 19 MiB body of houses (1.1 of 1.3 s), and
most of what a plan's deadline could not stop.  So a body is parsed, and a
single request's whole work is done, with the collector paused
(:func:`collector_paused`, :func:`paused`).  Their objects are freed by their
counts as ever; the collector runs again once no such work is under way.
"""

from __future__ import annotations

import gc
import json
import math
import threading
import traceback
from collections.abc import AsyncIterator, Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import orjson
from starlette.requests import ClientDisconnect, Request

from ..problems import Problem, problem


async def read_limited(request: Request, limit: int) -> bytes:
    declared = request.headers.get("content-length")
    if declared is not None:
        if not declared.isdigit():
            raise problem("Bad request", f"Content-Length {declared!r} is not a number")
        if int(declared) > limit:
            raise _too_large(limit)
    chunks: list[bytes] = []
    size = 0
    async for chunk in _stream(request):
        size += len(chunk)
        if size > limit:
            raise _too_large(limit)
        chunks.append(chunk)
    return b"".join(chunks)


async def _stream(request: Request) -> AsyncIterator[bytes]:
    try:
        async for chunk in request.stream():
            yield chunk
    except ClientDisconnect:
        raise problem("Client closed request", "the client closed the connection mid-body") from None


def _too_large(limit: int) -> Problem:
    return problem("Payload too large", f"the request body is larger than the limit of {limit} bytes")


class _NonFinite(float):
    """Marks a NaN, Infinity or overflowing number while locating it."""


_pause = threading.Lock()
_pausing = [0, False]  # works under way with the collector paused; whether it ran before them


@contextmanager
def collector_paused() -> Iterator[None]:
    """The cyclic collector paused for the block, in this whole process (it has no other
    scope), until the last of the blocks under way in any thread ends; left as it was found."""
    with _pause:
        if _pausing[0] == 0:
            _pausing[1] = gc.isenabled()
            gc.disable()
        _pausing[0] += 1
    try:
        yield
    finally:
        with _pause:
            _pausing[0] -= 1
            if _pausing[0] == 0 and _pausing[1]:
                gc.enable()


T = TypeVar("T")


def paused(fn: Callable[..., T], *args: Any) -> T:
    """``fn(*args)`` with the collector paused.  What it raises leaves with its frames' locals
    cleared (the traceback still says where it was raised), so that the parsed body those frames
    held is freed before the collector runs again, not walked by it."""
    with collector_paused():
        try:
            return fn(*args)
        except BaseException as e:
            traceback.clear_frames(e.__traceback__)
            raise


def parse_json(raw: bytes) -> Any:
    if not raw.strip():
        raise problem("Malformed JSON", "the request body is empty")
    try:
        with collector_paused():
            return orjson.loads(raw)
    except orjson.JSONDecodeError as e:
        # Only a number where orjson stopped is worth a second, slower parse
        # to find its pointer; anything else (a lone surrogate, say) is a 400.
        text = raw.decode("utf-8", "replace")  # orjson's position counts characters, not bytes
        at = text[e.pos : e.pos + 1] if 0 <= e.pos < len(text) else ""
        pointer = _locate_non_finite(raw) if at and at in "NI-+0123456789." else None
        if pointer is not None:
            msg = "NaN, Infinity and numbers beyond the range of a double are not valid JSON numbers"
            raise problem(
                "Non-finite number", f"{pointer}: {msg}", errors=[{"pointer": pointer, "message": msg}]
            ) from None
        raise problem("Malformed JSON", f"the body is not valid JSON: {e}") from None


def _locate_non_finite(raw: bytes) -> str | None:
    """The JSON pointer of the first non-finite number, if that is what failed."""
    if not any(tok in raw for tok in (b"NaN", b"Infinity", b"e", b"E")):
        return None

    def flt(s: str) -> float:
        v = float(s)
        return _NonFinite(v) if math.isinf(v) else v

    try:
        doc = json.loads(raw, parse_constant=lambda s: _NonFinite("nan"), parse_float=flt)
    except (ValueError, RecursionError):
        return None
    stack: list[tuple[Any, str]] = [(doc, "")]
    while stack:
        node, ptr = stack.pop()
        if isinstance(node, _NonFinite):
            return ptr or "/"
        if isinstance(node, dict):
            stack.extend((v, f"{ptr}/{_escape(k)}") for k, v in reversed(node.items()))
        elif isinstance(node, list):
            stack.extend((v, f"{ptr}/{i}") for i, v in reversed(list(enumerate(node))))
    return None


def _escape(key: str) -> str:
    return key.replace("~", "~0").replace("/", "~1")
