"""Likely mistakes in a request that is valid all the same: said as warnings, in the request's terms.

Each function looks for one mistake users make with coordinates and gives
the warnings to add (an empty list when nothing looks wrong):

- :func:`scale`: numbers whose size does not fit the CRS, such as degrees
  sent with a CRS in metres, or a route well outside its CRS's area of use
  (far outside it a request is refused, by ``projection.check_area_of_use``);
- :func:`far`: obstacles nowhere near the route, with a hint when the
  route's axes swapped would put it among them (latitude first);
- :func:`swapped_bbox`: a box that misses a layer while its swap meets it;
- :data:`ELEVATION_DROPPED`: a route whose positions carry elevations, which the answer cannot;
  :func:`elevation_dropped`: a plan's from or to that carries one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
import shapely.ops
from numpy.typing import NDArray
from pyproj import CRS, Geod

from .projection import crs_name, to_lonlat

_GEOD = Geod(ellps="WGS84")
OUTSIDE_SHARE = 0.25  # how far outside its CRS's area of use (a share of its size) a route may lie
FAR_M = 50_000.0  # obstacles this far from the route, and ten times its length, are "nowhere near"

Box = tuple[float, float, float, float]  # min lon, min lat, max lon, max lat


ELEVATION_DROPPED = (
    "the route's positions carry a third number (an elevation), which the answer does not: it is a "
    "path on the ground, and its bends are new points with no elevation of their own"
)


def elevation_dropped(ends: list[str]) -> str:
    """The warning of a plan whose ``ends`` (``["from"]``, ``["to"]`` or both) carry an elevation."""
    said = f"{ends[0]} carries" if len(ends) == 1 else f"{' and '.join(ends)} carry"
    return (
        f"{said} a third number (an elevation), which the answer does not: its paths are on the "
        "ground, and their bends are new points with no elevation of their own"
    )


ROUTE = "route"
ENDS = "from and to"  # a plan's two points: what its warnings speak of


def scale(crs: CRS, xy: NDArray[np.float64], ll: NDArray[np.float64], subject: str = ROUTE) -> list[str]:
    """The route's coordinates ``xy`` (as sent, in ``crs``) and ``ll`` (in lon/lat) against the CRS;
    ``subject`` is what the request calls them (a plan's ``from and to``)."""
    name = crs_name(crs)
    if crs.is_projected and np.all(np.abs(xy[:, 0]) <= 180) and np.all(np.abs(xy[:, 1]) <= 90):
        unit = crs.axis_info[0].unit_name if crs.axis_info else "metre"
        said = (
            f"every route coordinate is within ±180 and ±90: they look like longitude and latitude in "
            f"degrees, but {name} is in {unit}s, so the route is {_extent(xy)} {unit}s across"
            if subject == ROUTE
            else f"every coordinate of {subject} is within ±180 and ±90: they look like longitude and "
            f"latitude in degrees, but {name} is in {unit}s, so {subject} are {_extent(xy)} {unit}s apart"
        )
        return [f'{said} near {name}\'s origin; if they are degrees, send "crs": "EPSG:4326"']
    area = crs.area_of_use if crs.is_projected else None
    if area is None:
        return []
    west, south, east, north = area.bounds
    lon, lat = ll[:, 0], ll[:, 1]
    if west > east:  # an area of use across the antimeridian: measured with east past 180
        east += 360.0
        lon = np.where(lon < west, lon + 360.0, lon)
    # How far outside, as a share of the area's own width or height in degrees: a UTM zone is
    # often used a little past its edges; far past them the request is refused.
    out = max(
        float(np.max(np.maximum(west - lon, lon - east))) / max(east - west, 1e-9),
        float(np.max(np.maximum(south - lat, lat - north))) / max(north - south, 1e-9),
    )
    if out <= OUTSIDE_SHARE:
        return []
    lies = "the route lies" if subject == ROUTE else f"{subject} lie"
    return [
        f"{lies} outside the area of use of {name} (lon {area.west:g}..{area.east:g}, lat "
        f"{south:g}..{north:g}: {area.name.split('.')[0]}), by {out:.0%} of its size; is that the "
        "CRS its coordinates are in?"
    ]


def _extent(xy: NDArray[np.float64]) -> str:
    return f"{float(np.hypot(*np.ptp(xy, axis=0))):.3g}"


def far(
    crs: CRS,
    xy: NDArray[np.float64],
    ll: NDArray[np.float64],
    missed: list[tuple[str, Box]],
    subject: str = ROUTE,
) -> list[str]:
    """``missed`` names each obstacle source (``/obstacles``, ``layer 'city'``) that has features,
    none near the route, with the lon/lat box of all of them; warned about when the route lies
    outside that box, with a hint when the route's axes swapped would put it inside."""
    if not missed:  # every request comes here; nearly all have obstacles near their route
        return []
    route = shapely.MultiPoint(ll).envelope
    swapped = _swapped(crs, xy)
    length_m = float(_GEOD.line_length(ll[:, 0], ll[:, 1]))
    warnings = []
    near_m = max(FAR_M, 10 * length_m)

    def gap(shape: Any, extent: Any) -> float:
        if shape.intersects(extent):
            return 0.0
        a, b = shapely.ops.nearest_points(shape, extent)
        return float(_GEOD.inv(a.x, a.y, b.x, b.y)[2])

    for name, box in missed:
        extent = shapely.box(*box)
        gap_m = gap(route, extent)
        if gap_m < near_m:
            continue  # among them, only in a gap, or near enough: nothing amiss
        km = gap_m / 1000
        them = "the route" if subject == ROUTE else subject
        message = (
            f"none of the obstacles of {name} is near {them}: they lie in lon {box[0]:.6g}..{box[2]:.6g}, "
            f"lat {box[1]:.6g}..{box[3]:.6g}, {km:,.0f} km from {'it' if subject == ROUTE else 'them'}"
        )
        # Swapped, it would be near them, as a route is near what it is planned among.
        if swapped is not None and gap(shapely.MultiPoint(swapped).envelope, extent) < near_m:
            message += (
                "; with each route coordinate's two numbers swapped the route would lie among them: "
                if subject == ROUTE
                else f"; with the two numbers of each of {subject} swapped they would lie among them: "
            ) + f"are they in the order {_order(crs)}?"
        warnings.append(message)
    return warnings


def _order(crs: CRS) -> str:
    """The order the CRS's axes are sent in, as a user would say it."""
    if crs.is_geographic:
        return "longitude, latitude (GeoJSON's, whatever the CRS's own axis order)"
    return "easting, northing (x, y)"


def _swapped(crs: CRS, xy: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The route with its two numbers swapped, in lon/lat, when that is a place at all."""
    yx = xy[:, ::-1].copy()
    if crs.is_geographic and not (np.all(np.abs(yx[:, 0]) <= 180) and np.all(np.abs(yx[:, 1]) <= 90)):
        return None
    try:
        ll = to_lonlat(crs, yx, lambda _i: "/route")
    except Exception:
        return None
    return ll if np.isfinite(ll).all() else None


def swapped_bbox(box: Box, extent: Box, layer: str, order: str) -> list[str]:
    """A query ``box`` that misses layer ``layer`` (lon/lat ``extent``) while the box with its
    axes swapped meets it; ``order`` is how the query's bbox is ordered, e.g. ``minlon,minlat,...``."""
    x0, y0, x1, y1 = box
    there = shapely.box(*extent)
    if shapely.box(x0, y0, x1, y1).intersects(there):
        return []
    if not (-90 <= x0 <= x1 <= 90):
        return []
    if not shapely.box(y0, x0, y1, x1).intersects(there):
        return []
    return [
        f"bbox meets none of layer {layer!r}, which lies in lon {extent[0]:.6g}..{extent[2]:.6g}, lat "
        f"{extent[1]:.6g}..{extent[3]:.6g}; with its axes swapped it would: bbox is {order}"
    ]
