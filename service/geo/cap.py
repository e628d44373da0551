"""Obstacles cut to the cap of the globe a route's path can reach.

The shortest path homotopic to a route lies in the route's geodesic convex
hull, and that lies in every spherical cap holding the route (a cap of
radius under 90 degrees is geodesically convex).  So the solver needs the
obstacles only within the cap centred on the route's centre that holds the
route, grown by a margin: a degree, plus the clearance.

A feature reaching out of that cap is cut to it.  Without the cut, a
continent sent whole with an ocean route (Natural Earth's Russia with a
route through Suez, say) would reach past 90 degrees from the route, where
no gnomonic plane goes, and its far side would move the plane or refuse the
request.  The cut is taken in the azimuthal equidistant plane centred on
the cap's centre, where the cap is a disk (its radius is a geodesic
distance); the disk's polygon is drawn around the cap, never inside it.
The cut's new edges lie outside the route's reach, so the path never meets
them; every vertex inside the cap is kept bit for bit.

Cut features hold WGS 84 lon/lat (their sources say ``lonlat``), and a
message names them by feature, never by a row that is no longer theirs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pyproj import Geod, Transformer

from ..units import EARTH_LEAST_RADIUS_M
from . import geojson
from .projection import angles, wrapped

MARGIN_DEG = 1.0  # the cap's radius beyond the route's farthest point from its centre
DISK_SIDES = 256  # of the disk's polygon, drawn around the cap


def radius(route_reach_deg: float, grow_m: float) -> float:
    """The cap's radius in degrees: the route's reach, a degree, and the clearance."""
    return route_reach_deg + MARGIN_DEG + math.degrees(grow_m / EARTH_LEAST_RADIUS_M)


def cut(
    layer: geojson.Features,
    ll: list[NDArray[np.float64]],
    out_of: set[int],
    lat0: float,
    lon0: float,
    radius_deg: float,
) -> geojson.Features:
    """``layer`` with every feature cut to the cap of ``radius_deg`` around (lat0, lon0).

    ``ll[k]`` holds the rows of the layer's source ``k`` in lon/lat, and
    ``out_of`` the sources with a row outside the cap.  A feature wholly
    inside stays as it is (the same sources); one wholly outside is dropped."""
    out = layer.like()
    if layer.names is None:
        out.names = lambda fid: (layer.pointer(fid), layer.describe(fid))
    src = layer.sources
    aeqd = _aeqd(lat0, lon0)
    disk = _disk(radius_deg)
    box = _box(lat0, lon0, radius_deg)

    for fids, k in layer.points:
        if k not in out_of:
            out.add_points(fids, src[k])
            continue
        keep = angles(ll[k], lat0, lon0) <= radius_deg
        if keep.any():
            s = src[k]
            sub = np.ascontiguousarray(ll[k][keep])
            out.add_points(
                fids[keep],
                geojson.Source(sub, s.ptr, s.single, None if s.fids is None else s.fids[keep], lonlat=True),
            )
    for fid, k in layer.lines:
        if k not in out_of:
            out.add_line(fid, src[k])
            continue
        if _wholly_outside(ll[k], lat0, lon0, radius_deg):
            continue
        line = _dense(ll[k])
        whole = shapely.linestrings(line)
        for near in [whole] if _wraps(line) else _parts(shapely.intersection(whole, box), (1,)):
            near_ll = shapely.get_coordinates(near)
            flat = _fwd(aeqd, near_ll)
            for part in _parts(shapely.intersection(shapely.linestrings(flat), disk), (1,)):
                xy = _back(aeqd, shapely.get_coordinates(part), near_ll, flat)
                out.add_line(fid, geojson.Source(xy, src[k].ptr, True, lonlat=True))
    for fid, rings in layer.polygons:
        if not any(r in out_of for r in rings):
            out.add_polygon(fid, [src[r] for r in rings])
            continue
        ptr = src[rings[0]].ptr
        every = np.vstack([ll[r] for r in rings])
        if _wholly_outside(every, lat0, lon0, radius_deg):
            # Dropped, unless it holds the whole cap: then the cap is all obstacle.
            if shapely.contains_xy(shapely.Polygon(ll[rings[0]]), lon0, lat0):
                ring = _back(aeqd, shapely.get_coordinates(disk.exterior), every, _fwd(aeqd, every))
                out.add_polygon(fid, [geojson.Source(ring, ptr, True, lonlat=True)])
            continue
        dense = [_dense(ll[r]) for r in rings]
        shape = shapely.Polygon(dense[0], dense[1:])
        if any(_wraps(r) for r in dense):  # its edges cross the antimeridian: cut in the plane alone
            nears = [shape]
        else:
            nears = _parts(shapely.intersection(shapely.make_valid(shape), box), (3,))
        for near in nears:
            near_ll = [np.asarray(g.coords) for g in (near.exterior, *near.interiors)]
            planar = [_fwd(aeqd, r) for r in near_ll]
            orig, orig_xy = np.vstack(near_ll), np.vstack(planar)
            poly = shapely.make_valid(shapely.Polygon(planar[0], planar[1:]))
            for part in _parts(shapely.intersection(poly, disk), (3,)):
                new = [
                    _back(aeqd, np.asarray(g.coords), orig, orig_xy) for g in (part.exterior, *part.interiors)
                ]
                out.add_polygon(fid, [geojson.Source(r, ptr, True, lonlat=True) for r in new])
    return out


def _wholly_outside(ll: NDArray[np.float64], lat0: float, lon0: float, radius_deg: float) -> bool:
    """Every vertex beyond the cap.  Such a feature is not cut in the plane: near the cap's
    antipode the azimuthal plane wraps it round, and its straight edges there would cross the
    disk."""
    return bool((angles(ll, lat0, lon0) > radius_deg).all())


STEP_DEG = 1.0  # a cut feature's edges are drawn in the plane in geodesic steps of at most this
_GEOD = Geod(ellps="WGS84")


def _dense(ll: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rows of ``ll`` with points along each geodesic edge longer than :data:`STEP_DEG` at most
    so far apart.  The azimuthal plane bends geodesics far from its centre: a straight edge there
    between two vertices 30 degrees apart (a band of latitude all round the world) cuts across
    the disk, and the cap would hold ground the feature does not."""
    a, b = ll[:-1], ll[1:]
    if not len(a):
        return ll
    (x0, y0), (x1, y1) = np.radians(a).T, np.radians(b).T
    c = np.sin(y0) * np.sin(y1) + np.cos(y0) * np.cos(y1) * np.cos(x1 - x0)
    deg = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))  # each edge's spherical angle
    if float(deg.max(initial=0.0)) <= STEP_DEG:
        return ll
    out = [ll[:1]]
    for k in range(len(a)):
        n = math.ceil(float(deg[k]) / STEP_DEG) - 1
        if n > 0:
            mid = _GEOD.npts(float(a[k, 0]), float(a[k, 1]), float(b[k, 0]), float(b[k, 1]), n)
            out.append(np.asarray(mid, dtype=float).reshape(-1, 2))
        out.append(ll[k + 1 : k + 2])
    return np.vstack(out)


