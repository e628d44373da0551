"""``POST /v1/tighten/batch``, ``POST /v1/smooth/batch`` and ``POST /v1/route/batch``.

With ``Accept: application/geo+json-seq`` (RFC 8142) the answer streams: an
RS (0x1E), a Feature and a newline per route as each is solved, then the
summary.  Otherwise it is one FeatureCollection in input order with the
summary as its ``summary`` member.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

import anyio
from fastapi import APIRouter, Request
from starlette.responses import Response

from ...pipeline import batch
from ...settings import Settings
from .. import schemas
from ..admission import Admission
from ..body import parse_json, paused
from ..runner import GEOJSON, GEOJSON_SEQ, Relay, dump, read_body, wants_stream
from ._docs import problem_spec, ref, request_body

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
        400: problem_spec("Malformed JSON"),
        408: problem_spec("The body did not arrive within STON_BODY_TIMEOUT_S"),
        413: problem_spec("Body larger than the limit"),
        415: problem_spec("Body not sent as application/json or application/geo+json"),
        422: problem_spec("The batch as a whole is invalid (a route's own errors are in its Feature)"),
        503: problem_spec("Too many requests in flight, or the layer store unreachable; see Retry-After"),
    }


async def _batch(request: Request, mode: str) -> Response:
    settings: Settings = request.app.state.settings
    layers = request.app.state.layers
    admission: Admission = request.app.state.admission
    raw = [await read_body(request, settings.max_body_bytes)]
    async with admission.slot("batch"):  # parsing the obstacles is work too
        b = await anyio.to_thread.run_sync(paused, lambda: batch.parse(parse_json(raw.pop()), mode, settings))
    gone = threading.Event()

    def slot() -> AbstractContextManager[bool]:
        # A slot per route, within the batches' share, and none past the batch's deadline.
        return admission.held("batch", gone.is_set, b.deadline)

    def work(emit: Callable[[Any], None], _offer: Callable[[Any], bool]) -> None:
        for rec in batch.run(b, settings, layers, stop=gone.is_set, slot=slot):
            emit(rec)

    if wants_stream(request):
        return await Relay(work, None, gone).response()
    # One FeatureCollection in input order, written route by route as each is
    # solved: no more of it is held than the route being written.
    summary: list[Any] = []
    first = [True]

    def frame(kind: str, rec: Any) -> bytes:
        if kind == "problem":  # the batch failed after its answer began: the summary says so
            summary.append({"problem": rec.body()})
            return b""
        props = rec.get("properties") or {}
        if "ston_summary" in props:
            summary.append(props["ston_summary"])
            return b""
        sep = b"" if first[0] else b","
        first[0] = False
        return sep + dump(rec)

    def tail() -> bytes:
        return b'],"summary":' + dump(summary[0] if summary else {}) + b"}"

    head = b'{"type":"FeatureCollection","features":['
    relay = Relay(work, None, gone, frame=frame, media_type=GEOJSON, head=head, tail=tail)
    return await relay.response()


BODIES = {"tighten": schemas.TightenBatch, "smooth": schemas.SmoothBatch, "route": schemas.PlanBatch}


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
        openapi_extra=request_body(BODIES[mode]),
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
_endpoint(
    "route",
    "Plan many paths against one obstacle set",
    "Each route feature's first and last positions are `from` and `to` of a `/v1/route` request, "
    "against obstacles parsed and indexed once; each is answered with its shortest path as a Feature "
    "(`/v1/route`'s first), the other paths asked for by `alternatives` in `properties.alternatives`, "
    "and `properties.diagnostics.planning`, or with `properties.problem` when it fails.",
)
