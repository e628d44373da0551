"""The first stage of every solve: a body read into its parts, within the limits.

Nothing here projects or solves; a request that passes is one the later
stages can take, and one that fails is answered with the place in the body
at fault.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pydantic import BaseModel

from . import geo, mistakes, plane, request
from .layers import Layers, refs
from .layers.local import Local
from .problems import invalid
from .projection import parse_crs
from .schemas import HullOptions
from .settings import Settings


@dataclass(frozen=True)
class PathRequest:
    """A tighten or smooth request: its options, route and obstacles, in its CRS."""

    opts: Any  # the endpoint's option model
    crs_text: str
    route: geo.Source
    layer: geo.Layer
    fetched: list[dict[str, Any]]  # what each stored layer gave, for diagnostics.layers
    clearance_m: float  # smooth's clearance on the ground; 0 for tighten
    deadline: float  # a time.monotonic() instant: the request's budget runs from its parse
    deadline_ms: int
    warnings: list[str] = field(default_factory=list)  # likely mistakes (service.mistakes)


def path(
    doc: Any,
    model: type[BaseModel],
    settings: Settings,
    *,
    layers: Layers | None = None,
    shared: dict[str, Local] | None = None,
    route_ptr: str = "/route",
    stop: Callable[[], bool] | None = None,
) -> PathRequest:
    """``layers`` resolves references to stored obstacle layers; ``shared`` and
    ``route_ptr`` serve a batch: its inline obstacles parsed once, and where
    its route sits.  The deadline is set here, once: it covers fetching the
    obstacles as well as the solve; ``stop()`` (the client gone) ends a fetch."""
    body = request.body(doc, ("route", "obstacles"))
    opts = request.options(model, body.get("options"))
    deadline, deadline_ms = request.deadline(opts, settings)

    def expired() -> bool:
        return time.monotonic() >= deadline or (stop is not None and stop())

    route = geo.route(body["route"], route_ptr)
    n = len(route.arr)
    if n > settings.max_route_vertices:
        raise invalid(
            route.pointer(0).rsplit("/", 1)[0],
            f"{n} route vertices is above the limit of {settings.max_route_vertices}",
        )
    if len(opts.snapshots) * n > settings.max_snapshot_vertices:
        fit = max(0, settings.max_snapshot_vertices // n)
        raise invalid(
            "/options/snapshots",
            f"{len(opts.snapshots)} snapshots of a {n}-vertex route would be "
            f"{len(opts.snapshots) * n} vertices, above the limit of "
            f"{settings.max_snapshot_vertices}; ask for at most {fit}",
            "Response too large",
        )
    crs_text = request.crs_text(body, ("route", "obstacles"))
    crs = parse_crs(crs_text)
    clearance_m = float(getattr(opts, "clearance_m", 0.0))
    ll = plane.lonlat(crs_text, route)
    layer, fetched, missed = refs.obstacles(
        body["obstacles"],
        "/obstacles",
        crs=crs,
        route_ll=ll,
        grow_m=clearance_m,
        layers=layers,
        shared=shared,
        max_vertices=settings.max_obstacle_vertices,
        expired=expired,
    )
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geo.too_many(nv, settings.max_obstacle_vertices, "/obstacles")
    warnings = mistakes.scale(crs, route.arr, ll) + mistakes.far(crs, route.arr, ll, missed)
    return PathRequest(opts, crs_text, route, layer, fetched, clearance_m, deadline, deadline_ms, warnings)


@dataclass(frozen=True)
class HullRequest:
    """A hull request: its options and every vertex of its GeoJSON, in its CRS."""

    opts: HullOptions
    crs_text: str
    layer: geo.Layer
    points: NDArray[np.float64]  # every vertex, stacked in the layer's source order


def hull(doc: Any, settings: Settings) -> HullRequest:
    body = request.body(doc, ("points",))
    opts = request.options(HullOptions, body.get("options"))
    layer = geo.layer(body["points"], "/points")
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geo.too_many(nv, settings.max_obstacle_vertices, "/points")
    if nv == 0:
        raise invalid("/points", "the hull needs at least 3 distinct points, got none")
    crs_text = request.crs_text(body, ("points",))
    allxy = np.vstack([s.arr for s in layer.sources])
    # Collinear points on a projected map are collinear to the user, though
    # the working plane may bend them a micrometre apart.  (On a lon/lat
    # grid a line is no line: a parallel near a pole rings it.)
    if (
        parse_crs(crs_text).is_projected
        and len(np.unique(allxy, axis=0)) >= 3
        and shapely.MultiPoint(allxy).convex_hull.geom_type != "Polygon"
    ):
        raise invalid("/points", "all hull points are collinear in the request's CRS; the hull has no area")
    return HullRequest(opts, crs_text, layer, allxy)
