"""The first stage of every solve: a body read into its parts, within the limits.

Nothing here projects or solves; a request that passes is one the later
stages can take, and one that fails is answered with the place in the body
at fault.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pydantic import BaseModel
from pyproj import CRS

from ..geo import geojson, mistakes, plane
from ..layers import Layers
from ..problems import invalid, problem
from ..settings import Settings
from . import refs, request
from .clock import TimeBudget
from .local import Local
from .options import HullOptions


def at_options(name: str) -> str:
    """Where option ``name`` sits in a single request's body."""
    return f"/options/{name}"


@dataclass(frozen=True)
class PathRecord:
    """A tighten or smooth request: its options, route and obstacles, in its CRS."""

    opts: Any  # the endpoint's option model
    crs: CRS  # parsed once, here; ``crs.srs`` is the name the request gave
    route: geojson.Source  # with its lon/lat, taken there once, here
    layer: geojson.Features
    fetched: list[dict[str, Any]]  # what each stored layer gave, for diagnostics.layers
    clearance_m: float  # smooth's clearance on the ground; 0 for tighten
    budget: TimeBudget  # set when the body is parsed; covers every stage after it
    reach_ll: NDArray[np.float64]  # lon/lat points whose grown hull the obstacles were taken for
    warnings: list[str] = field(default_factory=list)  # likely mistakes (service.geo.mistakes)
    subject: str = mistakes.ROUTE  # what the request calls the route: a plan's is ``from and to``
    option_at: Callable[[str], str] = at_options  # where each option sits in the body
    route_at: str = "/route"  # where the route sits in the body (a batch's: its feature)


@dataclass(frozen=True)
class Item:
    """One route of a batch as its stages take it: the route as sent and where it sits in the
    batch, the batch's obstacles and CRS, and the options (the batch's, and the route's own)."""

    route: Any
    ptr: str
    obstacles: Any
    options: dict[str, Any]
    crs: CRS  # the batch's, parsed once for every route
    own: tuple[str, ...] = ()  # the options the route gives of its own (its properties.ston_options)

    def option_at(self, name: str) -> str:
        """Where option ``name`` sits in the batch: the route's own, or the batch's."""
        return f"{self.ptr}/properties/ston_options/{name}" if name in self.own else f"/options/{name}"

    def checked_crs(self) -> CRS:
        """The batch's CRS, once a crs the route names of its own (GeoJSON 2008's) is found the same."""
        own = geojson.legacy_crs(self.route, self.ptr)
        if own is None:
            return self.crs
        crs = request.one_crs([(f"{self.ptr}/crs", own)])
        if not crs.equals(self.crs, ignore_axis_order=True):
            message = (
                f"names {crs.to_string()}, but the batch's coordinates are in {self.crs.to_string()}; "
                "every coordinate of a batch is in one CRS"
            )
            raise problem(
                "Conflicting CRS",
                f"{self.ptr}/crs: {message}",
                errors=[{"pointer": f"{self.ptr}/crs", "message": message}],
            )
        return self.crs


def read_path(doc: Any, model: type[BaseModel], settings: Settings, **how: Any) -> PathRecord:
    """A tighten or smooth body read into its record (see :func:`read_route` for ``how``)."""
    body = request.body(doc, ("route", "obstacles"))
    return read_route(
        body["route"],
        "/route",
        body["obstacles"],
        body.get("options"),
        lambda: request.crs(body, ("route", "obstacles")),
        model,
        settings,
        **how,
    )


def read_item(item: Item, model: type[BaseModel], settings: Settings, **how: Any) -> PathRecord:
    """A batch's route read into its record (see :func:`read_route` for ``how``)."""
    return read_route(
        item.route,
        item.ptr,
        item.obstacles,
        item.options,
        item.checked_crs,
        model,
        settings,
        option_at=item.option_at,
        **how,
    )


def read_route(
    route_value: Any,
    route_ptr: str,
    obstacles: Any,
    options: Any,
    crs_of: Callable[[], CRS],
    model: type[BaseModel],
    settings: Settings,
    *,
    layers: Layers | None = None,
    shared: dict[str, Local] | None = None,
    stop: Callable[[], bool] | None = None,
    within: TimeBudget | None = None,
    since: float | None = None,
    reach_ll: NDArray[np.float64] | None = None,
    option_at: Callable[[str], str] = at_options,
) -> PathRecord:
    """A path request's members read into its record: the route (at ``route_ptr``), its obstacles,
    its options, and its CRS (``crs_of()``, once the route is read).  ``layers`` resolves references
    to stored obstacle layers; ``shared`` holds inline obstacles parsed already (a batch's), and
    ``within`` what is left of a batch's budget.  The time budget is set here, once, from
    ``since`` (when the body was in, so the JSON parse is spent from it; None: now): it covers
    fetching the obstacles as well as the solve; ``stop()`` (the client gone) ends a fetch.
    ``reach_ll``: lon/lat points beyond the route the path may reach (a detour's), whose hull the
    obstacles are taken for as well.  ``option_at(name)``: where option ``name`` sits in the body."""
    opts = request.options(model, options)
    budget = request.budget(opts, settings, within, since)
    route = geojson.route(route_value, route_ptr)
    check_route(route, opts, settings, option_at)
    crs = crs_of()
    geojson.check_seams(route, crs.is_geographic)
    return path_record(
        opts,
        crs,
        route,
        obstacles,
        budget,
        settings,
        layers=layers,
        shared=shared,
        stop=stop,
        reach_ll=reach_ll,
        option_at=option_at,
        route_at=route_ptr,
    )


