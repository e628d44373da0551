"""The metric working plane, ground lengths, and transforms to it and back.

Every request is solved in a plane chosen for its data, whatever its CRS:
the ellipsoidal gnomonic projection of WGS 84 (Karney's, in PROJ) centred on
the route's spherical centroid (on all the points of a hull).  Its straight
lines are geodesics: exactly those through the centre, and the others to
within metres over thousands of kilometres, so an orientation test in the
plane is a test of which side of the geodesic a point lies.  It needs no
special cases across the antimeridian or at the poles.  Projected input goes
through WGS 84 lon/lat into that plane and the answer comes back the same
way.  The plane is centred on the route, not on the obstacles: the path lies
in the route's hull, and land far away must not move the plane.

(The azimuthal equidistant plane used before keeps radial distances, but its
other straight lines stray from the geodesics, and PROJ's implementation
snaps every point within about 0.6 mm of its centre onto it.)

A projected CRS is used as it is only where its own scale error over the
data is below 1e-6 (a local engineering CRS, say); the decision and its
reason go into the diagnostics.

Lengths and areas reported to clients never come from the plane: they are
geodesic lengths and areas on the WGS 84 ellipsoid (``pyproj.Geod``) of the
returned vertices.  The gnomonic's scale is never below 1, and clearances
are kept on the ground by widening them by its largest scale over the data.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, TypeVar, cast

import numpy as np
import shapely
import shapely.affinity
from numpy.typing import NDArray
from pyproj import CRS, Geod, Proj, Transformer
from pyproj.exceptions import CRSError

from ..errors import BadCRS, UnknownCRS, UnsupportedCRS
from ..problems import invalid, quote
from ..units import EARTH_LEAST_RADIUS_M, EARTH_MEAN_RADIUS_M, LONLAT_CRS
from ._lru import Lru

GEOD = Geod(ellps="WGS84")
WGS84 = CRS.from_user_input(LONLAT_CRS)
DIRECT_SCALE_ERROR = 1e-6  # a projected CRS is used as it is only below this
MAX_CRS_CHARS = 8192  # above any real WKT2 or PROJJSON CRS, far below what PROJ parses slowly
MAX_PROJ_PARAMS = 64  # a PROJ string with more parameters than this is no real CRS
GNOMONIC_REACH_DEG = 75.0  # farthest a route may lie from its gnomonic plane's centre (its scale is 15 there)
GNOMONIC_DATA_DEG = 88.0  # farthest an obstacle may (the route's cap is cut 1 degree beyond the route)
MAX_RADIUS_DEG = 90.0  # farthest a coordinate may lie from the centre of the data at all


@dataclass(frozen=True)
class Working:
    """How coordinates in the request CRS map to the metric working plane and to the ground."""

    crs: CRS
    label: str  # the working plane, as a PROJ string or the request CRS's name
    reason: str  # why this plane, for the diagnostics
    to_lonlat: Transformer | None  # request CRS -> WGS 84 lon/lat; None when it is WGS 84 lon/lat
    plane: (
        Transformer | None
    )  # WGS 84 lon/lat (degrees) -> the gnomonic plane; None when the CRS is used directly
    scale: float  # metres per unit of a CRS used directly
    stretch: float  # largest plane distance per ground metre over the data (>= 1)

    @property
    def geographic(self) -> bool:
        return bool(self.crs.is_geographic)

    def _ll(self, xy: NDArray[np.float64], inverse: bool = False) -> NDArray[np.float64]:
        if self.to_lonlat is None:
            return xy.copy()
        x, y = self.to_lonlat.transform(xy[:, 0], xy[:, 1], direction="INVERSE" if inverse else "FORWARD")
        return np.column_stack([x, y])

    def request_lonlat(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Request coordinates to WGS 84 lon/lat."""
        return self._ll(xy)

    def request_from_lonlat(self, ll: NDArray[np.float64]) -> NDArray[np.float64]:
        """WGS 84 lon/lat to request coordinates."""
        return self._ll(ll, inverse=True)

    def forward(self, xy: NDArray[np.float64], ll: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Request coordinates to the working plane (``ll``: their lon/lat, when known already)."""
        if self.plane is None:
            return xy * self.scale
        if ll is None:
            ll = self._ll(xy)
        x, y = self.plane.transform(ll[:, 0], ll[:, 1])
        return np.column_stack([x, y])

    def lonlat(self, pxy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Working-plane coordinates to WGS 84 lon/lat."""
        if self.plane is None:
            return self._ll(pxy / self.scale)
        x, y = self.plane.transform(pxy[:, 0], pxy[:, 1], direction="INVERSE")
        return np.column_stack([x, y])

    def inverse(self, pxy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Working-plane coordinates back to the request CRS."""
        if self.plane is None:
            return pxy / self.scale
        return self._ll(self.lonlat(pxy), inverse=True)

    def ground_length(self, pxy: NDArray[np.float64]) -> float:
        """Geodesic length on WGS 84, in metres, of a polyline given in the working plane."""
        if len(pxy) < 2:
            return 0.0
        ll = self.lonlat(pxy)
        return float(GEOD.line_length(ll[:, 0], ll[:, 1]))

    def ground_area_perimeter(self, pxy: NDArray[np.float64]) -> tuple[float, float]:
        """Geodesic area (m^2) and perimeter (m) on WGS 84 of a ring given in the working plane."""
        ll = self.lonlat(pxy)
        area, perimeter = GEOD.polygon_area_perimeter(ll[:, 0], ll[:, 1])
        return abs(float(area)), float(perimeter)


def parse_crs(text: object) -> CRS:
    """The CRS ``text`` names, parsed once per distinct text; :class:`~service.errors.BadCRS` (or
    one of its kinds) saying what is wrong with it, in words a message puts after its place."""
    if not isinstance(text, str) or not text.strip():
        raise BadCRS("must be a CRS string such as 'EPSG:4326'")
    if len(text) > MAX_CRS_CHARS:
        raise UnknownCRS(f"is {len(text)} characters long, above the limit of {MAX_CRS_CHARS}")
    if text.count("+") > MAX_PROJ_PARAMS:
        raise UnknownCRS(f"has more than {MAX_PROJ_PARAMS} PROJ parameters")
    if "pipeline" in text.lower() and "+proj" in text.lower():
        raise UnsupportedCRS("is a PROJ pipeline, an operation rather than a CRS")
    crs = _crs(text)
    if crs is None:
        raise UnknownCRS(f"unknown CRS {quote(text)}")
    if not (crs.is_geographic or crs.is_projected):
        raise UnsupportedCRS(f"{quote(text)} is neither geographic nor projected")
    return crs


def _crs(text: str) -> CRS | None:
    hit = CRS_CACHE.get(text)
    if hit is not None:
        return hit.crs
    try:
        crs = CRS.from_user_input(text)
    except CRSError:
        return None
    CRS_CACHE.put(text, _Known(crs))
    return crs


class _Known:
    """What the service has worked out about one CRS, each fact on first use."""

    __slots__ = ("crs", "facts")

    def __init__(self, crs: CRS) -> None:
        self.crs = crs
        self.facts: dict[str, Any] = {}


# A CRS with its transformer to WGS 84 and its Proj holds about 80 kB of PROJ's memory
# (RSS measured over 200 site grids); its text counts besides, as it is up to MAX_CRS_CHARS.
CRS_ENTRY_BYTES = 80_000
CRS_CACHE: Lru[str, _Known] = Lru(entries=64, max_bytes=8 * 2**20, cost=lambda k: len(k) + CRS_ENTRY_BYTES)

_T = TypeVar("_T")


def _per_crs(fn: Callable[[CRS], _T]) -> Callable[[CRS], _T]:
    """Cache ``fn`` with the CRS's other facts, under the text it was made from (``CRS.srs``:
    the same text is the same CRS).  A pyproj CRS hashes by writing its WKT, which costs a
    fifth of a millisecond a call; its text is hashed once."""
    key = fn.__name__

    def cached(crs: CRS) -> _T:
        known = CRS_CACHE.get(crs.srs)
        if known is None:
            known = _Known(crs)
            CRS_CACHE.put(crs.srs, known)
        if key not in known.facts:
            known.facts[key] = fn(known.crs)
        return cast(_T, known.facts[key])

    cached.__doc__ = fn.__doc__
    return cached


@_per_crs
def crs_name(crs: CRS) -> str:
    """The CRS as the service names it: the code it was given by or carries (``EPSG:32633``,
    ``OGC:CRS84``), else the EPSG code PROJ finds for it at full confidence, else its text.

    The search is for EPSG codes only: searching every authority PROJ knows (ESRI, IGNF,
    IAU...) for a site grid's transverse Mercator takes 230 ms and finds nothing; EPSG
    alone takes 20 ms."""
    own = crs.to_json_dict().get("id")
    if isinstance(own, dict) and "authority" in own and "code" in own:
        return f"{own['authority']}:{own['code']}"
    found = crs.to_authority("EPSG", min_confidence=100)
    return ":".join(found) if found else str(crs.srs)


@_per_crs
def to_wgs84(crs: CRS) -> Transformer | None:
    """Request CRS to WGS 84 lon/lat, or None when it is WGS 84 lon/lat in degrees already."""
    if crs.is_geographic and crs.equals(WGS84, ignore_axis_order=True):
        return None
    return Transformer.from_crs(crs, WGS84, always_xy=True)


@_per_crs
def _proj(crs: CRS) -> Proj | None:
    try:
        return Proj(crs)
    except Exception:  # pragma: no cover - PROJ has no projection object for this CRS
        return None


def _scale_error(crs: CRS, ll: NDArray[np.float64]) -> float:
    """Largest |scale - 1| of a projected CRS along meridians and parallels over the lon/lat box of ``ll``."""
    p = _proj(crs)
    if p is None:
        return math.inf
    (x0, y0), (x1, y1) = ll.min(axis=0), ll.max(axis=0)
    gx, gy = np.meshgrid([x0, (x0 + x1) / 2, x1], [y0, (y0 + y1) / 2, y1])
    try:
        f = p.get_factors(gx.ravel(), gy.ravel())
        err = np.abs(np.r_[np.asarray(f.meridional_scale), np.asarray(f.parallel_scale)] - 1.0)
    except Exception:  # pragma: no cover - factors undefined here
        return math.inf
    return float(np.max(err)) if np.all(np.isfinite(err)) else math.inf


def shapes_to_lonlat(shapes: Any, crs: CRS) -> Any:
    """Shapely geometries (an array of them, or one) from ``crs`` to WGS 84 lon/lat."""
    t = to_wgs84(crs)
    if t is None:
        return shapes
    return shapely.transform(shapes, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1])))


def shapes_from_lonlat(shapes: Any, crs: CRS) -> Any:
    """Shapely geometries from WGS 84 lon/lat into ``crs`` (x, y as :func:`to_wgs84` takes them)."""
    t = to_wgs84(crs)
    if t is None:
        return shapes
    return shapely.transform(
        shapes, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1], direction="INVERSE"))
    )


def from_lonlat(crs: CRS, ll: NDArray[np.float64]) -> NDArray[np.float64]:
    """WGS 84 lon/lat rows into ``crs``: :func:`to_lonlat` the other way."""
    t = to_wgs84(crs)
    if t is None:
        return ll.copy()
    return np.column_stack(t.transform(ll[:, 0], ll[:, 1], direction="INVERSE"))


def to_lonlat(crs: CRS, coords: NDArray[np.float64], where: Callable[[int], str]) -> NDArray[np.float64]:
    """Coordinates in ``crs`` as WGS 84 lon/lat, once; 422 naming the first that cannot go there.

    A projected coordinate far outside the CRS's area of use is refused as
    such, before PROJ makes an infinity of it.  (Geographic coordinates are
    range-checked by :func:`service.geo.geojson.check_lonlat` first.)"""
    if crs.is_projected:
        check_area_of_use(crs, coords, where)
    t = to_wgs84(crs)
    ll = coords.copy() if t is None else np.column_stack(t.transform(coords[:, 0], coords[:, 1]))
    check_finite(ll, where, "coordinate")
    return ll


def choose(
    crs: CRS,
    coords: NDArray[np.float64],
    where: Callable[[int], str] | None = None,
    centre_rows: int = 0,
    ll: NDArray[np.float64] | None = None,
    where_on: Around | None = None,
) -> Working:
    """The working plane for ``coords`` given in ``crs``, centred on its first
    ``centre_rows`` rows (the route's; all of them when 0); ``ll`` is their
    WGS 84 lon/lat, and ``where_on`` their :func:`around`, when the caller
    has them already.

    A path's plane is centred on its route, not on its obstacles: the path
    lies in the route's hull, and obstacles far away must not move the plane
    and with it the answer.

    Refused with 422 naming the coordinate (``where`` gives its pointer):
    a projected coordinate far outside the CRS's area of use, a coordinate
    that cannot be taken to WGS 84, and data reaching more than 90 degrees
    from their centre, where no plane keeps lengths.
    """
    where = where or (lambda i: f"/{i}")
    to_ll = to_wgs84(crs)
    if ll is None:
        ll = to_lonlat(crs, coords, where)
    name = crs_name(crs)
    if crs.is_projected:
        err = _scale_error(crs, ll)
        unit = crs.axis_info[0].unit_conversion_factor if crs.axis_info else 1.0
        if err < DIRECT_SCALE_ERROR:
            reason = f"{name} is used as it is: its scale error over the data is {err:.1e}, below 1e-6"
            label = name if unit == 1.0 else f"{name} in metres"
            stretch = (1 + err) / (1 - err)
            return Working(crs, label, reason, to_ll, None, float(unit), stretch)
        why = f"the scale error of {name} over the data is {err:.2g}, above 1e-6"
    else:
        why = f"{name} is geographic"
    a = where_on or around(ll, centre_rows)
    lat0, lon0, reach, own = a.lat0, a.lon0, a.reach, a.own
    on = "the route" if centre_rows else "the data"
    if own <= GNOMONIC_REACH_DEG and reach <= GNOMONIC_DATA_DEG:
        label = (
            f"+proj=gnom +lat_0={lat0:.10f} +lon_0={lon0:.10f} +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        reason = (
            f"{why}: solved in an ellipsoidal gnomonic plane on WGS 84 centred on {on}, "
            "where straight lines are geodesics"
        )
        # The path lies within the route's cap: the scale there bounds every length it has.
        stretch = gnomonic_stretch(min(reach, own + 1.0))
        return Working(crs, label, reason, to_ll, _plane(label), 1.0, stretch)
    # Beyond one gnomonic plane's reach: the azimuthal equidistant plane, which
    # is defined to 90 degrees and more, centred on all the data.
    far = own if own > GNOMONIC_REACH_DEG else reach
    every = around(ll) if centre_rows else a
    _within(every, where, MAX_RADIUS_DEG)
    lat0, lon0, reach = every.lat0, every.lon0, every.reach
    label = f"+proj=aeqd +lat_0={lat0:.10f} +lon_0={lon0:.10f} +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
    reason = (
        f"{why}, and {on} reach{'es' if centre_rows else ''} {far:.0f} degrees from {'its' if centre_rows else 'their'} "
        f"centre, beyond the {GNOMONIC_REACH_DEG:.0f} "
        "degrees of one gnomonic plane: solved in an azimuthal equidistant plane on WGS 84 centred on the "
        "data, whose straight lines are geodesics only through its centre"
    )
    # AEQD keeps radial distances and stretches the others by x / sin x at
    # x = r / R: the largest stretch over the data bounds every distance in it.
    x = math.radians(reach) * (EARTH_MEAN_RADIUS_M / EARTH_LEAST_RADIUS_M)
    stretch = x / math.sin(x) if 1e-9 < x < math.pi else 1.0
    return Working(crs, label, reason, to_ll, _plane(label), 1.0, stretch)


def lonlat_plane(label: str, reason: str, stretch: float) -> Working:
    """The working plane ``label`` (a PROJ string, as :func:`choose` writes it) for WGS 84 lon/lat
    data: a plane chosen before and kept (a layer's mesh's)."""
    return Working(WGS84, label, reason, None, _plane(label), 1.0, stretch)


@lru_cache(maxsize=16)  # a plan or a batch asks for one plane several times; one takes 0.07 ms to make
def _plane(label: str) -> Transformer:
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step "
        + label.replace(" +no_defs", "")
    )


def gnomonic_stretch(reach_deg: float) -> float:
    """A bound on the gnomonic's largest scale factor within ``reach_deg`` of its centre.

    On the sphere it is 1 / cos^2 of the angular distance, and the scale is
    never below 1, so plane distances are never shorter than ground ones.
    On WGS 84 (measured with pyproj against ``Geod`` 10 m steps, out to 8000
    km from centres at 0 to 90 degrees of latitude) it stays under the same
    bound with the distance taken over the smallest radius of curvature and
    a part in a hundred of sin^2 more; ``reach_deg`` is a spherical angle, so
    it is widened by that radius's ratio to the mean one first."""
    c = min(math.radians(reach_deg) * (EARTH_MEAN_RADIUS_M / EARTH_LEAST_RADIUS_M), math.radians(89.0))
    return (1.0 + 0.01 * math.sin(c) ** 2) / math.cos(c) ** 2 * (1.0 + 1e-9)


def wrapped(area: Any) -> Any:
    """A lon/lat area (a shapely polygon) that may reach past ±180 degrees of longitude, as it is
    when it does not, else as its pieces either side, each taken back into [-180, 180]."""
    x0, _, x1, _ = (float(v) for v in area.bounds)
    if x0 >= -180 and x1 <= 180:
        return area
    pieces = []
    for k in (-1, 0, 1):
        part = shapely.intersection(area, shapely.box(-180 + 360 * k, -90, 180 + 360 * k, 90))
        if not part.is_empty:
            pieces.extend(shapely.get_parts(shapely.affinity.translate(part, xoff=-360.0 * k)))
    return shapely.MultiPolygon([p for p in pieces if p.geom_type == "Polygon"])


def angles(ll: NDArray[np.float64], lat0: float, lon0: float) -> NDArray[np.float64]:
    """Spherical angle, in degrees, of each WGS 84 lon/lat row from (lat0, lon0)."""
    lon, lat = np.radians(ll[:, 0]), np.radians(ll[:, 1])
    p, lam = math.radians(lat0), math.radians(lon0)
    c = np.sin(lat) * math.sin(p) + np.cos(lat) * math.cos(p) * np.cos(lon - lam)
    return np.asarray(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


@dataclass(frozen=True)
class Around:
    """Where lon/lat rows lie on the globe: the spherical centroid (lat0, lon0) of the
    first ``rows`` of them (all when 0), and every row's angle from it in degrees."""

    lat0: float
    lon0: float
    angles: NDArray[np.float64]
    rows: int = 0

    @property
    def reach(self) -> float:
        """The farthest any row lies from the centre."""
        return float(self.angles.max()) if len(self.angles) else 0.0

    @property
    def own(self) -> float:
        """The farthest any of the first ``rows`` lies (a path's route)."""
        return float(self.angles[: self.rows].max()) if self.rows else self.reach


def around(ll: NDArray[np.float64], rows: int = 0) -> Around:
    """:class:`Around` for WGS 84 lon/lat rows ``ll``, centred on the first ``rows``."""
    head = ll[: rows or len(ll)]
    lon, lat = np.radians(head[:, 0]), np.radians(head[:, 1])
    v = np.column_stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)]).mean(axis=0)
    norm = float(np.linalg.norm(v))
    if norm < 1e-9:  # points spread evenly over the globe: any centre will do
        lat0, lon0 = 0.0, 0.0
    else:
        c = v / norm
        lat0 = math.degrees(math.asin(max(-1.0, min(1.0, float(c[2])))))
        lon0 = math.degrees(math.atan2(c[1], c[0]))
    return Around(lat0, lon0, angles(ll, lat0, lon0), rows)


