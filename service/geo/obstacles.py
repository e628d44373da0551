"""Obstacle features as the solver sees them: their vertices, and the certificate every answer carries.

The solver knows point obstacles only.  Point features are used as they
are; lines and polygon rings (holes included) reach it as their vertices
and nothing else.  No edge is sampled, and none needs to be:

**Theorem.**  Let the obstacles be the closed edges of lines and rings and
their vertices.  A string that starts from a route meeting no edge except
at its two end points (a door on a wall), swept by the moves of
:mod:`ston_core` with the vertices as its point obstacles, meets no edge
except at its end points after every move.  So it never enters a polygon.

*Lemma* (the fact to build on).  Let a-b-c be three consecutive processors,
``T`` the closed triangle (a, b, c), not flat, ``S`` the obstacle vertices
in ``T``, and ``H`` the convex hull of {a, c} and ``S``.  If the string
meets no edge but at its end points, every edge piece inside ``T`` lies in
``H``.  *Proof.*  An edge meets ``T`` in one segment (both are convex).
Each end of that segment is an end of the edge, so a vertex in ``T`` and in
``S`` (or the route end a or c itself), or a point where the edge leaves
``T``.  It cannot leave through a-b or b-c, which it does not meet (a
vertex lying there would be in ``S``, and processors sit on no edge: see
below), so it leaves through the base a-c, which lies in ``H``.  Both ends
are in ``H``, and so is the segment between them.

*The moves.*  :mod:`ston_core._sweep` says which region each move sweeps,
and decides with exact orientation tests on the floats every point it
places.  Processors of a pass are pairwise non-adjacent, so each move is
made against a fixed a and c, whatever the others do.

- *Retire* (fast schedule): the closed ``T`` holds no vertex (the index's
  query is exact and closed), so ``H`` is the segment a-c and the new
  segment a-c is ``H``; an edge meeting it would meet ``H``... and lie in it,
  so along a-c with both ends at a and c: it would pass through a processor.
  A flat ``T`` is the segment spanning a, b and c, and a-c lies inside the
  old string.
- *Midpoint* (paper schedule, empty ``T``): b goes to the midpoint of a-c,
  nudged toward b by ulps until the exact test puts it in the closed ``T``,
  so the new string lies in ``T`` and meets ``H`` = a-c only at a and c.
- *Replace* (obstacles in ``T``): b becomes processors q1..qn, each placed
  strictly inside the wedge of the extensions of the two hull edges at its
  hull vertex, and in the closed ``T`` (all decided exactly).  Each new
  segment q_j q_j+1 lies strictly beyond the line of the hull edge
  v_j v_j+1, and a-q1, qn-c meet ``H`` only at a and c: the new string
  misses ``H`` but at its ends, so by the lemma it meets no edge.  The
  vertices on the base a-c only: one processor just off the middle one, on
  b's side, and the same holds.  Processors that a later check drops sweep
  their own empty triangle: a retirement.
- *Pull* (paper schedule, one obstacle p): b moves toward p to a point of
  the closed ``T`` with p strictly inside the new triangle's side: the new
  string a-b'-c misses ``H`` = triangle (a, p, c) but at a and c.

Every new processor lies in ``T`` outside ``H``, where no edge runs, so no
processor sits on an edge: the induction closes.  The shortest path
homotopic to a route among polygons bends only at their vertices, and the
string converges to it.

*Ends and touching.*  The vertices within ``TOUCH_M`` of a route end are
left out (a door at a corner), and a door may lie anywhere on a wall.  A
door's end may project a nanometre inside its wall: then the first segment
crosses that wall within a nanometre of the door, and so does the answer's,
never deeper.  A vertex the route touches elsewhere is taken to the side a
taut string holds it on (:func:`unpin`: an answer sent back touches every
corner it bends at); one with no such side (straight through a point
obstacle) is refused with 422, as a route through an obstacle has no
homotopy class.

*The certificate.*  Every answer is still checked with shapely against the
features themselves (:func:`violation`): by the theorem it cannot fire, and
if it ever did the answer would be a problem document naming the feature,
never a silently wrong path.

With a clearance, every feature is grown by it first (a shapely buffer
whose chords lie outside the true offset), and the grown shapes are the
obstacles in the same way, through their vertices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
import shapely.ops
from numpy.typing import NDArray
from shapely.strtree import STRtree

import ston_core

from ..problems import invalid
from . import geojson
from .repair import REQUEST_CROSSINGS, Budget

TOUCH_M = 1e-6  # closer than this to the route, an obstacle is on it
QUAD_SEGS = 8  # buffer segments per quarter circle
# Buffer radius per unit of clearance, so that each chord of the buffer's arcs
# lies outside the circle of the clearance itself.  GEOS divides a corner's
# arc into a rounded number of equal steps, each up to 1.5 times the quarter
# circle's pi / (2 QUAD_SEGS), so a chord spans up to 3 pi / (4 QUAD_SEGS):
# with the radius widened only for the nominal step, buffers of footprints
# dipped 0.6% inside the clearance (measured on 3000 random polygons).
CHORD = 1.0 / math.cos(3 * math.pi / (8 * QUAD_SEGS))

Work = list[NDArray[np.float64]]  # the rows of each of a layer's sources in the working plane


@dataclass
class Outlines:
    """The lines and polygons a path must keep out of, each tagged with its feature."""

    geoms: NDArray[np.object_]
    fids: NDArray[np.intp]
    tree: STRtree | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.tree is None and len(self.geoms):
            self.tree = STRtree(self.geoms)

    @classmethod
    def of(cls, pairs: list[tuple[int, Any]]) -> Outlines:
        geoms = np.empty(len(pairs), dtype=object)
        geoms[:] = [g for _, g in pairs]
        return cls(geoms, np.fromiter((f for f, _ in pairs), dtype=np.intp, count=len(pairs)))

    def pairs(self) -> list[tuple[int, Any]]:
        return list(zip(self.fids.tolist(), self.geoms.tolist(), strict=True))


@dataclass(frozen=True)
class Obstacles:
    """Point obstacles for the solver, each tagged with its feature."""

    points: NDArray[np.float64]
    fids: NDArray[np.intp]

    def without_near(self, ends: NDArray[np.float64]) -> Obstacles:
        """The same obstacles less those within TOUCH_M of ``ends`` (a door at a corner)."""
        keep = np.ones(len(self.points), dtype=bool)
        for e in ends:
            keep &= np.hypot(*(self.points - e).T) >= TOUCH_M
        if keep.all():
            return self
        return Obstacles(self.points[keep], self.fids[keep])


def features(layer: geojson.Features, work: Work, budget: Budget | None = None) -> tuple[Outlines, list[str]]:
    """The layer's lines and polygons as shapely geometries in the working plane, built at once.

    Invalid polygons are repaired with ``make_valid`` and a warning, within
    the request's repair ``budget`` (:mod:`service.geo.repair`).  A ring that has
    collapsed (A, A, B, A) is repaired into the line it really is.
    """
    budget = budget or Budget(REQUEST_CROSSINGS)
    geoms: list[Any] = [shapely.linestrings(work[k]) for _, k in layer.lines]
    fids: list[int] = [f for f, _ in layer.lines]
    warnings: list[str] = []
    if layer.polygons:
        rings = [work[r] for _, rs in layer.polygons for r in rs]
        ring_of = np.repeat(np.arange(len(layer.polygons)), [len(rs) for _, rs in layer.polygons])
        lengths = [len(r) for r in rings]
        lr = shapely.linearrings(np.concatenate(rings), indices=np.repeat(np.arange(len(rings)), lengths))
        polys = shapely.polygons(lr, indices=ring_of)
        bad = np.nonzero(~shapely.is_valid(polys))[0]
        pf = [f for f, _ in layer.polygons]
        out: list[Any] = list(polys)
        for k in bad.tolist():
            fid = pf[k]
            reason = shapely.is_valid_reason(polys[k])
            out[k] = budget.mend(polys[k], layer.describe(fid), layer.pointer(fid))
            warnings.append(f"{layer.describe(fid)} was an invalid polygon ({reason}) and was repaired")
        if len(bad):
            parts, owner = shapely.get_parts(np.asarray(out, dtype=object), return_index=True)
            keep = ~shapely.is_empty(parts)
            geoms += list(parts[keep])
            fids += [pf[int(k)] for k in owner[keep]]
        else:
            geoms += out
            fids += pf
    arr = np.empty(len(geoms), dtype=object)
    arr[:] = geoms
    return Outlines(arr, np.asarray(fids, dtype=np.intp)), warnings


def vertices(points: list[tuple[NDArray[np.intp], NDArray[np.float64]]], outlines: Outlines) -> Obstacles:
    """Point obstacles: ``points`` (feature indices, coordinates) as they are, and every
    vertex of the outlines (a ring's closing vertex once)."""
    pts = [a for _, a in points]
    fids = [f for f, _ in points]
    if len(outlines.geoms):
        xy, which = shapely.get_coordinates(outlines.geoms, return_index=True)
        pts.append(xy)
        fids.append(outlines.fids[which])
    allp = np.vstack(pts) if pts else np.zeros((0, 2))
    fid_arr = np.concatenate(fids).astype(np.intp) if fids else np.zeros(0, dtype=np.intp)
    return Obstacles(allp, fid_arr)


def grown_vertex_estimate(layer: geojson.Features, outlines: Outlines, clearance: float) -> float:
    """About how many vertices the features grown by ``clearance`` will have, before any is grown."""
    per_disc = 4 * QUAD_SEGS + 1
    n = float(sum(len(f) for f, _ in layer.points) * per_disc)
    if len(outlines.geoms):
        n += float(shapely.get_num_coordinates(outlines.geoms).sum()) * (QUAD_SEGS + 1) + per_disc * len(
            outlines.geoms
        )
    return n


def grow(
    layer: geojson.Features, work: Work, outlines: Outlines, clearance: float, limit: int, at: str
) -> list[tuple[int, Any]]:
    """Every feature, points included, grown by ``clearance`` (working-plane metres).

    Refused with 422 at ``at`` (where the clearance sits in the body) before growing anything
    when the grown shapes would have more than ``limit`` vertices: a disc per point feature
    multiplies them by about 33.
    """
    n = grown_vertex_estimate(layer, outlines, clearance)
    if n > limit:
        raise invalid(
            at,
            f"obstacles grown by the clearance would have about {n:.3g} vertices, above the limit of "
            f"{limit}; send fewer features",
            "Too many obstacle vertices",
        )
    radius = clearance * CHORD
    grown: list[tuple[int, Any]] = []
    for fids, k in layer.points:
        discs = shapely.buffer(shapely.points(work[k]), radius, quad_segs=QUAD_SEGS)
        grown.extend(zip(fids.tolist(), discs.tolist(), strict=True))
    if len(outlines.geoms):
        buffers = shapely.buffer(outlines.geoms, radius, quad_segs=QUAD_SEGS)
        grown.extend(zip(outlines.fids.tolist(), buffers.tolist(), strict=True))
    return grown


def _near(
    a: NDArray[np.float64], b: NDArray[np.float64], index: ston_core.ObstacleIndex
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Each (segment a[k]-b[k], obstacle row) with the obstacle within TOUCH_M of the segment, as
    two arrays in the index's order: the segment's rectangle, grown by TOUCH_M all round, is
    tested as two triangles against the index."""
    d = b - a
    length = np.hypot(*d.T)
    seg = np.nonzero(length > 0)[0]
    if not len(seg) or len(index.points) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    a, b, d = a[seg], b[seg], d[seg] / length[seg, None] * TOUCH_M
    n = np.c_[-d[:, 1], d[:, 0]]
    c0, c1, c2, c3 = a - d + n, a - d - n, b + d - n, b + d + n
    tri, hit = index.query_triangles(np.vstack([c0, c0]), np.vstack([c1, c2]), np.vstack([c2, c3]))
    return seg[np.asarray(tri, dtype=np.intp) % len(seg)], np.asarray(
        index.original_index[hit], dtype=np.intp
    )


def touching(routes: list[NDArray[np.float64]], index: ston_core.ObstacleIndex) -> int | None:
    """The first obstacle (row of the array ``index`` was built from) within TOUCH_M of one of the
    routes, all looked for at once."""
    _, rows = _near(np.vstack([r[:-1] for r in routes]), np.vstack([r[1:] for r in routes]), index)
    return int(rows[0]) if len(rows) else None


def _hits(route: NDArray[np.float64], index: ston_core.ObstacleIndex) -> list[tuple[int, int]]:
    """Every (segment, obstacle row) pair with the obstacle within TOUCH_M of the segment."""
    segs, rows = _near(route[:-1], route[1:], index)
    return sorted(set(zip(segs.tolist(), rows.tolist(), strict=True)))


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / math.hypot(*v)


def _clear_side(
    at: NDArray[np.float64], sides: list[NDArray[np.float64]], step: float, polygons: list[Any]
) -> NDArray[np.float64] | None:
    """The first of ``sides`` that ``step`` along leads out of every one of ``polygons``."""
    for side in sides:
        x, y = at + step * side
        if not any(shapely.contains_xy(p, x, y) for p in polygons):
            return at + step * side
    return None


def unpin(
    routes: list[NDArray[np.float64]], obs: Obstacles, outlines: Outlines, index: ston_core.ObstacleIndex
) -> tuple[list[NDArray[np.float64]], int]:
    """The routes with every obstacle vertex they touch taken to one side, as a taut string
    would hold it, and how many places were moved.

    A path answer runs along walls and bends at corners and point obstacles, so
    sent back as a route it touches them everywhere.  Such a route still has a
    well-defined class, and this makes it explicit, a few micrometres off:

    - A route vertex on an obstacle vertex where the route turns: the obstacle
      lies inside the turn (the string wraps it), so the vertex steps out along
      the turn's outer bisector, far enough that both legs clear the obstacle.
      If that side lies inside the obstacle's own polygon (a reflex corner), it
      steps the other way.
    - A route that runs straight over a polygon's vertex (along a wall, or
      through a corner it grazes): a vertex is put there, on the side outside
      the polygon.
    - Straight over a point obstacle, or between two polygons that meet
      there, no side is right: the place is left as it is, and the caller's
      check refuses it, as before.

    The ends are never moved (a door on a wall is an end).  ``index`` is the solver's, built
    from ``obs.points``."""
    if len(obs.points) == 0:
        return routes, 0
    by_fid: dict[int, list[Any]] | None = None

    def polygons_of(rows: list[int]) -> list[Any]:
        nonlocal by_fid
        if by_fid is None:  # once, and only for a route that touches something
            by_fid = {}
            if len(outlines.geoms):
                poly = np.isin(shapely.get_type_id(outlines.geoms), [3, 6])
                for g, f in zip(outlines.geoms[poly], outlines.fids[poly].tolist(), strict=True):
                    by_fid.setdefault(f, []).append(g)
        return [g for f in set(obs.fids[rows].tolist()) for g in by_fid.get(f, [])]

    out, moved = [], 0
    for route in routes:
        hits = _hits(route, index)
        if not hits:
            out.append(route)
            continue
        r = route.copy()
        at_vertex: dict[int, list[int]] = {}
        on_segment: dict[int, list[int]] = {}
        for s, o in hits:
            p = obs.points[o]
            ends = [k for k in (s, s + 1) if math.hypot(*(route[k] - p)) <= 2 * TOUCH_M]
            if ends:
                at_vertex.setdefault(ends[0], []).append(o)
            else:
                on_segment.setdefault(s, []).append(o)
        for k, rows in sorted(at_vertex.items()):
            if k == 0 or k == len(route) - 1:
                continue  # an end: a door, left to the end rules
            u1, u2 = _unit(route[k - 1] - route[k]), _unit(route[k + 1] - route[k])
            inner = u1 + u2
            polys = polygons_of(rows)
            if math.hypot(*inner) > 1e-9:
                half = math.sqrt(max(0.0, (1 - float(u1 @ u2)) / 2))  # sin of half the angle at the vertex
                step = 2 * TOUCH_M / max(half, 1e-3)
                sides = [-_unit(inner), _unit(inner)] if polys else [-_unit(inner)]
            elif polys:
                step, sides = 2 * TOUCH_M, [np.array([-u2[1], u2[0]]), np.array([u2[1], -u2[0]])]
            else:
                continue  # straight through a point obstacle: no class
            new = _clear_side(route[k], sides, step, polys)
            if new is not None:
                r[k] = new
                moved += 1
        inserts: list[tuple[int, float, NDArray[np.float64]]] = []
        for s, rows in on_segment.items():
            polys = polygons_of(rows)
            if not polys:
                continue  # a point obstacle on the segment: no class
            d = _unit(route[s + 1] - route[s])
            normal = np.array([-d[1], d[0]])
            for o in rows:
                p = obs.points[o]
                t = float((p - route[s]) @ d)
                foot = route[s] + t * d
                new = _clear_side(foot, [normal, -normal], 2 * TOUCH_M, polys)
                if new is not None:
                    inserts.append((s, t, new))
                    moved += 1
        if inserts:
            pieces, last = [], 0
            for s, _, new in sorted(inserts, key=lambda x: (x[0], x[1])):
                pieces += [r[last : s + 1], new[None, :]]
                last = s + 1
            r = np.vstack([*pieces, r[last:]])
        out.append(r)
    return out, moved


@dataclass(frozen=True)
class Violation:
    """A feature a line enters or crosses: which one, how, and where (working plane)."""

    fid: int
    how: str
    at: NDArray[np.float64]


def violation(
    line: NDArray[np.float64], outlines: Outlines, ends: bool, depth: float = TOUCH_M
) -> Violation | None:
    """The first feature the polyline ``line`` enters or crosses, how, and the first point it does.

    Its end points may lie on a feature's boundary (a door on a wall): the
    line is judged without the ``depth``-long pieces at its ends, a part of
    it counts as inside a polygon only deeper than ``depth`` (TOUCH_M), and
    with ``ends`` an end counts as inside only when more than that inside.
    """
    found = violations(line, outlines, ends, depth)
    return found[0] if found else None


def violations(
    line: NDArray[np.float64], outlines: Outlines, ends: bool, depth: float = TOUCH_M
) -> list[Violation]:
    """Every feature :func:`violation` would name, each once, in the order the line meets them."""
    if outlines.tree is None or len(line) < 2:
        return []
    whole = shapely.linestrings(line)
    if whole.length <= 4 * depth:
        return []
    # Only the shapes the line meets at all (a prepared test in GEOS): usually none.
    cand = outlines.tree.query(whole, predicate="intersects")
    if not len(cand):
        return []
    inner = shapely.ops.substring(whole, 2 * depth, whole.length - 2 * depth)
    geoms = outlines.geoms[cand]
    lines = np.isin(shapely.get_type_id(geoms), [1, 2, 5])
    hit_line = lines & shapely.intersects(inner, geoms)
    hit_poly = ~lines & shapely.relate_pattern(inner, geoms, "T********")
    found: list[tuple[float, int, str, NDArray[np.float64]]] = []
    for k in np.nonzero(hit_line | hit_poly)[0].tolist():
        g = geoms[k]
        if hit_line[k]:
            at = shapely.get_coordinates(shapely.intersection(inner, g))[:1]
            found.append((float(whole.project(shapely.points(at[0]))), k, "crosses or touches", at[0]))
            continue
        deep = shapely.buffer(g, -depth)
        if deep.is_empty or not shapely.intersects(inner, deep):
            continue
        at = shapely.get_coordinates(shapely.intersection(inner, deep))[:1]
        found.append((float(whole.project(shapely.points(at[0]))), k, "enters the interior of", at[0]))
    if ends:
        end_pts = shapely.points(line[[0, -1]])
        for k in np.nonzero(~lines)[0].tolist():
            g = geoms[k]
            for p, along, xy in zip(end_pts, (0.0, whole.length), line[[0, -1]], strict=True):
                if g.contains(p) and g.boundary.distance(p) > depth:
                    found.append((along, k, "has an end point inside", xy))
    out: dict[int, Violation] = {}
    for _, k, how, at in sorted(found, key=lambda f: f[0]):
        fid = int(outlines.fids[cand[k]])
        out.setdefault(fid, Violation(fid, how, np.asarray(at, dtype=float)))
    return list(out.values())
