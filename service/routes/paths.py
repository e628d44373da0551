"""``POST /v1/tighten`` and ``POST /v1/smooth``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Request
from starlette.responses import Response

from .. import pipeline
from ..observability import Clock
from ..runner import solve, solve_stream, wants_stream
from ._docs import request_body, responses

router = APIRouter(tags=["paths"])


async def _solve(request: Request, mode: str) -> Response:
    """One answer, or with ``Accept: application/geo+json-seq`` the string
    after every sweep as it tightens, then the answer."""
    layers = request.app.state.layers

    def work(
        doc: Any, settings: Any, clock: Clock, stop: Callable[[], bool], progress: Any = None
    ) -> dict[str, Any]:
        return pipeline.PATHS[mode](doc, settings, clock, progress, stop=stop, layers=layers)

    if wants_stream(request):
        return await solve_stream(request, work)
    return await solve(request, work)


@router.post(
    "/tighten",
    summary="Shortest path homotopic to the route among the obstacles",
    response_class=Response,
    responses=responses("A Feature with the tightened LineString", "PathFeature"),
    openapi_extra=request_body("TightenRequest"),
)
async def tighten(request: Request) -> Response:
    """STON tightens the route until it is taut around the obstacles it winds
    between; the result is the shortest path in the route's homotopy class."""

    return await _solve(request, "tighten")


@router.post(
    "/smooth",
    summary="A smooth shorter path, optionally with a clearance",
    response_class=Response,
    responses=responses("A Feature with the smoothed LineString", "PathFeature"),
    openapi_extra=request_body("SmoothRequest"),
)
async def smooth(request: Request) -> Response:
    """The same dynamics stopped at a coarser epsilon (paper sec. 5, fig. 10);
    ``options.clearance_m`` keeps the path that far from every obstacle."""

    return await _solve(request, "smooth")
