"""From a parsed request body to a GeoJSON Feature: parse, project, solve, serialise.

Everything here runs in a worker thread, never on the event loop.  The
solver's own deadline check inside the sweep loop is what stops the work.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely import LineString

import ston_core
from ston_core.errors import RouteTouchesObstacleError, StonError

from . import clearance, geo, obstacles, output, request
from .layers import Layers, refs
from .layers.local import Local
from .observability import Clock
from .problems import CANCELLED, Problem, from_core, invalid
from .projection import Working, check_finite, choose, parse_crs, to_wgs84
from .schemas import HullOptions, SmoothOptions, TightenOptions
from .settings import Settings

# ``progress(sweep, length_m, coordinates)``: ``coordinates()`` gives the
# string after that sweep in the request's CRS, computed only when called.
Progress = Callable[[int, float, Callable[[], list[Any]]], None]


def _frames(
    progress: Progress | None, w: Working
) -> Callable[[int, float, NDArray[np.float64]], None] | None:
    """The core's per-sweep callback, for ``progress``: the string's coordinates on demand."""
    if progress is None:
        return None
    report = progress

    def callback(sweep: int, length: float, pts: NDArray[np.float64]) -> None:
        report(sweep, length, lambda: w.inverse(pts).tolist())

    return callback


def _lonlat(crs_text: str, route: geo.Source) -> NDArray[np.float64]:
    """The route in WGS 84 lon/lat, checked, to find what a stored layer holds near it."""
    crs = parse_crs(crs_text)
    if crs.is_geographic:
        geo.check_lonlat(route.arr, route.pointer)
    to_ll = to_wgs84(crs)
    if to_ll is None:
        return route.arr
    x, y = to_ll.transform(route.arr[:, 0], route.arr[:, 1])
    ll = np.column_stack([x, y])
    check_finite(ll, route.pointer, "coordinate")
    return ll


def _project(crs_text: Any, srcs: list[geo.Source]) -> tuple[Working, NDArray[np.float64], NDArray[np.intp]]:
    """Check and project every source array; returns the stacked result and each array's start row."""
    crs = parse_crs(crs_text)
    allxy = np.vstack([s.arr for s in srcs])
    starts = np.cumsum([0] + [len(s.arr) for s in srcs])
    where = geo.locator(srcs, starts)
    if crs.is_geographic:
        geo.check_lonlat(allxy, where)
    w = choose(crs, allxy, where)
    proj = w.forward(allxy)
    check_finite(proj, where, "coordinate")
    return w, proj, starts


def _project_all(
    crs_text: Any, route: geo.Source, layer: geo.Layer
) -> tuple[Working, NDArray[np.float64], dict[int, NDArray[np.float64]]]:
    srcs = [route, *layer.sources]
    w, proj, starts = _project(crs_text, srcs)
    work = {id(s.arr): proj[starts[i] : starts[i + 1]] for i, s in enumerate(srcs)}
    return w, work[id(route.arr)], work


def _at(w: Working, pw: NDArray[np.float64]) -> str:
    """A working-plane point as a message quotes it: in the request's CRS."""
    x, y = w.inverse(pw.reshape(1, 2))[0]
    return (
        f"[{x:.7g}, {y:.7g}] ({w.crs.to_string()})"
        if w.geographic
        else f"[{x:.3f}, {y:.3f}] ({w.crs.to_string()})"
    )


def _route_touches(
    w: Working, layer: geo.Layer, obs: obstacles.Obstacles, i: int, segment: int | None
) -> Problem:
    fid = int(obs.fids[i])
    where = f"segment {segment} " if segment is not None else ""
    message = f"the route {where}touches {layer.describe(fid)} at {_at(w, obs.points[i])}"
    return Problem(
        422,
        "Route touches an obstacle",
        f"/route: {message}",
        errors=[
            {"pointer": "/route", "message": message},
            {"pointer": layer.pointer(fid), "message": "touched"},
        ],
    )


def _crosses(layer: geo.Layer, bad: tuple[int, str]) -> Problem:
    fid, how = bad
    message = f"the route {how} {layer.describe(fid)}"
    return Problem(
        422,
        "Route crosses an obstacle",
        f"{layer.pointer(fid)}: {message}",
        errors=[{"pointer": layer.pointer(fid), "message": message}],
    )


