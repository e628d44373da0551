"""GeoJSON out: answers in the request's CRS, cut at the antimeridian (RFC 7946 3.1.9)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
import shapely.affinity
from numpy.typing import NDArray
from shapely import Polygon

from .problems import Problem
from .projection import Working


def back(
    w: Working, path_w: NDArray[np.float64], route_w: NDArray[np.float64], route_xy: NDArray[np.float64]
) -> NDArray[np.float64]:
    """A path from the working plane in the request CRS.

    Vertices the solve left where they were (the ends always, and every
    vertex of a run stopped before its first sweep) come back bit for bit as
    the request sent them, not through a round trip of the projection.
    """
    out = w.inverse(path_w)
    sent = {row.tobytes(): i for i, row in enumerate(np.ascontiguousarray(route_w))}
    for j, row in enumerate(np.ascontiguousarray(path_w)):
        i = sent.get(row.tobytes())
        if i is not None:
            out[j] = route_xy[i]
    out[0], out[-1] = route_xy[0], route_xy[-1]
    if not np.all(np.isfinite(out)):
        raise Problem(422, "Projection failed", "the result cannot be projected back to the request CRS")
    return out


def line_geometry(w: Working, xy: NDArray[np.float64]) -> dict[str, Any]:
    """A LineString, or a MultiLineString cut at the antimeridian (RFC 7946 3.1.9)."""
    if not w.geographic:
        return {"type": "LineString", "coordinates": xy.tolist()}
    jumps = np.nonzero(np.abs(np.diff(xy[:, 0])) > 180)[0]
    if len(jumps) == 0:
        return {"type": "LineString", "coordinates": xy.tolist()}
    parts, cur = [], [xy[0].tolist()]
    cuts = set(jumps.tolist())
    for i in range(len(xy) - 1):
        p, q = xy[i], xy[i + 1]
        if i in cuts:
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


def _ccw_rings(geom: Any) -> list[list[list[float]]]:
    """The polygons of ``geom`` as GeoJSON Polygon coordinates, exteriors counter-clockwise."""
    polys = [g for g in getattr(geom, "geoms", [geom]) if g.geom_type == "Polygon" and not g.is_empty]
    return [[shapely.get_coordinates(shapely.orient_polygons(p).exterior).tolist()] for p in polys]


def polygon_geometry(w: Working, ring: NDArray[np.float64]) -> dict[str, Any]:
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
