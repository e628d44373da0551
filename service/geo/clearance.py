"""Keeping a clearance: grown features, routes pushed out of them, and gaps too narrow to pass.

A route that passes closer than the clearance to a feature, but on a
definite side of it, is pushed out to the clearance on that side before the
solve; the string then keeps out of the grown features by itself.  Only a
route that threads a gap narrower than twice the clearance cannot be pushed
out in its homotopy class, and that is refused naming both features.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import shapely
import shapely.ops
from numpy.typing import NDArray
from shapely import LineString, Point
from shapely.strtree import STRtree

from ..problems import Place, Problem, problem
from . import geojson
from .obstacles import CHORD, QUAD_SEGS, Work

_ROUNDS = 12  # push rounds; a point still inside after them sits in a gap
_MARGIN = 0.02  # pushed points land this fraction of the clearance outside


def originals(layer: geojson.Features, work: Work, shapes: list[tuple[int, Any]]) -> list[tuple[int, Any]]:
    """Every feature as a shapely geometry in the working plane, points included."""
    out: list[tuple[int, Any]] = []
    for fids, k in layer.points:
        out.extend(zip(fids.tolist(), shapely.points(work[k]).tolist(), strict=True))
    return out + shapes


def by_feature(parts: list[tuple[int, Any]]) -> dict[int, Any]:
    """Each feature's geometry by its index, its parts joined (a repaired polygon can come in
    parts; a MultiPoint feature comes as a part a point), each feature's in one union."""
    groups: dict[int, list[Any]] = {}
    for fid, g in parts:
        groups.setdefault(fid, []).append(g)
    return {fid: gs[0] if len(gs) == 1 else shapely.union_all(gs) for fid, gs in groups.items()}


def open_ends(
    grown: list[tuple[int, Any]],
    route: NDArray[np.float64],
    clearance: float,
    describe: Callable[[int], str],
    plain: dict[int, Any],
    names: tuple[str, str] = ("the route's start", "the route's end"),
) -> tuple[list[tuple[int, Any]], list[str], dict[int, NDArray[np.float64]]]:
    """Grown features with a disc cut out around each route end inside them; the warnings that
    say so; and for each such end (0: the start, -1: the end), its way out: the nearest point
    outside the features it lies in, a margin beyond.

    An end point cannot move, so where it lies within the clearance of a
    feature (a door in a wall) the clearance gives way within that distance
    of it, and the path leaves through the gap: the straight way out, which
    lies in the disc, is where a string starts from (:func:`leave_by`).  The
    clearance gives way, not the feature: a polygon's own ground (``plain``,
    each feature's geometry by its index) is kept whole, so the path leaves
    along its wall and never through it.  ``names``: what the request calls the two ends.
    """
    warnings = []
    out = []
    radius = clearance * CHORD * (1 + 2 * _MARGIN)
    inside: dict[int, list[Any]] = {0: [], -1: []}
    called = {0: names[0], -1: names[1]}
    discs = {k: Point(route[k]).buffer(radius, quad_segs=QUAD_SEGS) for k in called}
    for fid, g in grown:
        cut = False
        for k, disc in discs.items():
            if g.contains(Point(route[k])):
                inside[k].append(g)
                g, cut = g.difference(disc), True
                warnings.append(
                    f"{called[k]} lies within the clearance of {describe(fid)}; "
                    f"the clearance gives way within {clearance:.3g} m of it"
                )
        own = plain.get(fid)
        if cut and own is not None and own.geom_type in ("Polygon", "MultiPolygon"):
            g = g.union(own)
        out.append((fid, g))
    exits = {}
    for k, around in inside.items():
        if around:
            end = Point(route[k])
            edge = shapely.union_all(around).boundary
            near = np.asarray(edge.interpolate(edge.project(end)).coords[0])
            away = near - route[k]
            exits[k] = near + away / max(float(np.hypot(*away)), 1e-300) * clearance * _MARGIN
    return out, warnings, exits


def leave_by(route: NDArray[np.float64], exits: dict[int, NDArray[np.float64]]) -> NDArray[np.float64]:
    """``route`` with each end's way out (:func:`open_ends`) next to it."""
    head = [route[:1], exits[0][None]] if 0 in exits else [route[:1]]
    tail = [exits[-1][None], route[-1:]] if -1 in exits else [route[-1:]]
    return np.vstack([*head, route[1:-1], *tail])