def _solver_shapes(
    layer: geo.Layer,
    work: dict[int, NDArray[np.float64]],
    shapes: list[tuple[int, Any]],
    route_w: NDArray[np.float64],
    w: Working,
    spacing: float,
    clearance_m: float,
    limit: int,
) -> tuple[list[tuple[int, Any]] | None, NDArray[np.float64], list[str]]:
    """What the string keeps out of, and the route it starts from: done once,
    whatever the sample spacing.

    Without a clearance these are the features themselves (None).  With one
    they are the features grown by it, and the route is first pushed out of
    them on its own side.
    """
    if clearance_m <= 0:
        return None, route_w, []
    # A part per million more, so that no rounding between planes puts the
    # path a nanometre inside the clearance on the ground.
    r = clearance_m * w.stretch * (1 + 1e-6)
    grown = obstacles.grow(layer, work, shapes, r, spacing, limit)
    grown, warnings = clearance.open_ends(grown, route_w, r, layer.describe)
    plain = clearance.originals(layer, work, shapes)
    geoms: dict[int, Any] = {}
    for fid, g in plain:  # a repaired polygon can come in parts: the gap is to the whole feature
        geoms[fid] = geoms[fid].union(g) if fid in geoms else g

    def explain(fa: int, fb: int, p: NDArray[np.float64]) -> Problem:
        width = float(geoms[fa].distance(geoms[fb])) / w.stretch if fa != fb else 0.0
        return clearance.gap_problem(fa, fb, width, clearance_m, layer.describe, _at(w, p))

    pushed, moved = clearance.push_out(route_w, grown, plain, r, explain)
    if moved:
        warnings.append(
            f"the route passed closer than clearance_m to obstacles; {moved} of its points were pushed out to it"
        )
    return grown, pushed, warnings


def _solver_obstacles(
    layer: geo.Layer,
    work: dict[int, NDArray[np.float64]],
    features: obstacles.Obstacles,
    grown: list[tuple[int, Any]] | None,
    route_w: NDArray[np.float64],
    spacing: float,
    limit: int,
    tree: Any = None,
) -> obstacles.Obstacles:
    """The point obstacles the solver sees at ``spacing``: the features less
    the points at the route's ends (a door on a wall), or the grown shapes."""
    if grown is not None:
        return obstacles.sample(grown, spacing, limit, grown=True, tree=tree)
    points = [(f, work[id(a)]) for f, a in layer.points]
    sampled = obstacles.sample(features.shapes, spacing, limit, points=points, tree=features.tree)
    return sampled.without_near(route_w[[0, -1]])


Stop = Callable[[], bool]


