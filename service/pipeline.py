"""From a parsed request body to a GeoJSON Feature: parse, project, solve, serialise.

Everything here runs in a worker thread, never on the event loop.  The
solver's own deadline check inside the sweep loop is what stops the work.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
import shapely.affinity
from numpy.typing import NDArray
from pydantic import BaseModel, ValidationError
from shapely import LineString, Point, Polygon
from shapely.strtree import STRtree

import ston_core
from ston_core.errors import ClearanceError, RouteTouchesObstacleError, StonError

from . import geo
from .problems import Problem, from_core, invalid
from .projection import Working, check_finite, choose, parse_crs
from .schemas import HullOptions, SmoothOptions, TightenOptions
from .settings import Settings

Progress = Callable[[int, float], None]


@dataclass
class Clock:
    marks: dict[str, float] = field(default_factory=dict)
    t: float = field(default_factory=time.perf_counter)

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.marks[stage] = self.marks.get(stage, 0.0) + (now - self.t) * 1e3
        self.t = now


def _options(model: type[BaseModel], raw: Any) -> Any:
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise invalid("/options", "must be an object")
    try:
        return model.model_validate(raw)
    except ValidationError as e:
        errs = [
            {"pointer": "/options/" + "/".join(str(p) for p in err["loc"]), "message": err["msg"]}
            for err in e.errors()
        ]
        detail = "; ".join(f"{x['pointer']}: {x['message']}" for x in errs)
        raise Problem(422, "Invalid request", detail, errors=errs) from None


def _body(doc: Any, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(doc, dict):
        raise invalid("", "the body must be a JSON object")
    for k in keys:
        if k not in doc:
            raise invalid(f"/{k}", "is required")
    extra = sorted(set(doc) - {*keys, "crs", "options"})
    if extra:
        raise invalid(f"/{extra[0]}", "is not a known member of the request")
    return doc


def _deadline(opts: Any, settings: Settings) -> tuple[float, int]:
    ms = opts.deadline_ms if opts.deadline_ms is not None else settings.default_deadline_ms
    ms = min(ms, settings.max_deadline_ms)
    return time.monotonic() + ms / 1e3, ms


def _length(p: NDArray[np.float64]) -> float:
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


# -- obstacles ------------------------------------------------------------------


@dataclass
class Obstacles:
    points: NDArray[np.float64]  # point obstacles for the solver (working CRS)
    fids: NDArray[np.intp]  # feature index of each point
    shapes: list[tuple[int, Any]]  # (feature index, shapely line or polygon) for the checks
    warnings: list[str]


def _sample(ring: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """The vertices of a polyline plus evenly spaced points on each long edge."""
    a, b = ring[:-1], ring[1:]
    seg = np.hypot(*(b - a).T)
    n = np.maximum(np.ceil(seg / spacing).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(a)), n)
    t = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    pts = a[idx] + t[:, None] * (b - a)[idx]
    return np.vstack([pts, ring[-1:]])


def _sample_count(layer: geo.Layer, work: dict[int, NDArray[np.float64]], spacing: float) -> float:
    """How many points sampling every line and ring at ``spacing`` would make."""
    total = float(sum(len(a) for _, a in layer.points))
    polylines = [a for _, a in layer.lines] + [r for _, rings in layer.polygons for r in rings]
    for a in polylines:
        w = work[id(a)]
        seg = np.hypot(*np.diff(w, axis=0).T)
        with np.errstate(over="ignore"):
            total += float(np.sum(np.maximum(np.ceil(seg / spacing), 1.0))) + 1.0
    return total


def obstacles(
    layer: geo.Layer, work: dict[int, NDArray[np.float64]], spacing: float, limit: int
) -> Obstacles:
    """Point obstacles from every feature: points as they are, lines and rings sampled.

    Refused with 422 before any sampling when it would make more than
    ``limit`` points, so a tiny ``densify_m`` cannot exhaust memory.
    """
    n = _sample_count(layer, work, spacing)
    if n > limit:
        raise invalid(
            "/options/densify_m",
            f"sampling obstacle lines and rings every {spacing:.3g} m makes {n:.3g} obstacle points, "
            f"above the limit of {limit}; use a larger spacing or fewer features",
            "Obstacle sampling too fine",
        )
    pts: list[NDArray[np.float64]] = [work[id(a)] for _, a in layer.points]
    fids: list[Any] = [f for f, _ in layer.points]
    shapes: list[tuple[int, Any]] = []
    warnings: list[str] = []
    for fid, a in layer.lines:
        w = work[id(a)]
        pts.append(_sample(w, spacing))
        fids.append(np.full(len(pts[-1]), fid, dtype=np.intp))
        shapes.append((fid, LineString(w)))
    for fid, rings in layer.polygons:
        ws = [work[id(r)] for r in rings]
        for w in ws:
            pts.append(_sample(w, spacing))
            fids.append(np.full(len(pts[-1]), fid, dtype=np.intp))
        poly = Polygon(ws[0], ws[1:])
        if not poly.is_valid:
            reason = shapely.is_valid_reason(poly)
            poly = shapely.make_valid(poly, method="structure")
            warnings.append(f"obstacle feature {fid} was an invalid polygon ({reason}) and was repaired")
            bnd = shapely.get_coordinates(poly.boundary)
            pts.append(bnd)
            fids.append(np.full(len(bnd), fid, dtype=np.intp))
        shapes.append((fid, poly))
    allp = np.vstack(pts) if pts else np.zeros((0, 2))
    fid_arr = np.concatenate(fids) if fids else np.zeros(0, dtype=np.intp)
    return Obstacles(allp, fid_arr, shapes, warnings)


def _violations(line: LineString, obs: Obstacles, tree: STRtree | None, ends: bool) -> tuple[int, str] | None:
    """The first obstacle feature the line enters or crosses."""
    if tree is None:
        return None
    for k in tree.query(line):
        fid, shp = obs.shapes[int(k)]
        if shp.geom_type in ("LineString", "MultiLineString"):
            if line.intersects(shp):
                return fid, "crosses or touches obstacle line"
            continue
        if line.relate_pattern(shp, "T********"):
            return fid, "enters the interior of obstacle polygon"
        if ends:
            for end in (Point(line.coords[0]), Point(line.coords[-1])):
                if shp.contains(end):
                    return fid, "has an end point inside obstacle polygon"
    return None


# -- tighten and smooth ---------------------------------------------------------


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
    crs_text: Any, route_xy: NDArray[np.float64], route_ptr: str, layer: geo.Layer
) -> tuple[Working, NDArray[np.float64], dict[int, NDArray[np.float64]]]:
    srcs = [geo.Source(route_xy, route_ptr), *layer.sources]
    w, proj, starts = _project(crs_text, srcs)
    work = {id(s.arr): proj[starts[i] : starts[i + 1]] for i, s in enumerate(srcs)}
    return w, work[id(route_xy)], work


def _back(w: Working, path_w: NDArray[np.float64], route_xy: NDArray[np.float64]) -> NDArray[np.float64]:
    out = w.inverse(path_w)
    out[0], out[-1] = route_xy[0], route_xy[-1]  # bit-for-bit the request's end points
    if not np.all(np.isfinite(out)):
        raise Problem(422, "Projection failed", "the result cannot be projected back to the request CRS")
    return out


def _line_geometry(w: Working, xy: NDArray[np.float64]) -> dict[str, Any]:
    """A LineString, or a MultiLineString cut at the antimeridian (RFC 7946 3.1.9)."""
    if not w.geographic:
        return {"type": "LineString", "coordinates": xy.tolist()}
    jumps = np.nonzero(np.abs(np.diff(xy[:, 0])) > 180)[0]
    if len(jumps) == 0:
        return {"type": "LineString", "coordinates": xy.tolist()}
    parts, cur = [], [xy[0].tolist()]
    for i in range(len(xy) - 1):
        p, q = xy[i], xy[i + 1]
        if i in set(jumps.tolist()):
            side = 180.0 if p[0] > 0 else -180.0
            q_un = q[0] + (360.0 if side > 0 else -360.0)
            t = (side - p[0]) / (q_un - p[0])
            lat = float(p[1] + t * (q[1] - p[1]))
            cur.append([side, lat])
            parts.append(cur)
            cur = [[-side, lat]]
        cur.append(q.tolist())
    parts.append(cur)
    return {"type": "MultiLineString", "coordinates": parts}


def paths(
    doc: Any, mode: str, settings: Settings, clock: Clock, progress: Progress | None = None
) -> dict[str, Any]:
    """``POST /v1/tighten`` and ``/v1/smooth``; ``progress(sweep, length_m)`` follows the solve."""
    body = _body(doc, ("route", "obstacles"))
    opts = _options(SmoothOptions if mode == "smooth" else TightenOptions, body.get("options"))
    route_xy, route_ptr = geo.route(body["route"])
    if len(route_xy) > settings.max_route_vertices:
        raise invalid(
            route_ptr, f"{len(route_xy)} route vertices is above the limit of {settings.max_route_vertices}"
        )
    layer = geo.layer(body["obstacles"], "/obstacles")
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geo.too_many(nv, settings.max_obstacle_vertices, "/obstacles")
    clock.lap("parse")
    w, route_w, work = _project_all(body.get("crs", "EPSG:4326"), route_xy, route_ptr, layer)
    clock.lap("project")
    deadline, deadline_ms = _deadline(opts, settings)
    every = np.vstack([route_w, *work.values()])
    extent = float(np.max(every.max(axis=0) - every.min(axis=0))) or 1.0
    spacing = opts.densify_m or extent / 500.0
    obs = obstacles(layer, work, spacing, settings.max_obstacle_vertices)
    tree = STRtree([s for _, s in obs.shapes]) if obs.shapes else None
    bad = _violations(LineString(route_w), obs, tree, ends=True) if len(route_w) > 1 else None
    if bad is not None:
        raise invalid("/obstacles", f"the route {bad[1]} {bad[0]}", "Route crosses an obstacle")
    warnings = list(obs.warnings)
    kw: dict[str, Any] = {
        "beta": opts.beta,
        "T": opts.T,
        "epsilon": opts.epsilon,
        "max_sweeps": opts.max_sweeps,
        "deadline": deadline,
        "snapshots": opts.snapshots,
        "verify": opts.verify,
        "callback": progress,
    }
    for attempt in range(4):
        try:
            if mode == "smooth":
                res = ston_core.smooth(route_w, obs.points, clearance=opts.clearance_m, **kw)
            else:
                res = ston_core.tighten(route_w, obs.points, schedule=opts.schedule, **kw)
        except (RouteTouchesObstacleError, ClearanceError) as e:
            what = "touches" if isinstance(e, RouteTouchesObstacleError) else "comes within the clearance of"
            i = e.obstacle_index
            where = f"obstacle feature {int(obs.fids[i])}" if 0 <= i < len(obs.fids) else "a clearance disc"
            raise invalid("/route", f"the route {what} {where}: {e}", "Route touches an obstacle") from None
        except StonError as e:
            raise from_core(e, "/obstacles") from None
        hit = _violations(LineString(res.path), obs, tree, ends=False) if len(res.path) > 1 else None
        if hit is None:
            break
        if attempt == 3:
            raise invalid(
                "/obstacles",
                f"the result still {hit[1]} {hit[0]} at a sample spacing of {spacing:.3g} m; "
                "send a smaller options.densify_m",
                "Obstacle sampling too coarse",
            )
        spacing /= 4.0
        warnings.append(
            f"the result touched obstacle feature {hit[0]}; resampled obstacles at {spacing:.3g} m"
        )
        obs = obstacles(layer, work, spacing, settings.max_obstacle_vertices)
    if res.stop_reason == "deadline":
        warnings.append(f"stopped at the deadline of {deadline_ms} ms before converging")
    clock.lap("solve")
    out_xy = _back(w, res.path, route_xy)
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
        "working_crs": w.name(),
        "obstacle_points": len(obs.points),
        "sample_spacing_m": spacing,
        "warnings": warnings,
    }
    if opts.verify:
        gap = res.optimality_gap
        diagnostics["optimality_gap"] = gap if gap is not None and math.isfinite(gap) else None
        diagnostics["homotopy_verified"] = res.homotopy_verified
    if opts.snapshots:
        diagnostics["snapshots"] = [
            {"sweep": s, "coordinates": _back(w, p, route_xy).tolist()}
            for s, p in sorted(res.snapshots.items())
        ]
    feature = {
        "type": "Feature",
        "geometry": _line_geometry(w, out_xy),
        "properties": {
            "length_m": res.length,
            "input_length_m": _length(route_w),
            "diagnostics": diagnostics,
        },
    }
    return feature


# -- hull -------------------------------------------------------------------------


def _ccw_rings(geom: Any) -> list[list[list[float]]]:
    """The polygons of ``geom`` as GeoJSON Polygon coordinates, exteriors counter-clockwise."""
    polys = [g for g in getattr(geom, "geoms", [geom]) if g.geom_type == "Polygon" and not g.is_empty]
    return [[shapely.get_coordinates(shapely.orient_polygons(p).exterior).tolist()] for p in polys]


def _polygon_geometry(w: Working, ring: NDArray[np.float64]) -> dict[str, Any]:
    """A Polygon from an open ring, or a MultiPolygon cut at the antimeridian (RFC 7946 3.1.9).

    The ring's order comes from the working plane; in lon/lat it is unwrapped
    to continuous longitudes, cut at every multiple of 180, and the pieces
    shifted back.  A ring that winds once around a pole is closed through it.
    """
    steps = np.zeros(len(ring))
    winding = 0.0
    if w.geographic:
        d = np.diff(np.r_[ring[:, 0], ring[:1, 0]])
        wrap = np.where(d > 180, -360.0, np.where(d < -180, 360.0, 0.0))
        steps[1:] = np.cumsum(wrap[:-1])
        winding = float(wrap.sum())
    if not np.any(steps) and winding == 0:
        geom = Polygon(ring)
        return {"type": "Polygon", "coordinates": _ccw_rings(geom)[0]}
    un = np.c_[ring[:, 0] + steps, ring[:, 1]]
    if winding:
        # Around a pole: the unwrapped ring ends a whole turn from its start;
        # close it along the pole.  Counter-clockwise seen from outside the
        # sphere runs east around the north pole and west around the south.
        pole = 90.0 if winding > 0 else -90.0
        lon_close = un[0, 0] + winding
        un = np.vstack([un, [lon_close, ring[0, 1]], [lon_close, pole], [un[0, 0], pole]])
    geom = shapely.make_valid(Polygon(un))
    lo = math.floor((float(un[:, 0].min()) + 180.0) / 360.0)
    hi = math.floor((float(un[:, 0].max()) + 180.0) / 360.0)
    pieces = []
    for k in range(lo, hi + 1):
        box = shapely.box(-180.0 + 360.0 * k, -90.0, 180.0 + 360.0 * k, 90.0)
        part = shapely.intersection(geom, box)
        if not part.is_empty:
            pieces.append(shapely.affinity.translate(part, xoff=-360.0 * k))
    # Pieces of one side that meet along a cut (a polar cap's seam) merge again.
    rings = _ccw_rings(shapely.union_all(pieces))
    if len(rings) == 1:
        return {"type": "Polygon", "coordinates": rings[0]}
    return {"type": "MultiPolygon", "coordinates": rings}


def hull(doc: Any, settings: Settings, clock: Clock, progress: Progress | None = None) -> dict[str, Any]:
    """``POST /v1/hull``; ``progress(sweep, perimeter_m)`` follows the solve."""
    body = _body(doc, ("points",))
    opts = _options(HullOptions, body.get("options"))
    layer = geo.layer(body["points"], "/points")
    nv = layer.vertex_count()
    if nv > settings.max_obstacle_vertices:
        raise geo.too_many(nv, settings.max_obstacle_vertices, "/points")
    if nv == 0:
        raise invalid("/points", "the hull needs at least 3 distinct points, got none")
    clock.lap("parse")
    allxy = np.vstack([s.arr for s in layer.sources])
    w, pts_w, _ = _project(body.get("crs", "EPSG:4326"), layer.sources)
    clock.lap("project")
    deadline, _ = _deadline(opts, settings)
    try:
        h = ston_core.hull(
            pts_w,
            max_sweeps=opts.max_sweeps or 1000,
            deadline=deadline,
            snapshots=opts.snapshots,
            callback=progress,
        )
    except StonError as e:
        raise from_core(e, "/points") from None
    clock.lap("solve")
    warnings: list[str] = []
    if h.converged or (len(h.vertices) >= 3 and h.stop_reason == "max_sweeps"):
        ring_w = h.vertices
        # Hull vertices are input points: answer with the request's own coordinates.
        lookup = {tuple(p): i for i, p in enumerate(pts_w.tolist())}
        ring = np.array([allxy[lookup[tuple(p)]] for p in ring_w.tolist()])
    else:
        # Stopped early: the band as it stands encloses every point.
        ring_w = h.band
        ring = w.inverse(ring_w)
        warnings.append(
            f"stopped ({h.stop_reason}) before converging: the polygon is the band as it stands, "
            "which encloses every point but is larger than the hull"
        )
    poly_w = Polygon(ring_w)
    snapshots = [
        {"sweep": sweep, "coordinates": w.inverse(band).tolist()}
        for sweep, band in sorted(h.snapshots.items())
    ]
    return {
        "type": "Feature",
        "geometry": _polygon_geometry(w, ring),
        "properties": {
            "area_m2": float(poly_w.area),
            "perimeter_m": float(poly_w.length),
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
                "working_crs": w.name(),
                "warnings": warnings,
                **({"snapshots": snapshots} if opts.snapshots else {}),
            },
        },
    }
