"""``POST /v1/hull``."""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.responses import Response

from .. import pipeline
from ..runner import solve
from ._docs import request_body, responses

router = APIRouter(tags=["hull"])


@router.post(
    "/hull",
    summary="Convex hull of every vertex in the GeoJSON, by STON as an elastic band",
    response_class=Response,
    responses=responses("A Feature with the hull Polygon, counter-clockwise", "HullFeature"),
    openapi_extra=request_body("HullRequest"),
)
async def hull(request: Request) -> Response:
    """The band starts around all points with no fixed processors and
    tightens until taut (paper sec. 5, fig. 11)."""
    return await solve(
        request, lambda doc, settings, clock, stop: pipeline.hull(doc, settings, clock, stop=stop)
    )