def paths(
    doc: Any,
    mode: str,
    settings: Settings,
    clock: Clock,
    progress: Progress | None = None,
    *,
    stop: Stop | None = None,
    layers: Layers | None = None,
    shared: dict[str, Local] | None = None,
    route_ptr: str = "/route",
) -> dict[str, Any]:
    """``POST /v1/tighten`` and ``/v1/smooth``; ``progress`` follows the solve,
    and ``stop()`` turning true (the client hung up) ends it.  ``layers`` resolves
    references to stored obstacle layers; ``shared`` and ``route_ptr`` serve a
    batch: its inline obstacles parsed once, and where its route sits."""
    body = request.body(doc, ("route", "obstacles"))
    opts = request.options(SmoothOptions if mode == "smooth" else TightenOptions, body.get("options"))
    route = geo.route(body["route"], route_ptr)
    route_xy = route.arr
    if len(route_xy) > settings.max_route_vertices:
        raise invalid(
            route.pointer(0).rsplit("/", 1)[0],
            f"{len(route_xy)} route vertices is above the limit of {settings.max_route_vertices}",
        )
    if len(opts.snapshots) * len(route_xy) > settings.max_snapshot_vertices:
        fit = max(0, settings.max_snapshot_vertices // len(route_xy))
        raise invalid(
            "/options/snapshots",
            f"{len(opts.snapshots)} snapshots of a {len(route_xy)}-vertex route would be "
            f"{len(opts.snapshots) * len(route_xy)} vertices, above the limit of "
            f"{settings.max_snapshot_vertices}; ask for at most {fit}",
            "Response too large",
        )
    crs_text = request.crs_text(body, ("route", "obstacles"))
    clearance_m = getattr(opts, "clearance_m", 0.0)
    layer, fetched = refs.obstacles(
        body["obstacles"],
        "/obstacles",
        crs=parse_crs(crs_text),
        route_ll=lambda: _lonlat(crs_text, route),
        grow_m=clearance_m,
        layers=layers,
        shared=shared,
    )
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geo.too_many(nv, settings.max_obstacle_vertices, "/obstacles")
    clock.lap("parse")
    w, route_w, work = _project_all(crs_text, route, layer)
    clock.lap("project")
    deadline, deadline_ms = request.deadline(opts, settings)
    every = np.vstack([route_w, *work.values()])
    extent = float(np.max(every.max(axis=0) - every.min(axis=0))) or 1.0
    spacing = opts.densify_m or extent / 500.0
    if clearance_m > 0:
        spacing = min(spacing, clearance_m / 2)
    shapes, warnings = obstacles.features(layer, work)
    plain = obstacles.Obstacles(np.zeros((0, 2)), np.zeros(0, dtype=np.intp), shapes, spacing)
    bad = obstacles.violation(LineString(route_w), plain, ends=True) if len(route_w) > 1 else None
    if bad is not None:
        raise _crosses(layer, bad)
    limit = settings.max_obstacle_vertices
    grown, start_w, more = _solver_shapes(layer, work, shapes, route_w, w, spacing, clearance_m, limit)
    warnings += more
    obs = _solver_obstacles(layer, work, plain, grown, route_w, spacing, limit)
    kw: dict[str, Any] = {
        "beta": opts.beta,
        "T": opts.T,
        "epsilon": opts.epsilon,
        "max_sweeps": opts.max_sweeps,
        "deadline": deadline,
        "snapshots": opts.snapshots,
        "verify": opts.verify,
        "callback": _frames(progress, w),
        "measure": w.ground_length,
        "stop": stop,
    }
    for attempt in range(4):
        index = ston_core.ObstacleIndex(obs.points)
        hit = obstacles.touching(start_w, index)
        if hit is not None:
            raise _route_touches(w, layer, obs, hit, None)
        try:
            if mode == "smooth":
                res = ston_core.smooth(start_w, index, **kw)
            else:
                res = ston_core.tighten(start_w, index, schedule=opts.schedule, **kw)
        except RouteTouchesObstacleError as e:
            raise _route_touches(w, layer, obs, e.obstacle_index, e.segment_index) from None
        except StonError as e:
            raise from_core(e, "/obstacles") from None
        if res.stop_reason == "cancelled":
            raise CANCELLED
        hit2 = obstacles.violation(LineString(res.path), obs, ends=False) if len(res.path) > 1 else None
        if hit2 is None:
            break
        if attempt == 3:
            raise invalid(
                layer.pointer(hit2[0]),
                f"the result still {hit2[1]} {layer.describe(hit2[0])} at a sample spacing of {spacing:.3g} m; "
                "send a smaller options.densify_m",
                "Obstacle sampling too coarse",
            )
        spacing /= 4.0
        warnings.append(
            f"the result touched {layer.describe(hit2[0])}; resampled obstacles at {spacing:.3g} m"
        )
        obs = _solver_obstacles(layer, work, plain, grown, route_w, spacing, limit, obs.tree)
    if res.stop_reason == "deadline":
        warnings.append(f"stopped at the deadline of {deadline_ms} ms before converging")
    if opts.verify and res.homotopy_verified is None:
        warnings.append(
            f"verify did not finish within the deadline of {deadline_ms} ms: "
            "homotopy_verified and optimality_gap are unknown"
        )
    clock.lap("solve")
    out_xy = output.back(w, res.path, route_w, route_xy)
    diagnostics: dict[str, Any] = {
        "sweeps": res.sweeps,
        "converged": res.converged,
        "stop_reason": res.stop_reason,
        "processors": {
            "initial": res.processors.initial,
            "final": res.processors.final,
            "inserted": res.processors.inserted,
            "deleted": res.processors.deleted,
        },
        "length_history_m": res.length_history.tolist(),
        "crs": w.crs.to_string(),
        "working_crs": w.label,
        "working_crs_reason": w.reason,
        "obstacle_points": len(obs.points),
        "sample_spacing_m": spacing,
        "warnings": warnings,
    }
    if fetched:
        diagnostics["layers"] = fetched
    if opts.verify:
        gap = res.optimality_gap
        diagnostics["optimality_gap"] = gap if gap is not None and math.isfinite(gap) else None
        diagnostics["homotopy_verified"] = res.homotopy_verified
    if opts.snapshots:
        snaps = sorted(res.snapshots.items())
        total = sum(len(p) for _, p in snaps)
        if total > settings.max_snapshot_vertices:
            # Processors inserted during the run made them larger than asked:
            # keep evenly spaced ones and the last.
            step = math.ceil(total / settings.max_snapshot_vertices)
            snaps = snaps[::-1][::step][::-1]
            warnings.append(
                f"snapshots thinned to every {step}th of those asked, to stay under the size limit"
            )
        diagnostics["snapshots"] = [
            {"sweep": s, "coordinates": output.back(w, p, route_w, route_xy).tolist()} for s, p in snaps
        ]
    return {
        "type": "Feature",
        "geometry": output.line_geometry(w, out_xy),
        "properties": {
            "length_m": res.length,
            "input_length_m": w.ground_length(route_w),
            "diagnostics": diagnostics,
        },
    }


def hull(
    doc: Any, settings: Settings, clock: Clock, progress: Progress | None = None, *, stop: Stop | None = None
) -> dict[str, Any]:
    """``POST /v1/hull``; ``progress`` follows the solve (the band's perimeter), ``stop()`` ends it."""
    body = request.body(doc, ("points",))
    opts = request.options(HullOptions, body.get("options"))
    layer = geo.layer(body["points"], "/points")
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geo.too_many(nv, settings.max_obstacle_vertices, "/points")
    if nv == 0:
        raise invalid("/points", "the hull needs at least 3 distinct points, got none")
    clock.lap("parse")
    allxy = np.vstack([s.arr for s in layer.sources])
    # Collinear points on a projected map are collinear to the user, though
    # the working plane may bend them a micrometre apart.  (On a lon/lat
    # grid a line is no line: a parallel near a pole rings it.)
    crs_text = request.crs_text(body, ("points",))
    if (
        parse_crs(crs_text).is_projected
        and len(np.unique(allxy, axis=0)) >= 3
        and shapely.MultiPoint(allxy).convex_hull.geom_type != "Polygon"
    ):
        raise invalid("/points", "all hull points are collinear in the request's CRS; the hull has no area")
    w, pts_w, _ = _project(crs_text, layer.sources)
    clock.lap("project")
    deadline, _ = request.deadline(opts, settings)
    try:
        h = ston_core.hull(
            pts_w,
            max_sweeps=opts.max_sweeps or 1000,
            deadline=deadline,
            snapshots=opts.snapshots,
            callback=_frames(progress, w),
            measure=w.ground_length,
            stop=stop,
        )
    except StonError as e:
        raise from_core(e, "/points") from None
    if h.stop_reason == "cancelled":
        raise CANCELLED
    clock.lap("solve")
    warnings: list[str] = []
    if h.converged or (len(h.vertices) >= 3 and h.stop_reason == "max_sweeps"):
        ring_w = h.vertices
        # Hull vertices are input points: answer with the request's own coordinates.
        ring = allxy[h.indices]
    else:
        # Stopped early: the band as it stands encloses every point.
        ring_w = h.band
        ring = w.inverse(ring_w)
        warnings.append(
            f"stopped ({h.stop_reason}) before converging: the polygon is the band as it stands, "
            "which encloses every point but is larger than the hull"
        )
    area, perimeter = w.ground_area_perimeter(ring_w)
    if 2 * area < obstacles.TOUCH_M * perimeter:
        # Collinear in the request's CRS, but not quite in the working plane.
        raise invalid(
            "/points",
            f"all hull points are collinear: the hull is {2 * area / perimeter:.2g} m wide, "
            f"under {obstacles.TOUCH_M} m; the hull has no area",
        )
    snapshots = [
        {"sweep": sweep, "coordinates": w.inverse(band).tolist()}
        for sweep, band in sorted(h.snapshots.items())
    ]
    return {
        "type": "Feature",
        "geometry": output.polygon_geometry(w, ring),
        "properties": {
            "area_m2": area,
            "perimeter_m": perimeter,
            "diagnostics": {
                "sweeps": h.sweeps,
                "converged": h.converged,
                "stop_reason": h.stop_reason,
                "processors": {
                    "initial": h.processors.initial,
                    "final": h.processors.final,
                    "inserted": h.processors.inserted,
                    "deleted": h.processors.deleted,
                },
                "length_history_m": h.length_history.tolist(),
                "vertices": len(ring),
                "input_points": nv,
                "crs": w.crs.to_string(),
                "working_crs": w.label,
                "working_crs_reason": w.reason,
                "warnings": warnings,
                **({"snapshots": snapshots} if opts.snapshots else {}),
            },
        },
    }
