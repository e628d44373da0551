"""A request's ``obstacles``: inline GeoJSON, ``{"layer": name}``, or a list mixing both.

From a stored layer only the features that can matter are fetched: the
shortest path homotopic to a route lies in the route's convex hull, so
those meeting the hull, grown by the clearance and a margin, are all the
solver needs.  The hull is taken in lon/lat, where a straight edge bows
away from the working plane's straight edge by about L^2 tan(lat) / 8R
over a length L; the margin covers twice that, plus a metre.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pyproj import CRS

from ..errors import Deadline
from ..geo import geojson
from ..geo.mistakes import Box
from ..geo.projection import wrapped
from ..layers import Layers, check_name
from ..layers.cache import Fetched
from ..layers.parts import layer_of_parts
from ..problems import Problem, invalid, problem, quote
from ..units import EARTH_MEAN_RADIUS_M, M_PER_DEG_LAT, M_PER_DEG_LON
from .local import Local

MAX_ITEMS = 16  # members of an obstacles list


def is_reference(item: Any) -> bool:
    return isinstance(item, dict) and "layer" in item and "type" not in item


def items(value: Any, ptr: str) -> tuple[list[Any], list[str]]:
    """The items of an ``obstacles`` member at ``ptr`` (one, or a list of them) and the pointer of
    each."""
    if isinstance(value, list):
        return value, [f"{ptr}/{k}" for k in range(len(value))]
    return [value], [ptr]


def obstacles(
    value: Any,
    ptr: str,
    *,
    crs: CRS,
    route_ll: NDArray[np.float64],
    grow_m: float,
    layers: Layers | None,
    shared: dict[str, Local] | None = None,
    max_vertices: int | None = None,
    expired: Callable[[], bool] | None = None,
    near: Any = None,
    versions: dict[str, str] | None = None,
) -> tuple[geojson.Features, list[dict[str, Any]], list[tuple[str, Box]]]:
    """The obstacle layer of a request, in its CRS; what was fetched from each stored layer; and
    each source with features but none near the route, named, with the lon/lat box of them all.

    From inline GeoJSON as from a stored layer, only the features that meet
    the route's grown hull are taken (every coordinate is checked all the
    same).  ``shared`` holds inline items already parsed (for a batch, or
    by a plan's corridor before), by pointer, and takes those parsed here.
    A stored layer's features near the route are counted from its index
    before any is read, and refused above ``max_vertices``; the fetch
    stops when ``expired()`` (the deadline, or the client gone) says so.  A
    layer named twice in one request is fetched once.  The inline features'
    sources carry their lon/lat, taken there while they were parsed.  ``near``: the lon/lat area to take the features of instead of the route's
    grown hull (a plan's sleeves round the paths it found on a mesh).  ``versions``: the version
    each named layer is read at, where its reference pins none (a plan's mesh's)."""
    check_items(value, ptr)
    members, ptrs = items(value, ptr)
    parts: list[geojson.Features] = []
    fetched: list[dict[str, Any]] = []
    missed: list[tuple[str, Box]] = []
    seen: set[tuple[Any, Any]] = set()
    near_area = near
    for item, p in zip(members, ptrs, strict=True):
        if not is_reference(item):
            # Inline obstacles as a layer's: only the features near the route.
            local = shared.get(p) if shared is not None else None
            if local is None:
                check = _in_time(expired, p)
                read = geojson.layer(item, p, check=check)
                # Many features: the clock again after the walk, their positions made arrays, and
                # after their index, each a step over them all (a few, read in a blink, are not
                # stopped, so that a tighten's deadline still leaves the route as it was sent).
                feats = item.get("features") if isinstance(item, dict) else None
                many = isinstance(feats, list) and len(feats) >= geojson.CHECK_EVERY
                if check is not None and many:
                    check()
                local = Local(read, crs)
                if check is not None and many:
                    check()
                if shared is not None:
                    shared[p] = local
            if near_area is None:
                near_area = area(route_ll, grow_m)
            near = local.near(near_area)
            extent = local.extent()
            if extent is not None and not near.sources:
                missed.append((p, extent))
            parts.append(near)
            continue
        if layers is None:
            raise invalid(p, "layer references are not enabled on this server", "Layers not enabled")
        if near_area is None:
            near_area = area(route_ll, grow_m)
        key = (item.get("layer"), item.get("version"))
        plain = isinstance(key[0], str) and (key[1] is None or isinstance(key[1], str))
        if plain and key in seen:
            continue  # the same layer again: its features are in already
        f = _fetch(item, p, layers, near_area, max_vertices, expired, versions)
        if plain:
            seen.add(key)
        parts.append(_part(f, p))
        fetched.append(f.info)
        if not len(f.fids) and f.meta.features:
            bx = f.meta.bbox
            missed.append((f"layer {f.meta.name!r}", (bx[0], bx[1], bx[2], bx[3])))
    return geojson.join(parts, ptr), fetched, missed


def _in_time(expired: Callable[[], bool] | None, ptr: str) -> Callable[[], None] | None:
    """What a read of inline obstacles at ``ptr`` calls as it goes: Deadline once ``expired()``."""
    if expired is None:
        return None

    def check() -> None:
        if expired():
            raise Deadline(
                f"the deadline passed while the obstacles of {ptr} were read; send a longer "
                "options.deadline_ms, or fewer obstacles"
            )

    return check


def _fetch(
    ref: dict[str, Any],
    ptr: str,
    layers: Layers,
    area: Any,
    max_vertices: int | None,
    expired: Callable[[], bool] | None,
    versions: dict[str, str] | None = None,
) -> Fetched:
    check_reference(ref, ptr)
    name, pinned = ref["layer"], ref.get("version")
    if pinned is None and versions is not None:
        pinned = versions.get(name)
    meta = layers.current(name)
    if meta is None:
        raise invalid(
            f"{ptr}/layer",
            f"no layer named {name!r} is stored; PUT /v1/layers/{name} creates it",
            "Unknown layer",
        )
    f = layers.region(meta, area, max_vertices=max_vertices, expired=expired, ptr=ptr)
    if pinned is not None and pinned != f.meta.version:
        raise problem(
            "Layer version conflict",
            f"{ptr}/version: layer {name!r} is at version {f.meta.version}, not {quote(pinned)}",
            errors=[{"pointer": f"{ptr}/version", "message": f"the version in force is {f.meta.version}"}],
        )
    return f


def covers(reach_ll: NDArray[np.float64], ll: NDArray[np.float64]) -> bool:
    """Whether :func:`area` of ``reach_ll`` holds that of ``ll``: every point of ``ll`` in the
    lon/lat hull of ``reach_ll`` (unwrapped alike across the antimeridian), whose grown area's
    margin is then at least theirs."""
    lon = reach_ll[:, 0]
    wraps = float(lon.max() - lon.min()) > 180 or float(ll[:, 0].max() - ll[:, 0].min()) > 180

    def unwrapped(xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return (
            np.column_stack([np.where(xy[:, 0] < 0, xy[:, 0] + 360.0, xy[:, 0]), xy[:, 1]]) if wraps else xy
        )

    hull = shapely.MultiPoint(unwrapped(reach_ll)).convex_hull.buffer(1e-9)
    return bool(shapely.contains_xy(hull, *unwrapped(ll).T).all())


def check_items(value: Any, ptr: str) -> None:
    """422 for an obstacles list that is empty or longer than MAX_ITEMS, or a layer reference
    that is not one (what it names is looked up when it is fetched)."""
    if isinstance(value, list):
        if not value:
            raise invalid(ptr, "must hold at least one layer reference or GeoJSON object")
        if len(value) > MAX_ITEMS:
            raise invalid(ptr, f"holds {len(value)} items, above the limit of {MAX_ITEMS}")
    for item, p in zip(*items(value, ptr), strict=True):
        if is_reference(item):
            check_reference(item, p)


def check_reference(ref: dict[str, Any], ptr: str) -> None:
    """422 unless ``ref`` is ``{"layer": name, "version": optional string}`` with a valid name."""
    extra = sorted(set(ref) - {"layer", "version"})
    if extra:
        raise invalid(f"{ptr}/{extra[0]}", "is not a member of a layer reference (layer, version)")
    name = ref["layer"]
    if not isinstance(name, str):
        raise invalid(f"{ptr}/layer", "must be a layer name")
    try:
        check_name(name)
    except Problem as e:
        raise invalid(f"{ptr}/layer", e.errors[0]["message"], e.title) from None
    pinned = ref.get("version")
    if pinned is not None and not isinstance(pinned, str):
        raise invalid(f"{ptr}/version", "must be a layer version string")


def area(route_ll: NDArray[np.float64], grow_m: float) -> Any:
    """The route's lon/lat convex hull grown by ``grow_m`` metres and the margin.

    A route across the antimeridian is taken with its longitudes unwrapped
    (east of it past 180), and its area cut there into the two pieces, each
    back in [-180, 180]."""
    lon, lat = route_ll[:, 0].copy(), route_ll[:, 1]
    wraps = float(lon.max() - lon.min()) > 180
    if wraps:
        lon = np.where(lon < 0, lon + 360.0, lon)
    top = min(float(np.abs(lat).max()), 89.0)
    span_m = math.hypot(
        float(lon.max() - lon.min()) * M_PER_DEG_LON * math.cos(math.radians(top)),
        float(lat.max() - lat.min()) * M_PER_DEG_LAT,
    )
    margin = 1.0 + span_m**2 * max(1.0, math.tan(math.radians(top))) / (4 * EARTH_MEAN_RADIUS_M)
    metres_per_deg = min(M_PER_DEG_LAT, M_PER_DEG_LON * math.cos(math.radians(top)))
    # Buffer chords lie inside the true offset: 1.05 covers quad_segs=4.
    area = shapely.MultiPoint(np.column_stack([lon, lat])).convex_hull.buffer(
        (grow_m + margin) / metres_per_deg * 1.05, quad_segs=4
    )
    return wrapped(area)


def _part(f: Fetched, ptr: str) -> geojson.Features:
    """Fetched lon/lat features as an obstacle layer, their parts as the cache holds them."""
    return layer_of_parts(f.parts, f.fids, f.ids, f"layer {f.meta.name!r}", ptr)