def push_out(
    route: NDArray[np.float64],
    grown: list[tuple[int, Any]],
    plain: list[tuple[int, Any]],
    clearance: float,
    explain: Callable[[int, int, NDArray[np.float64]], Problem],
) -> tuple[NDArray[np.float64], int]:
    """The route moved out of every grown feature, on the side it passes, and how many points moved.

    ``clearance`` is in working-plane metres; ``explain(fid_a, fid_b, point)``
    makes the refusal for a route that cannot be pushed out between them:
    one that passes between two features closer than twice the clearance,
    or whose push would carry it across a feature (the same thing seen from
    the other side).

    Points are pushed out of the grown features widened by a small margin,
    and segments that still cut into them are split and pushed again, so
    the route that comes out stays that margin clear of the grown features
    the solver sees.
    """
    near = STRtree([g for _, g in grown]).query(
        LineString(route).buffer(3 * clearance), predicate="intersects"
    )
    if not len(near):
        return route, 0
    outer = [
        (grown[int(k)][0], grown[int(k)][1].buffer(clearance * _MARGIN, quad_segs=QUAD_SEGS)) for k in near
    ]
    tree = STRtree([g for _, g in outer])
    plain_tree = STRtree([g for _, g in plain])
    pts = route.copy()
    moved_total = 0
    for _ in range(8):
        pts = _split_entering(pts, tree, clearance / 4.0)
        before = pts.copy()
        last = np.full(len(pts), -1, dtype=np.intp)
        # A point rounding puts a hair inside a boundary is on it, and stays.
        settled = np.zeros(len(pts), dtype=bool)
        hair = 1e-9 * clearance
        for _round in range(_ROUNDS):
            inside = _inside(pts, tree) & ~settled
            if not inside.any():
                break
            for i in np.nonzero(inside)[0].tolist():
                k = int(tree.query(Point(pts[i]), predicate="within")[0])
                q = np.asarray(shapely.ops.nearest_points(outer[k][1].boundary, Point(pts[i]))[0].coords[0])
                d = q - pts[i]
                n = float(np.hypot(*d))
                if n <= hair:
                    settled[i] = True
                    continue
                pts[i] = q + d / n * hair
                last[i] = k
                settled[:] = False
        else:
            j = int(np.nonzero(_inside(pts, tree) & ~settled)[0][0])
            k = int(tree.query(Point(pts[j]), predicate="within")[0])
            raise explain(outer[k][0], outer[int(last[j])][0] if last[j] >= 0 else outer[k][0], pts[j])
        changed = np.any(before != pts, axis=1)
        moved_total += int(changed.sum())
        crossed = _crossing(before, pts, changed, plain_tree)
        if crossed is not None:
            j, k = crossed
            raise explain(plain[k][0], outer[int(last[j])][0], before[j])
        if not changed.any():
            break
    return pts, moved_total


def _split_entering(pts: NDArray[np.float64], tree: STRtree, step: float) -> NDArray[np.float64]:
    """Split every segment that enters a shape's interior into pieces no longer than ``step``."""
    segs = shapely.linestrings(np.stack([pts[:-1], pts[1:]], axis=1))
    s, g = tree.query(segs, predicate="intersects")
    enter = shapely.relate_pattern(segs[s], tree.geometries[g], "T********")
    split = np.zeros(len(segs), dtype=bool)
    split[s[enter]] = True
    if not split.any():
        return pts
    out = [pts[:1]]
    for i in range(len(segs)):
        a, b = pts[i], pts[i + 1]
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / step))) if split[i] else 1
        t = np.arange(1, n + 1)[:, None] / n
        chunk = a + t * (b - a)
        chunk[-1] = b
        out.append(chunk)
    return np.vstack(out)


def _inside(pts: NDArray[np.float64], tree: STRtree) -> NDArray[np.bool_]:
    """Which points lie inside a shape; the route's end points never move, so never count."""
    hit = tree.query(shapely.points(pts), predicate="within")[0]
    inside = np.zeros(len(pts), dtype=bool)
    inside[hit] = True
    inside[[0, -1]] = False
    return inside


def _crossing(
    before: NDArray[np.float64], after: NDArray[np.float64], changed: NDArray[np.bool_], plain: STRtree
) -> tuple[int, int] | None:
    """A moved point whose move, with a neighbour's, sweeps over part of a feature."""
    quads = []
    rows: list[int] = []
    for i in np.nonzero(changed)[0].tolist():
        for j in (i - 1, i + 1):
            if 0 <= j < len(before):
                quads.append(
                    shapely.convex_hull(shapely.multipoints([before[i], after[i], after[j], before[j]]))
                )
                rows.append(i)
    if not quads:
        return None
    q, g = plain.query(np.array(quads), predicate="intersects")
    # Touching is not sweeping over: a door's wall meets the strip at the fixed end.
    over = shapely.relate_pattern(np.array(quads)[q], plain.geometries[g], "T********")
    if not over.any():
        return None
    return rows[int(q[over][0])], int(g[over][0])


def gap_problem(
    fid_a: int,
    fid_b: int,
    width_m: float,
    clearance_m: float,
    describe: Callable[[int], str],
    where: Place,
    at: str,
) -> Problem:
    """422 for a route that threads a gap too narrow for the clearance, said at ``at`` (where the
    clearance sits in the body)."""
    if fid_a == fid_b:
        what = f"passes closer than the clearance to {describe(fid_a)} on both sides"
    else:
        what = (
            f"passes between {describe(fid_a)} and {describe(fid_b)}, which are {width_m:.3g} m apart: "
            f"narrower than twice clearance_m ({2 * clearance_m:.3g} m)"
        )
    message = f"near {where} the route {what}; no path homotopic to it keeps the clearance"
    errors = [{"pointer": at, "message": message} | where.entry()]
    return problem("Clearance cannot be kept", f"{at}: {message}", errors=errors)
