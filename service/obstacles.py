"""Obstacle features as the solver sees them, and the shapely checks on routes and paths.

The solver knows point obstacles only.  Point features are used as they
are; lines and polygon rings are sampled: their vertices plus evenly spaced
points on long edges.  Each edge is sampled from its lexicographically
smaller end, so a wall shared by two buildings gives the same points from
both (merged by the index) rather than two near-copies a rounding apart.

Samples can leave gaps, so every path is checked against the features
themselves with shapely and resampled finer when it enters one.

With a clearance, every feature is grown by it first (a shapely buffer
whose chords lie outside the true offset) and the grown shapes stand in for
the features: the string keeps out of them, so it keeps the clearance.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
import shapely.ops
from numpy.typing import NDArray
from shapely import LineString, Point, Polygon
from shapely.strtree import STRtree

import ston_core

from . import geo
from .problems import Problem, invalid

TOUCH_M = 1e-6  # closer than this to the route, an obstacle is on it
QUAD_SEGS = 8  # buffer segments per quarter circle
# Buffer radius per unit of clearance: each chord of the buffer's arcs then
# lies outside the circle of the clearance itself.
CHORD = 1.0 / math.cos(math.pi / (4 * QUAD_SEGS))

Work = dict[int, NDArray[np.float64]]


@dataclass
class Obstacles:
    """Point obstacles for the solver, each tagged with its feature, and the
    shapes a path must keep out of (lines and polygons, grown by any clearance)."""

    points: NDArray[np.float64]
    fids: NDArray[np.intp]
    shapes: list[tuple[int, Any]]
    spacing: float
    tree: STRtree | None = None  # of ``shapes``: pass one built for the same shapes to reuse it

    def __post_init__(self) -> None:
        if self.tree is None and self.shapes:
            self.tree = STRtree([s for _, s in self.shapes])

    def without_near(self, ends: NDArray[np.float64]) -> Obstacles:
        """The same obstacles less the points within TOUCH_M of ``ends`` (a door on a wall)."""
        keep = np.ones(len(self.points), dtype=bool)
        for e in ends:
            keep &= np.hypot(*(self.points - e).T) >= TOUCH_M
        if keep.all():
            return self
        return Obstacles(self.points[keep], self.fids[keep], self.shapes, self.spacing, self.tree)


# Repair (GEOS make_valid) grows much faster than the crossings it must
# node: a 301-point star with 45k crossings takes 1.5 s, a 1001-point one
# 33 s.  A polygon is repaired only within these bounds; a real footprint
# that is invalid crosses itself a few times.
MAX_REPAIR_VERTICES = 10_000
MAX_REPAIR_CROSSINGS = 1000


def _crossings(poly: Polygon, stop_at: int) -> int:
    """How many pairs of ring edges cross, counting no further than ``stop_at``."""
    rings = [poly.exterior, *poly.interiors]
    pts = [shapely.get_coordinates(r) for r in rings]
    segs = np.concatenate([shapely.linestrings(np.stack([p[:-1], p[1:]], axis=1)) for p in pts])
    tree = STRtree(segs)
    found = 0
    for start in range(0, len(segs), 64):  # in chunks, so a star stops early
        found += len(tree.query(segs[start : start + 64], predicate="crosses")[0])
        if found // 2 > stop_at:
            break
    return found // 2


def _repair_bound(layer: geo.Layer, fid: int, poly: Polygon) -> None:
    n = len(shapely.get_coordinates(poly))
    if n > MAX_REPAIR_VERTICES:
        raise invalid(
            layer.pointer(fid),
            f"{layer.describe(fid)} is an invalid polygon of {n} vertices; the service repairs invalid "
            f"polygons of at most {MAX_REPAIR_VERTICES}: repair it before sending",
            "Polygon too complex to repair",
        )
    k = _crossings(poly, MAX_REPAIR_CROSSINGS)
    if k > MAX_REPAIR_CROSSINGS:
        raise invalid(
            layer.pointer(fid),
            f"{layer.describe(fid)} crosses itself more than {MAX_REPAIR_CROSSINGS} times; the service "
            "repairs polygons with fewer self-intersections: repair it before sending",
            "Polygon too complex to repair",
        )


def features(layer: geo.Layer, work: Work) -> tuple[list[tuple[int, Any]], list[str]]:
    """The layer's lines and polygons as shapely geometries in the working plane.

    Invalid polygons are repaired with ``make_valid`` and a warning, within
    the bounds above.  A ring that has collapsed (A, A, B, A) is repaired
    into the line it really is.
    """
    shapes: list[tuple[int, Any]] = []
    warnings: list[str] = []
    for fid, a in layer.lines:
        shapes.append((fid, LineString(work[id(a)])))
    for fid, rings in layer.polygons:
        ws = [work[id(r)] for r in rings]
        poly: Any = Polygon(ws[0], ws[1:])
        if not poly.is_valid:
            reason = shapely.is_valid_reason(poly)
            _repair_bound(layer, fid, poly)
            poly = shapely.make_valid(poly, method="structure")
            warnings.append(f"{layer.describe(fid)} was an invalid polygon ({reason}) and was repaired")
        shapes.extend((fid, part) for part in shapely.get_parts(poly) if not part.is_empty)
    return shapes, warnings


def _sample(ring: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """The vertices of a polyline plus evenly spaced points on each long edge,
    each edge sampled from its lexicographically smaller end."""
    a, b = ring[:-1], ring[1:]
    swap = (b[:, 0] < a[:, 0]) | ((b[:, 0] == a[:, 0]) & (b[:, 1] < a[:, 1]))
    s = np.where(swap[:, None], b, a)
    e = np.where(swap[:, None], a, b)
    n = np.maximum(np.ceil(np.hypot(*(e - s).T) / spacing).astype(np.int64), 1) - 1
    if not n.any():
        return ring
    idx = np.repeat(np.arange(len(s)), n)
    k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n) + 1
    t = k / np.repeat(n + 1, n)
    return np.vstack([ring, s[idx] + t[:, None] * (e - s)[idx]])


def _polylines(shape: Any) -> list[NDArray[np.float64]]:
    """Every ring and line of a shapely geometry, as coordinate arrays."""
    out = []
    for part in shapely.get_parts(shape):
        if part.geom_type == "Polygon":
            out.append(shapely.get_coordinates(part.exterior))
            out.extend(shapely.get_coordinates(r) for r in part.interiors)
        elif part.geom_type == "LineString":
            out.append(shapely.get_coordinates(part))
        elif part.geom_type == "Point":
            out.append(shapely.get_coordinates(part))
    return out


def _count(polylines: Iterable[NDArray[np.float64]], spacing: float) -> float:
    total = 0.0
    for w in polylines:
        seg = np.hypot(*np.diff(w, axis=0).T)
        with np.errstate(over="ignore"):
            total += float(np.sum(np.maximum(np.ceil(seg / spacing), 1.0))) + 1.0
    return total


def _too_many(n: float, spacing: float, limit: int, grown: bool = False) -> Problem:
    if grown:
        return invalid(
            "/options/clearance_m",
            f"obstacles grown by the clearance and sampled every {spacing:.3g} m make {n:.3g} obstacle "
            f"points, above the limit of {limit}; send fewer features or a larger options.densify_m",
            "Obstacle sampling too fine",
        )
    return invalid(
        "/options/densify_m",
        f"sampling obstacle lines and rings every {spacing:.3g} m makes {n:.3g} obstacle points, "
        f"above the limit of {limit}; use a larger spacing or fewer features",
        "Obstacle sampling too fine",
    )


def sample(
    shapes: list[tuple[int, Any]],
    spacing: float,
    limit: int,
    *,
    points: Iterable[tuple[NDArray[np.intp], NDArray[np.float64]]] = (),
    grown: bool = False,
    tree: STRtree | None = None,
) -> Obstacles:
    """Point obstacles: ``points`` (feature indices, coordinates) as they
    are, and every line and ring of ``shapes`` sampled at ``spacing``.  The
    shapes (the features, or the features ``grown`` by a clearance) are what
    paths keep out of; ``tree`` is theirs when one was built already.

    Refused with 422 before any sampling when it would make more than
    ``limit`` points, so a tiny ``densify_m`` cannot exhaust memory.
    """
    points = list(points)
    lines = [(fid, w) for fid, s in shapes for w in _polylines(s)]
    n = sum(len(a) for _, a in points) + _count((w for _, w in lines), spacing)
    if n > limit:
        raise _too_many(n, spacing, limit, grown)
    pts = [a for _, a in points]
    fids = [f for f, _ in points]
    for fid, w in lines:
        pts.append(_sample(w, spacing))
        fids.append(np.full(len(pts[-1]), fid, dtype=np.intp))
    allp = np.vstack(pts) if pts else np.zeros((0, 2))
    fid_arr = np.concatenate(fids) if fids else np.zeros(0, dtype=np.intp)
    return Obstacles(allp, fid_arr, shapes, spacing, tree)


def grow(
    layer: geo.Layer, work: Work, shapes: list[tuple[int, Any]], clearance: float, spacing: float, limit: int
) -> list[tuple[int, Any]]:
    """Every feature, points included, grown by ``clearance`` (working-plane metres).

    Refused with 422 before growing anything when the grown shapes, sampled
    at ``spacing``, would make more than ``limit`` obstacle points: a disc
    per point feature multiplies them by about 33.
    """
    radius = clearance * CHORD
    per_disc = 4 * QUAD_SEGS + 1 + 2 * math.pi * radius / spacing
    n = sum(len(a) for _, a in layer.points) * per_disc
    for _, shape in shapes:
        lines = _polylines(shape)
        n += _count(lines, spacing) + per_disc + sum(len(w) for w in lines) * QUAD_SEGS
    if n > limit:
        raise _too_many(n, spacing, limit, grown=True)
    grown: list[tuple[int, Any]] = []
    for fids, a in layer.points:
        discs = shapely.buffer(shapely.points(work[id(a)]), radius, quad_segs=QUAD_SEGS)
        grown.extend(zip(fids.tolist(), discs.tolist(), strict=True))
    grown.extend((fid, shapely.buffer(s, radius, quad_segs=QUAD_SEGS)) for fid, s in shapes)
    return grown


def touching(route: NDArray[np.float64], index: ston_core.ObstacleIndex) -> int | None:
    """The first obstacle (row of the array ``index`` was built from) within TOUCH_M of the route."""
    a, b = route[:-1], route[1:]
    d = b - a
    length = np.hypot(*d.T)
    ok = length > 0
    if not ok.any() or len(index.points) == 0:
        return None
    a, b, d = a[ok], b[ok], d[ok] / length[ok, None] * TOUCH_M
    n = np.c_[-d[:, 1], d[:, 0]]
    c0, c1, c2, c3 = a - d + n, a - d - n, b + d - n, b + d + n
    _, hit = index.query_triangles(np.vstack([c0, c0]), np.vstack([c1, c2]), np.vstack([c2, c3]))
    return int(index.original_index[hit[0]]) if len(hit) else None


def violation(line: LineString, obs: Obstacles, ends: bool) -> tuple[int, str] | None:
    """The first feature the line enters or crosses, and how.

    Its end points may lie on a feature's boundary (a door on a wall): the
    line is judged without the TOUCH_M-long pieces at its ends, and with
    ``ends`` an end counts as inside only when more than TOUCH_M inside.
    """
    if obs.tree is None or line.length <= 4 * TOUCH_M:
        return None
    inner = shapely.ops.substring(line, 2 * TOUCH_M, line.length - 2 * TOUCH_M)
    for k in obs.tree.query(line):
        fid, shp = obs.shapes[int(k)]
        if shp.geom_type in ("LineString", "MultiLineString"):
            if inner.intersects(shp):
                return fid, "crosses or touches"
            continue
        if inner.relate_pattern(shp, "T********"):
            return fid, "enters the interior of"
        if ends:
            for end in (Point(line.coords[0]), Point(line.coords[-1])):
                if shp.contains(end) and shp.boundary.distance(end) > TOUCH_M:
                    return fid, "has an end point inside"
    return None