def _within(a: Around, where: Callable[[int], str], limit: float) -> None:
    """422 naming the row farthest from the centre, when it lies beyond ``limit`` degrees."""
    far = int(np.argmax(a.angles))
    ang = float(a.angles[far])
    if ang > limit + 1e-9:
        raise invalid(
            where(far),
            f"this coordinate lies {ang:.1f} degrees from the centre of the data "
            f"(lat {a.lat0:.4f}, lon {a.lon0:.4f}); a request may reach at most {limit:.0f} degrees, "
            "beyond which no plane working CRS keeps lengths",
            "Coordinates cannot be projected",
        )


@_per_crs
def _use_bounds(crs: CRS) -> tuple[str, float, float, float, float] | None:
    """The area of use of a projected CRS, in its own coordinates (cached per CRS)."""
    area = crs.area_of_use
    if area is None or crs.geodetic_crs is None:
        return None
    try:
        to = Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True)
        x0, y0, x1, y1 = to.transform_bounds(*area.bounds, densify_pts=21)
    except Exception:  # pragma: no cover - PROJ cannot bound this CRS: skip the check
        return None
    if not all(map(math.isfinite, (x0, y0, x1, y1))):
        return None
    return area.name, x0, y0, x1, y1


def check_area_of_use(crs: CRS, xy: NDArray[np.float64], where: Callable[[int], str]) -> None:
    """422 for a projected coordinate far outside the CRS's area of use.

    The area of use is projected to the CRS and widened by its own size on
    every side: a UTM zone is often used a little beyond its edges, but a
    coordinate millions of kilometres out is an error in the request.
    """
    bounds = _use_bounds(crs)
    if bounds is None or len(xy) == 0:
        return
    name, x0, y0, x1, y1 = bounds
    wx, wy = x1 - x0, y1 - y0
    out = (xy[:, 0] < x0 - wx) | (xy[:, 0] > x1 + wx) | (xy[:, 1] < y0 - wy) | (xy[:, 1] > y1 + wy)
    if out.any():
        i = int(np.argmax(out))
        raise invalid(
            where(i),
            f"{xy[i].tolist()} is far outside the area of use of {crs_name(crs)} "
            f"({name}: x {x0:.0f} to {x1:.0f}, y {y0:.0f} to {y1:.0f})",
            "Coordinates cannot be projected",
        )


def check_finite(xy: NDArray[np.float64], where: Callable[[int], str], what: str) -> None:
    """422 naming the first row of ``xy`` that projected to inf or NaN; ``where`` gives its pointer."""
    bad = np.nonzero(~np.all(np.isfinite(xy), axis=1))[0]
    if len(bad):
        raise invalid(where(int(bad[0])), f"this {what} cannot be projected to the working CRS")
