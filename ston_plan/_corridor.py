"""The corridor a plan searches when it has no mesh: an ellipse round the two points, and the
free space in it.

:func:`corridor` is an ellipse round the two points, and :func:`exit_bound`
what proves it big enough: no path that leaves it can be shorter.
:func:`free_space` is the corridor (or any box) less the obstacles' shapes.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from ._funnel import _via_segment

ELLIPSE_SIDES = 64  # of the polygon a corridor is drawn as, its corners on the ellipse


def corridor(s: NDArray[np.float64], g: NDArray[np.float64], reach: float) -> Any:
    """The ellipse of the points whose ways from ``s`` and to ``g`` add up to ``reach``, drawn as
    a polygon with its corners on it: no path of length ``reach`` or less leaves the ellipse, so
    it holds every path worth searching with far less ground than a box round the two points."""
    c = (s + g) / 2
    half = float(np.hypot(*(g - s))) / 2
    major = max(reach / 2, half * (1 + 1e-9))
    minor = math.sqrt(major * major - half * half)
    u = (g - s) / (2 * half) if half > 0 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    t = np.linspace(0.0, 2 * math.pi, ELLIPSE_SIDES, endpoint=False)
    ring = c + np.outer(major * np.cos(t), u) + np.outer(minor * np.sin(t), v)
    return shapely.Polygon(ring)


def exit_bound(s: NDArray[np.float64], g: NDArray[np.float64], cor: Any) -> float:
    """A lower bound on any path from ``s`` to ``g`` that leaves the convex corridor ``cor``: it
    reaches one of its sides, so it is no shorter than the shortest way via that side."""
    ring = shapely.get_coordinates(cor.exterior)
    sp, gp = (float(s[0]), float(s[1])), (float(g[0]), float(g[1]))
    return min(
        _via_segment(sp, (float(p[0]), float(p[1])), (float(q[0]), float(q[1])), gp)
        for p, q in itertools.pairwise(ring)
    )


POINT_WALL = 1e-6  # points and lines are walls as squares and strips this wide (in the plane's units)


def wall(geom: Any, size: float = POINT_WALL) -> Any:
    """An obstacle as a wall of the free space: polygons as they are, points and lines as
    squares and strips ``size`` wide (the tightening sees the points themselves)."""
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return geom
    return shapely.buffer(geom, size, cap_style="square", join_style="mitre", quad_segs=1)


def free_space(box: Any, obstacles: list[Any]) -> Any:
    """The corridor less every obstacle shape (polygons; points and lines given as tiny
    polygons) that meets it.

    A valid polygon without holes, strictly inside the corridor and meeting no other
    obstacle, is a hole of the free space as it is.  Only the others (walls shared,
    courtyards, the corridor's edge crossed) go through a union and a difference, and that
    with the corridor alone: each plain hole then goes into the piece of what is left that
    holds it (a courtyard's inside is a piece of its own).  The same ground as the difference
    taken with every hole in place, in two thirds of the time at 1e4 footprints."""
    if not obstacles:
        return box
    shapes = np.asarray(obstacles, dtype=object)
    shapely.prepare(box)  # tested against every obstacle twice
    near = shapes[shapely.intersects(box, shapes)]
    if not len(near):
        return box
    i, j = shapely.STRtree(near).query(near, predicate="intersects")
    meets = np.zeros(len(near), dtype=bool)
    meets[i[i != j]] = True
    plain = (
        ~meets
        & (shapely.get_type_id(near) == shapely.GeometryType.POLYGON)
        & (shapely.get_num_interior_rings(near) == 0)
        & shapely.contains_properly(box, near)
        & shapely.is_valid(near)
    )
    holes, rest = shapely.get_exterior_ring(near[plain]), near[~plain]
    if not len(rest):
        return shapely.polygons(box.exterior, holes=holes)
    left = shapely.get_parts(shapely.difference(box, shapely.union_all(rest)))
    left = left[shapely.get_type_id(left) == shapely.GeometryType.POLYGON]
    if not len(left):
        return shapely.Polygon()
    if len(left) == 1:
        return _with_holes(left[0], holes)
    # A plain hole meets no other obstacle and not the corridor's edge: it lies inside one piece,
    # and so does each of its vertices.
    corner = shapely.points(shapely.get_coordinates(shapely.get_point(holes, 0)))
    hole, piece = shapely.STRtree(left).query(corner, predicate="within")
    return shapely.MultiPolygon([_with_holes(part, holes[hole[piece == k]]) for k, part in enumerate(left)])


def _with_holes(part: Any, holes: NDArray[Any]) -> Any:
    """A polygon with more holes, each inside it and apart from its own."""
    if not len(holes):
        return part
    return shapely.polygons(part.exterior, holes=[*part.interiors, *holes])


# GEOS's constrained triangulation of a polygon takes time growing as the square of its holes
# (round a route of 1.2 km in the 1e5 city, 4 700 holes: 0.9 s; of 2.4 km, 18 000: 12 s).  A free
# space with more holes is triangulated in strips of about this many, whose triangles are one
# triangulation of it (0.4 s and 2.5 s).  Smaller strips triangulate faster still, but their cuts
