"""``POST /v1/tighten/batch`` and ``POST /v1/smooth/batch``.

With ``Accept: application/geo+json-seq`` (RFC 8142) the answer streams: an
RS (0x1E), a Feature and a newline per route as each is solved, then the
summary.  Otherwise it is one FeatureCollection in input order with the
summary as its ``summary`` member.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import anyio
from fastapi import APIRouter, Request
from starlette.responses import Response

from .. import batch, schemas
from ..body import parse_json
from ..runner import GEOJSON, GEOJSON_SEQ, Relay, dump, read_body, wants_stream, watch
from ..settings import Settings
from ._docs import problem, ref, request_body

router = APIRouter(tags=["batch"])


def _responses(what: str) -> dict[int | str, dict[str, Any]]:
    return {
        200: {
            "description": f"One Feature per route ({what}), in input order, then a summary",
            "content": {
                GEOJSON: {"schema": ref(schemas.BatchAnswer)},
                GEOJSON_SEQ: {"schema": {"type": "string", "description": "RFC 8142 GeoJSON text sequence"}},
            },
        },
        400: problem("Malformed JSON"),
        408: problem("The body did not arrive within STON_BODY_TIMEOUT_S"),
        413: problem("Body larger than the limit"),
        415: problem("Body not sent as application/json or application/geo+json"),
        422: problem("The batch as a whole is invalid (a route's own errors are in its Feature)"),
        503: problem("Too many requests in flight, or the layer store unreachable; see Retry-After"),
    }


async def _batch(request: Request, mode: str) -> Response:
    settings: Settings = request.app.state.settings
    layers = request.app.state.layers
    admission = request.app.state.admission
    raw = [await read_body(request, settings.max_body_bytes)]
    admission.enter(settings.max_in_flight)
    held = [True]
    gone = threading.Event()
    released = threading.Event()

    def release() -> None:
        if held[0] and not released.is_set():
            released.set()
            admission.leave()

    try:
        b = await anyio.to_thread.run_sync(lambda: batch.parse(parse_json(raw.pop()), mode, settings))
    except BaseException:
        release()
        raise
    first = [True]

    def slot() -> bool:
        """The first route has the batch's slot; each later one waits for a slot of its own."""
        if first[0]:
            first[0] = False
            return True
        admission.leave()
        held[0] = False
        while not gone.is_set() and time.monotonic() < b.deadline:
            if admission.try_enter(settings.max_in_flight):
                held[0] = True
                return True
            time.sleep(0.005)
        return False

    def records() -> Any:
        return batch.run(b, settings, layers, stop=gone.is_set, slot=slot)

    if wants_stream(request):

        def relay(emit: Callable[[Any], None]) -> None:
            for rec in records():
                emit(rec)

        return await Relay(relay, release, gone).response()
    failed: BaseException | None = None
    out: list[dict[str, Any]] = []
    try:
        async with anyio.create_task_group() as tg:
            tg.start_soon(watch, request, gone)
            try:
                out = await anyio.to_thread.run_sync(lambda: list(records()))
            except BaseException as e:  # raised below, outside the group
                failed = e
            tg.cancel_scope.cancel()
    finally:
        release()
    if failed is not None:
        raise failed
    summary = out.pop()["properties"]["ston_summary"]
    doc = {"type": "FeatureCollection", "features": out, "summary": summary}
    return Response(dump(doc), media_type=GEOJSON)


def _endpoint(mode: str, summary: str, description: str) -> None:
    async def endpoint(request: Request) -> Response:
        return await _batch(request, mode)

    endpoint.__name__ = f"{mode}_batch"
    router.add_api_route(
        f"/{mode}/batch",
        endpoint,
        methods=["POST"],
        summary=summary,
        description=description,
        response_class=Response,
        responses=_responses(mode),
        openapi_extra=request_body(schemas.SmoothBatch if mode == "smooth" else schemas.TightenBatch),
    )


_endpoint(
    "tighten",
    "Tighten many routes against one obstacle set",
    "The obstacles (inline, or a stored layer) are parsed and indexed once; each route is answered as "
    "`/v1/tighten` answers it, with its feature's `id` and `properties`, or with `properties.problem` "
    "when it fails.",
)
_endpoint(
    "smooth",
    "Smooth many routes against one obstacle set",
    "As `/v1/tighten/batch`, with `/v1/smooth`'s options.",
)