def _box(lat0: float, lon0: float, radius_deg: float) -> Any:
    """The lon/lat box (two, across the antimeridian) round the cap, a degree wider, less a box
    round the cap's antipode: a feature is cut to it in lon/lat before it goes to the azimuthal
    plane, where the antipode has no one place, and an edge near it (a band's ring up the
    antimeridian) would cross the disk."""
    r = radius_deg + 1.0
    lat_lo, lat_hi = max(lat0 - r, -90.0), min(lat0 + r, 90.0)
    if lat_lo <= -90.0 or lat_hi >= 90.0 or r >= 90.0 - abs(lat0):  # a pole in the cap: every longitude
        around = _boxes(-180.0, 180.0, lat_lo, lat_hi)
    else:
        half = math.degrees(math.asin(min(1.0, math.sin(math.radians(r)) / math.cos(math.radians(lat0)))))
        around = _boxes(lon0 - half, lon0 + half, lat_lo, lat_hi)
    # Within 180 - r degrees of the antipode is beyond the cap; a box of half that over the square
    # root of two, in degrees of latitude and longitude, lies within it.
    d = (180.0 - r) / math.sqrt(2.0)
    if d <= 0.0:
        return around
    alon = lon0 + 180.0 if lon0 <= 0.0 else lon0 - 180.0
    far = _boxes(alon - d, alon + d, max(-lat0 - d, -90.0), min(-lat0 + d, 90.0))
    return shapely.difference(around, far)


def _wraps(ll: NDArray[np.float64]) -> bool:
    """Whether an edge of ``ll`` crosses the antimeridian (its ends more than 180 degrees of
    longitude apart: the short way round is across ±180), which a lon/lat box cannot cut."""
    return bool(len(ll) > 1 and (np.abs(np.diff(ll[:, 0])) > 180.0).any())


def _boxes(lon_lo: float, lon_hi: float, lat_lo: float, lat_hi: float) -> Any:
    """The lon/lat box from ``lon_lo`` to ``lon_hi`` (either past ±180: its part beyond, wrapped)."""
    return wrapped(shapely.box(lon_lo, lat_lo, lon_hi, lat_hi))


def _aeqd(lat0: float, lon0: float) -> Transformer:
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        f"+step +proj=aeqd +lat_0={lat0:.12f} +lon_0={lon0:.12f} +ellps=WGS84"
    )


def _fwd(t: Transformer, ll: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y = t.transform(ll[:, 0], ll[:, 1])
    return np.column_stack([x, y])


def _disk(radius_deg: float) -> shapely.Polygon:
    """A polygon holding the disk of geodesic radius ``radius_deg`` (taken at the largest
    radius of curvature, so it holds the cap), its edges outside the circle."""
    r = math.radians(radius_deg) * 6_399_593.6  # WGS 84's largest radius of curvature
    r /= math.cos(math.pi / DISK_SIDES)
    t = np.linspace(0.0, 2 * math.pi, DISK_SIDES, endpoint=False)
    return shapely.Polygon(np.column_stack([r * np.cos(t), r * np.sin(t)]))


def _parts(g: shapely.Geometry, kinds: tuple[int, ...]) -> list[shapely.Geometry]:
    parts = shapely.get_parts(g)
    if len(parts) and shapely.get_type_id(parts[0]) == 7:  # a collection: flatten it once more
        parts = shapely.get_parts(parts)
    return [p for p in parts if shapely.get_type_id(p) in kinds and not p.is_empty]


def _back(
    t: Transformer, xy: NDArray[np.float64], orig_ll: NDArray[np.float64], orig_xy: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Plane rows back to lon/lat; a row that is an original vertex gets its lon/lat as sent."""
    x, y = t.transform(xy[:, 0], xy[:, 1], direction="INVERSE")
    out = np.column_stack([x, y])
    known = {(float(a), float(b)): k for k, (a, b) in enumerate(orig_xy)}
    for i, (a, b) in enumerate(xy):
        k = known.get((float(a), float(b)))
        if k is not None:
            out[i] = orig_ll[k]
    return out
