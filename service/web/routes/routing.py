"""``POST /v1/route``: plan the shortest path between two points, with alternatives."""

from __future__ import annotations

import threading
from typing import Any

import orjson
from fastapi import APIRouter, Request
from starlette.responses import Response

from ...pipeline import plan
from ...pipeline.call import Call
from ...pipeline.clock import Clock
from ...settings import Settings
from .. import schemas
from ..body import parse_json, paused
from ..runner import GEOJSON, read_body, timed, watched
from ._docs import problem_spec, ref, request_body

router = APIRouter(tags=["paths"])


@router.post(
    "/route",
    summary="The shortest path between two points among the obstacles, and alternatives in other homotopy classes",
    response_class=Response,
    responses={
        200: {
            "description": "A FeatureCollection of paths, shortest first",
            "content": {GEOJSON: {"schema": ref(schemas.RouteAnswer)}},
        },
        400: problem_spec("Malformed JSON"),
        413: problem_spec("Body larger than the limit"),
        415: problem_spec("Body not sent as application/json or application/geo+json"),
        422: problem_spec(
            "Invalid input, an end inside an obstacle, no path at all, or a search too large for one plan"
        ),
        503: problem_spec(
            "Too many requests in flight, the layer store unreachable, or the deadline passed before a "
            "path was found; see Retry-After"
        ),
    },
    openapi_extra=request_body(schemas.RouteRequest, schemas.EXAMPLE_ROUTE),
)
async def route(request: Request) -> Response:
    """The corridor's free space is triangulated with the obstacles' edges as constraints and its
    channels searched best first; each path found is made taut by STON among the obstacles'
    vertices and checked as tighten's answers are (``verify`` adds the exact reference)."""
    settings: Settings = request.app.state.settings
    layers = request.app.state.layers
    raw = [await read_body(request, settings.max_body_bytes)]
    clock = Clock()
    gone = threading.Event()
    answer: list[Any] = []

    def work() -> None:
        answer.append(plan.route(parse_json(raw.pop()), Call(settings, clock, None, gone.is_set, layers)))

    async with request.app.state.admission.slot():
        await watched(request, gone, paused, work)
    doc = answer[0]
    timings = {k: round(v, 3) for k, v in clock.marks.items()} | doc["diagnostics"]["elapsed_ms"]
    doc["diagnostics"]["elapsed_ms"] = timings
    best = doc["features"][0]["properties"]["diagnostics"] if doc["features"] else {}
    return Response(
        orjson.dumps(doc), media_type=GEOJSON, headers=timed(request, timings, best.get("sweeps"))
    )
