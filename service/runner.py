"""The shared request path of the solver endpoints: admission, body, thread, response."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import anyio
import orjson
from starlette.requests import Request
from starlette.responses import Response

from .body import parse_json, read_limited
from .pipeline import Clock
from .problems import Problem
from .settings import Settings, get_settings

GEOJSON = "application/geo+json"


class Admission:
    """Counts solves in flight; above the limit a request is refused at once with 503."""

    def __init__(self) -> None:
        self.in_flight = 0

    def enter(self, limit: int) -> None:
        if self.in_flight >= limit:
            raise Problem(
                503,
                "Service busy",
                f"{self.in_flight} requests are being solved, the limit is {limit}; retry shortly",
                headers={"Retry-After": "1"},
            )
        self.in_flight += 1

    def leave(self) -> None:
        self.in_flight -= 1


admission = Admission()


async def solve(request: Request, work: Callable[[Any, Settings, Clock], dict[str, Any]]) -> Response:
    settings = get_settings()
    admission.enter(settings.max_in_flight)
    try:
        clock = Clock()
        raw = await read_limited(request, settings.max_body_bytes)
        doc = parse_json(raw)
        del raw
        feature = await anyio.to_thread.run_sync(work, doc, settings, clock)
        t = time.perf_counter()
        props = feature["properties"]
        timings = {k: round(v, 3) for k, v in clock.marks.items()}
        props["diagnostics"]["elapsed_ms"] = timings
        body = orjson.dumps(feature, option=orjson.OPT_SERIALIZE_NUMPY)
        timings["serialise"] = round((time.perf_counter() - t) * 1e3, 3)
        timings["total"] = round(sum(timings.values()), 3)
        # Re-encode with the serialise stage filled in; cheap next to the first pass.
        body = orjson.dumps(feature, option=orjson.OPT_SERIALIZE_NUMPY)
        request.state.diagnostics = {"sweeps": props["diagnostics"].get("sweeps"), "elapsed_ms": timings}
        return Response(body, media_type=GEOJSON)
    finally:
        admission.leave()