def check_route(
    route: geojson.Source, opts: Any, settings: Settings, option_at: Callable[[str], str] = at_options
) -> None:
    """422 for a route above the vertex limit, or snapshots of it above theirs."""
    n = len(route.arr)
    if n > settings.max_route_vertices:
        raise invalid(
            route.pointer(0).rsplit("/", 1)[0],
            f"{n} route vertices is above the limit of {settings.max_route_vertices}",
        )
    if len(opts.snapshots) * n > settings.max_snapshot_vertices:
        fit = max(0, settings.max_snapshot_vertices // n)
        raise invalid(
            option_at("snapshots"),
            f"{len(opts.snapshots)} snapshots of a {n}-vertex route would be "
            f"{len(opts.snapshots) * n} vertices, above the limit of "
            f"{settings.max_snapshot_vertices}; ask for at most {fit}",
            "Response too large",
        )


def path_record(
    opts: Any,
    crs: CRS,
    route: geojson.Source,
    obstacles: Any,
    budget: TimeBudget,
    settings: Settings,
    *,
    layers: Layers | None = None,
    shared: dict[str, Local] | None = None,
    stop: Callable[[], bool] | None = None,
    reach_ll: NDArray[np.float64] | None = None,
    area_ll: Any = None,
    versions: dict[str, str] | None = None,
    subject: str = mistakes.ROUTE,
    option_at: Callable[[str], str] = at_options,
    route_at: str = "/route",
) -> PathRecord:
    """A path's record from its parts, each parsed already: the route (in ``crs``) taken to lon/lat,
    and the ``obstacles`` member's features near it fetched, within ``budget``.  ``area_ll``: the
    lon/lat area whose obstacles are taken instead of the route's grown hull's (see
    :func:`.refs.obstacles`); ``versions``: the version each named stored layer is read at (a
    plan's mesh's), unless the request pins its own.  ``subject``: what the warnings about the
    coordinates speak of; a plan's (``from and to``) are its route's ends."""

    def expired() -> bool:
        return budget.expired() or (stop is not None and stop())

    clearance_m = float(getattr(opts, "clearance_m", 0.0))
    ll = route.ll = plane.lonlat(crs, route)
    reach = ll if reach_ll is None else np.vstack([ll, reach_ll])
    layer, fetched, missed = refs.obstacles(
        obstacles,
        "/obstacles",
        crs=crs,
        route_ll=reach,
        grow_m=clearance_m,
        layers=layers,
        shared=shared,
        max_vertices=settings.max_obstacle_vertices,
        expired=expired,
        near=area_ll,
        versions=versions,
    )
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geojson.too_many(nv, settings.max_obstacle_vertices, "/obstacles")
    said = slice(None) if subject == mistakes.ROUTE else [0, -1]
    xy_said, ll_said = route.arr[said], ll[said]
    warnings = mistakes.scale(crs, xy_said, ll_said, subject) + mistakes.far(
        crs, xy_said, ll_said, missed, subject
    )
    if route.z and subject == mistakes.ROUTE:
        warnings.append(mistakes.ELEVATION_DROPPED)
    return PathRecord(
        opts, crs, route, layer, fetched, clearance_m, budget, reach, warnings, subject, option_at, route_at
    )


@dataclass(frozen=True)
class HullRecord:
    """A hull request: its options and every vertex of its GeoJSON, in its CRS."""

    opts: HullOptions
    crs: CRS  # parsed once, here
    budget: TimeBudget
    layer: geojson.Features
    points: NDArray[np.float64]  # every vertex, stacked in the layer's source order


def read_hull(doc: Any, settings: Settings, since: float | None = None) -> HullRecord:
    body = request.body(doc, ("points",))
    opts = request.options(HullOptions, body.get("options"))
    budget = request.budget(opts, settings, since=since)
    layer = geojson.layer(body["points"], "/points")
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geojson.too_many(nv, settings.max_obstacle_vertices, "/points")
    if nv == 0:
        raise invalid("/points", "the hull needs at least 3 distinct points, got none")
    crs = request.crs(body, ("points",))
    allxy = np.vstack([s.arr for s in layer.sources])
    # Collinear points on a projected map are collinear to the user, though
    # the working plane may bend them a micrometre apart.  (On a lon/lat
    # grid a line is no line: a parallel near a pole rings it.)
    if (
        crs.is_projected
        and len(np.unique(allxy, axis=0)) >= 3
        and shapely.MultiPoint(allxy).convex_hull.geom_type != "Polygon"
    ):
        raise invalid("/points", "all hull points are collinear in the request's CRS; the hull has no area")
    return HullRecord(opts, crs, budget, layer, allxy)
