"""``POST /v1/tighten``, ``/v1/smooth`` and ``/v1/hull``, each made by one factory
from what sets it apart: its path, its documentation, its models and its work."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fastapi import APIRouter, Request
from pydantic import BaseModel
from starlette.responses import Response

from ...pipeline import stages
from ...pipeline.call import Call
from ...pipeline.clock import Clock
from .. import schemas
from ..runner import solve, solve_stream, wants_stream
from ._docs import request_body, responses

Work = Callable[[Any, Call], dict[str, Any]]  # a pipeline function


@dataclass(frozen=True)
class SolverEndpoint:
    """One solver endpoint.  ``streams``: it answers ``Accept:
    application/geo+json-seq`` with the string after every sweep;
    ``layers``: its obstacles may name stored layers."""

    name: str
    tag: str
    summary: str
    description: str
    ok: str  # what a 200 holds
    request: type[BaseModel]
    response: type[BaseModel]
    example: dict[str, Any]
    work: Work
    streams: bool = True
    layers: bool = True

    def register(self, router: APIRouter) -> None:
        async def endpoint(request: Request) -> Response:
            layers = request.app.state.layers if self.layers else None

            def run(
                doc: Any, settings: Any, clock: Clock, stop: Callable[[], bool], progress: Any = None
            ) -> dict[str, Any]:
                return self.work(doc, Call(settings, clock, progress, stop, layers))

            if self.streams and wants_stream(request):
                return await solve_stream(request, run)
            return await solve(request, run)

        endpoint.__name__ = self.name  # FastAPI's operationId starts with it
        router.add_api_route(
            f"/{self.name}",
            endpoint,
            methods=["POST"],
            tags=[self.tag],
            summary=self.summary,
            description=self.description,
            response_class=Response,
            responses=responses(self.ok, self.response),
            openapi_extra=request_body(self.request, self.example),
        )


ENDPOINTS = (
    SolverEndpoint(
        name="tighten",
        tag="paths",
        summary="Shortest path homotopic to the route among the obstacles",
        description="STON tightens the route until it is taut around the obstacles it winds between; "
        "the result is the shortest path in the route's homotopy class.",
        ok="A Feature with the tightened LineString",
        request=schemas.TightenRequest,
        response=schemas.PathFeature,
        example=schemas.EXAMPLE_TIGHTEN,
        work=stages.MODES["tighten"].work,
    ),
    SolverEndpoint(
        name="smooth",
        tag="paths",
        summary="A smooth shorter path, optionally with a clearance",
        description="The same dynamics stopped at a coarser epsilon (paper sec. 5, fig. 10); "
        "`options.clearance_m` keeps the path that far from every obstacle.",
        ok="A Feature with the smoothed LineString",
        request=schemas.SmoothRequest,
        response=schemas.PathFeature,
        example=schemas.EXAMPLE_SMOOTH,
        work=stages.MODES["smooth"].work,
    ),
    SolverEndpoint(
        name="hull",
        tag="hull",
        summary="Convex hull of every vertex in the GeoJSON, by STON as an elastic band",
        description="The band starts around all points with no fixed processors and tightens until taut "
        "(paper sec. 5, fig. 11).",
        ok="A Feature with the hull Polygon, counter-clockwise",
        request=schemas.HullRequest,
        response=schemas.HullFeature,
        example=schemas.EXAMPLE_HULL,
        work=stages.MODES["hull"].work,
        streams=False,
        layers=False,
    ),
)

router = APIRouter()
for _endpoint in ENDPOINTS:
    _endpoint.register(router)
