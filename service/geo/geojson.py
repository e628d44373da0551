"""GeoJSON in: routes, obstacle layers and point sets as numpy arrays.

Parsing is by hand rather than with a pydantic model per feature: a layer of
10k point features is the common case, and per-feature model validation
costs several times the JSON parse (see ``bench/bench_service.py``).  Every
error names its place in the body as a JSON pointer.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import chain
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..problems import Problem, invalid, quote

_NUM = (int, float)
_ID = (str, int, float)  # RFC 7946 3.2: a feature's id is a string or a number
_NUMSET = {int, float}
_LIST = {list}
_DIMS = {2, 3}
GEOMETRY_TYPES = ("Point", "MultiPoint", "LineString", "MultiLineString", "Polygon", "MultiPolygon")


@dataclass(eq=False)
class Source:
    """One coordinate array of the body and where its positions sit in it.

    ``ptr`` is the pointer of an array of positions; with ``single`` it is the
    pointer of the one position itself (a Point).  A bulk source gathers the
    Point features of a FeatureCollection: ``fids`` holds each row's feature
    index and ``ptr`` is a template with ``{}`` for it.  ``ll`` is filled once,
    where the rows are first taken to WGS 84 lon/lat, so that no later stage
    takes them there again.
    """

    arr: NDArray[np.float64]
    ptr: str
    single: bool = False
    fids: NDArray[np.intp] | None = None
    parts: NDArray[np.intp] | None = None  # a joined MultiLineString: the first row of each part
    # Parts joined where one ends at x = ±180 and the next starts at ∓180 (RFC 7946
    # §3.1.9's cut at the antimeridian): the same point only if x is longitude,
    # which the caller, knowing the CRS, checks (:func:`check_seams`).
    seams: tuple[int, ...] = ()
    z: bool = False  # some position carried a third number (an elevation), dropped here
    # ``arr`` holds WGS 84 lon/lat whatever the request's CRS: a stored layer's
    # features, which go from lon/lat straight to the working plane.
    lonlat: bool = False
    ll: NDArray[np.float64] | None = None  # the rows in WGS 84 lon/lat, once taken there

    def pointer(self, i: int) -> str:
        if self.fids is not None:
            return self.ptr.format(int(self.fids[i]))
        if self.parts is not None:
            k = int(np.searchsorted(self.parts, i, side="right")) - 1
            # Parts after the first lost their joining position, hence the + 1.
            return f"{self.ptr}/{k}/{i - int(self.parts[k]) + (k > 0)}"
        return self.ptr if self.single else f"{self.ptr}/{i}"

    def lonlat_rows(self) -> NDArray[np.float64]:
        """The rows in lon/lat: as they are, or as taken there (which must have been done)."""
        if self.lonlat:
            return self.arr
        assert self.ll is not None, f"{self.ptr}: not yet taken to lon/lat"
        return self.ll


@dataclass
class Features:
    """Obstacles as a table of coordinate arrays, by kind, each tagged with its feature index.

    ``sources`` are the rows of the table: each coordinate array with its
    pointer and, once taken there, its lon/lat.  ``points``, ``lines`` and
    ``polygons`` name their arrays by their index in ``sources``, and the
    working plane's coordinates of source ``k`` are ``Plane.xy[k]``.
    ``ptr`` is where the layer sits in the body; ``collection`` says whether
    it is a FeatureCollection, so that feature ``i`` is
    ``{ptr}/features/{i}``; ``ids`` holds the ``id`` of features that have one.
    """

    ptr: str = ""
    collection: bool = False
    points: list[tuple[NDArray[np.intp], int]] = field(default_factory=list)  # (each row's feature, source)
    lines: list[tuple[int, int]] = field(default_factory=list)  # (feature, source)
    polygons: list[tuple[int, list[int]]] = field(default_factory=list)  # (feature, its rings' sources)
    sources: list[Source] = field(default_factory=list)
    ids: dict[int, Any] = field(default_factory=dict)
    # Features that are not this body's own (a stored layer's, or several
    # layers joined): feature ``fid`` to its pointer and its description.
    names: Callable[[int], tuple[str, str]] | None = None
    # Lines, rings and multipoints seen by the walk, converted all at once by resolve().
    _pending: list[tuple[str, int, Any, str, int]] = field(default_factory=list, repr=False)
    _rings_of: list[tuple[int, list[int]]] = field(default_factory=list, repr=False)

    def pointer(self, fid: int) -> str:
        """JSON pointer to feature ``fid``."""
        if self.names is not None:
            return self.names(fid)[0]
        return f"{self.ptr}/features/{fid}" if self.collection else self.ptr

    def describe(self, fid: int) -> str:
        """The feature as a message names it: its index, and its ``id`` when it has one."""
        if self.names is not None:
            return self.names(fid)[1]
        name = f"obstacle feature {fid}"
        if fid in self.ids:
            name += f" (id {quote(self.ids[fid])})"
        return name

    def like(self) -> Features:
        """An empty layer whose features are numbered and named as this one's."""
        return Features(self.ptr, self.collection, ids=self.ids, names=self.names)

    def span(self) -> int:
        """One past the largest feature index."""
        fids = [int(f.max()) for f, _ in self.points if len(f)]
        fids += [f for f, _ in self.lines] + [f for f, _ in self.polygons]
        return max(fids, default=-1) + 1

    def _row(self, s: Source) -> int:
        self.sources.append(s)
        return len(self.sources) - 1

    def add_points(self, fids: NDArray[np.intp], s: Source) -> None:
        self.points.append((fids, self._row(s)))

    def add_line(self, fid: int, s: Source) -> None:
        self.lines.append((fid, self._row(s)))

    def add_polygon(self, fid: int, rings: list[Source]) -> None:
        self.polygons.append((fid, [self._row(r) for r in rings]))

    def add_point(self, fid: int, arr: NDArray[np.float64], ptr: str) -> None:
        """A Point geometry's one position."""
        self.add_points(np.full(len(arr), fid, dtype=np.intp), Source(arr, ptr, True))

    def defer(self, kind: str, fid: int, value: Any, ptr: str, min_len: int) -> int:
        """A list of positions to convert later, with all the others at once; its number."""
        if not isinstance(value, list):
            raise invalid(ptr, "must be an array of positions")
        self._pending.append((kind, fid, value, ptr, min_len))
        return len(self._pending) - 1

    def defer_polygon(self, fid: int, rings: list[int]) -> None:
        self._rings_of.append((fid, rings))

    def resolve(self) -> None:
        """Convert every deferred list of positions, in one numpy call when they are all
        plain pairs of numbers (the common case); anything odd is converted part by part,
        which names the offending position."""
        pend = self._pending
        if not pend:
            return
        values = [v for _, _, v, _, _ in pend]
        lens = np.fromiter(map(len, values), dtype=np.intp, count=len(values))
        flat = list(chain.from_iterable(values))
        fast = set(map(type, flat)) <= _LIST and set(map(len, flat)) <= {2}
        if fast:
            numbers = list(chain.from_iterable(flat))
            fast = set(map(type, numbers)) <= _NUMSET
        mins = np.fromiter((m for *_, m in pend), dtype=np.intp, count=len(pend))
        kinds = [k for k, *_ in pend]
        if fast and not (lens < mins).any():
            arr = np.fromiter(numbers, dtype=float, count=len(numbers)).reshape(-1, 2)
            ends = np.cumsum(lens)
            starts = ends - lens
            arrays = [arr[a:b] for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]
        else:
            arrays = [positions(v, ptr, m) for _, _, v, ptr, m in pend]
            arr = np.vstack(arrays) if arrays else np.zeros((0, 2))
            ends = np.cumsum(lens)
            starts = ends - lens
        r = np.nonzero(np.fromiter((k == "ring" for k in kinds), dtype=bool, count=len(kinds)))[0]
        if len(r):
            open_ = r[np.any(arr[starts[r]] != arr[ends[r] - 1], axis=1)]
            if len(open_):
                raise invalid(
                    pend[int(open_[0])][3],
                    "a polygon ring must be closed: its first and last positions must be equal",
                )
        rows = []  # each deferred array's source, in the order they were sent
        for a, (kind, fid, _, ptr, _) in zip(arrays, pend, strict=True):
            k = self._row(Source(a, ptr))
            if kind == "MultiPoint":
                self.points.append((np.full(len(a), fid, dtype=np.intp), k))
            elif kind == "line":
                self.lines.append((fid, k))
            rows.append(k)
        for fid, rings in self._rings_of:
            self.polygons.append((fid, [rows[k] for k in rings]))
        self._pending, self._rings_of = [], []

    def add_bulk_points(self, fids: list[int], coords: list[list[float]], template: str) -> None:
        if not fids:
            return
        arr = np.array(coords, dtype=float).reshape(-1, 2)
        f = np.asarray(fids, dtype=np.intp)
        self.add_points(f, Source(arr, template, True, f))

    def vertex_count(self) -> int:
        return sum(len(s.arr) for s in self.sources)


def positions(value: Any, ptr: str, min_len: int = 1) -> NDArray[np.float64]:
    """A list of GeoJSON positions as an (m, 2) array (altitudes are dropped)."""
    if not isinstance(value, list):
        raise invalid(ptr, "must be an array of positions")
    if len(value) < min_len:
        raise invalid(ptr, f"needs at least {min_len} positions, got {len(value)}")
    # The common case checked at C speed; anything odd takes the loop below,
    # which finds the offending position for the error.
    if set(map(type, value)) <= _LIST:
        lens = set(map(len, value))
        if lens <= _DIMS and set(map(type, chain.from_iterable(value))) <= _NUMSET:
            if lens == {2}:
                return np.array(value, dtype=float).reshape(-1, 2)
            return np.array([pos[:2] for pos in value], dtype=float).reshape(-1, 2)
    for i, pos in enumerate(value):
        if not isinstance(pos, list) or not 2 <= len(pos) <= 3:
            raise invalid(f"{ptr}/{i}", "a position is an array of 2 or 3 numbers")
        for j, x in enumerate(pos):
            if type(x) not in (int, float):
                raise invalid(f"{ptr}/{i}/{j}", "coordinates must be numbers")
    arr = np.array([pos[:2] for pos in value], dtype=float)
    return arr.reshape(-1, 2)


def _point(value: Any, ptr: str) -> NDArray[np.float64]:
    if not isinstance(value, list) or not 2 <= len(value) <= 3:
        raise invalid(ptr, "a Point's coordinates are one position of 2 or 3 numbers")
    for j, x in enumerate(value):
        if type(x) not in (int, float):
            raise invalid(f"{ptr}/{j}", "coordinates must be numbers")
    return np.array([value[:2]], dtype=float)


_OWN_CRS = (
    "a feature or geometry cannot have a CRS of its own: name the CRS once, with the request's crs "
    "or the collection's crs member"
)


MAX_NESTING = 8  # GeometryCollections within GeometryCollections: no real data nests deeper


def _geometry(
    g: Any,
    ptr: str,
    fid: int,
    layer: Features,
    allowed: tuple[str, ...],
    outermost: bool = False,
    depth: int = 0,
) -> None:
    """One geometry into ``layer``; only the ``outermost`` object (the request's
    obstacles themselves) may carry a crs member, which names the request's CRS."""
    if g is None:
        return  # a Feature may have no geometry
    if not isinstance(g, dict):
        raise invalid(ptr, "must be a GeoJSON object")
    if "crs" in g and not outermost:
        raise invalid(f"{ptr}/crs", _OWN_CRS, "Unsupported CRS")
    t = g.get("type")
    if t == "GeometryCollection":
        geoms = g.get("geometries")
        if not isinstance(geoms, list):
            raise invalid(f"{ptr}/geometries", "must be an array of geometries")
        if depth >= MAX_NESTING:
            raise invalid(
                f"{ptr}/geometries",
                f"GeometryCollections nest more than {MAX_NESTING} deep here; flatten them",
                "Geometry nested too deep",
            )
        for i, sub in enumerate(geoms):
            if sub is None:
                raise invalid(
                    f"{ptr}/geometries/{i}", "must be a geometry: only a Feature's geometry may be null"
                )
            _geometry(sub, f"{ptr}/geometries/{i}", fid, layer, allowed, depth=depth + 1)
        return
    if t not in GEOMETRY_TYPES:
        raise invalid(
            f"{ptr}/type", f"unsupported geometry type {quote(t)}; expected one of {', '.join(allowed)}"
        )
    if t not in allowed:
        raise invalid(f"{ptr}/type", f"geometry type {t} is not allowed here")
    c = g.get("coordinates")
    cp = f"{ptr}/coordinates"
    if c is None:
        raise invalid(cp, "is required")
    if t == "Point":
        layer.add_point(fid, _point(c, cp), cp)
    elif t == "MultiPoint":
        layer.defer("MultiPoint", fid, c, cp, 0)
    elif t == "LineString":
        layer.defer("line", fid, c, cp, 2)
    elif t == "MultiLineString":
        _list(c, cp)
        for i, v in enumerate(c):
            layer.defer("line", fid, v, f"{cp}/{i}", 2)
    elif t == "Polygon":
        _list(c, cp, 1)
        rings = []
        for i, v in enumerate(c):
            rings.append(layer.defer("ring", fid, v, f"{cp}/{i}", 4))
        layer.defer_polygon(fid, rings)
    else:
        _list(c, cp)
        for i, poly in enumerate(c):
            _list(poly, f"{cp}/{i}", 1)
            rings = []
            for j, v in enumerate(poly):
                rings.append(layer.defer("ring", fid, v, f"{cp}/{i}/{j}", 4))
            layer.defer_polygon(fid, rings)


def _list(v: Any, ptr: str, min_len: int = 0) -> None:
    if not isinstance(v, list) or len(v) < min_len:
        raise invalid(
            ptr, f"must be an array of at least {min_len} elements" if min_len else "must be an array"
        )


_PROPERTIES = (dict, type(None))  # RFC 7946 3.2: an object or null (or absent, as many writers leave it)


def check_feature(f: dict[str, Any], ptr: str) -> Any:
    """The Feature's id (None when it has none); 422 for an id or properties of a type RFC 7946
    (3.2) does not allow."""
    fid = f.get("id")
    if fid is not None and type(fid) not in _ID:
        raise invalid(f"{ptr}/id", "must be a string or a number (RFC 7946 3.2)")
    if type(f.get("properties")) not in _PROPERTIES:
        raise invalid(f"{ptr}/properties", "must be an object or null (RFC 7946 3.2)")
    return fid


CHECK_EVERY = 4096  # features of a collection read between two calls of a layer's ``check``


def layer(
    obj: Any,
    ptr: str,
    allowed: tuple[str, ...] = GEOMETRY_TYPES,
    first: int = 0,
    check: Callable[[], None] | None = None,
) -> Features:
    """Any GeoJSON object: FeatureCollection, Feature, GeometryCollection or a geometry.

    The features of a collection are numbered from ``first`` (a chunk of a
    larger collection).  A CRS is named once, for the whole request: a
    feature or geometry of its own with a ``crs`` member is refused at it.
    ``check()`` is called every :data:`CHECK_EVERY` features of a collection,
    and may raise to stop the read (the request's deadline passed)."""
    out = Features(ptr)
    if not isinstance(obj, dict):
        raise invalid(ptr, "must be a GeoJSON object")
    t = obj.get("type")
    if t == "FeatureCollection":
        out.collection = True
        feats = obj.get("features")
        if not isinstance(feats, list):
            raise invalid(f"{ptr}/features", "must be an array of features")
        # Plain 2-D Point features, the bulk of most layers, are gathered in
        # one tight loop; anything else takes the general path below.
        bulk = "Point" in allowed
        fids: list[int] = []
        coords: list[list[float]] = []
        for i, f in enumerate(feats, first):
            if check is not None and i % CHECK_EVERY == CHECK_EVERY - 1:
                check()
            if bulk and type(f) is dict:
                g = f.get("geometry")
                if (
                    type(g) is dict
                    and g.get("type") == "Point"
                    and f.get("type") == "Feature"
                    and "crs" not in f
                    and "crs" not in g  # the general path refuses it, naming it
                ):
                    c = g.get("coordinates")
                    fid = f.get("id")
                    if (
                        type(c) is list
                        and len(c) == 2
                        and type(c[0]) in _NUM
                        and type(c[1]) in _NUM
                        and (fid is None or type(fid) in _ID)
                        and type(f.get("properties")) in _PROPERTIES
                    ):
                        fids.append(i)
                        coords.append(c)
                        if fid is not None:
                            out.ids[i] = fid
                        continue
            fp = f"{ptr}/features/{i}"
            if not isinstance(f, dict) or f.get("type") != "Feature":
                raise invalid(fp, "must be a Feature")
            if "crs" in f:
                raise invalid(f"{fp}/crs", _OWN_CRS, "Unsupported CRS")
            if (fid := check_feature(f, fp)) is not None:
                out.ids[i] = fid
            if "geometry" not in f:
                raise invalid(f"{fp}/geometry", "is required (it may be null)")
            _geometry(f["geometry"], f"{fp}/geometry", i, out, allowed)
        out.add_bulk_points(fids, coords, ptr + "/features/{}/geometry/coordinates")
        out.resolve()
    elif t == "Feature":
        if (fid := check_feature(obj, ptr)) is not None:
            out.ids[0] = fid
        if "geometry" not in obj:
            raise invalid(f"{ptr}/geometry", "is required (it may be null)")
        _geometry(obj["geometry"], f"{ptr}/geometry", 0, out, allowed)
        out.resolve()
    elif t is None:
        raise invalid(f"{ptr}/type", "is required")
    else:
        _geometry(obj, ptr, 0, out, allowed, outermost=True)
        out.resolve()
    return out


def join(parts: list[Features], ptr: str) -> Features:
    """Several layers as one, their features numbered one after another;
    each feature keeps its own pointer and description."""
    if len(parts) == 1:
        return parts[0]
    out = Features(ptr)
    starts: list[int] = []
    at = 0
    for part in parts:
        starts.append(at)
        n = len(out.sources)
        out.points += [(f + at, k + n) for f, k in part.points]
        out.lines += [(f + at, k + n) for f, k in part.lines]
        out.polygons += [(f + at, [k + n for k in r]) for f, r in part.polygons]
        out.sources += part.sources
        at += max(part.span(), 1)

    def names(fid: int) -> tuple[str, str]:
        k = bisect.bisect_right(starts, fid) - 1
        return parts[k].pointer(fid - starts[k]), parts[k].describe(fid - starts[k])

    out.names = names
    return out


def route(obj: Any, ptr: str = "/route") -> Source:
    """The route: a LineString, a MultiLineString that is one connected path,
    a Feature holding either, or a FeatureCollection of one such Feature (as
    ``GeoDataFrame.to_json()`` writes it).  Returns its coordinates as one source."""
    if not isinstance(obj, dict):
        raise invalid(ptr, "must be a LineString geometry or a Feature holding one")
    if obj.get("type") == "FeatureCollection":
        feats = obj.get("features")
        if not isinstance(feats, list) or not feats:
            raise invalid(f"{ptr}/features", "must be an array holding one route Feature")
        if len(feats) > 1:
            raise invalid(
                f"{ptr}/features",
                f"holds {len(feats)} features; a request takes one route. Send many at once as the "
                "routes of POST /v1/tighten/batch or /v1/smooth/batch",
                "One route per request",
            )
        obj, ptr = feats[0], f"{ptr}/features/0"
        if not isinstance(obj, dict) or obj.get("type") != "Feature":
            raise invalid(ptr, "must be a Feature holding a LineString")
    if obj.get("type") == "Feature":
        check_feature(obj, ptr)
        g = obj.get("geometry")
        gp = f"{ptr}/geometry"
        if not isinstance(g, dict):
            raise invalid(gp, "must be a LineString geometry")
        obj, ptr = g, gp
    t = obj.get("type")
    if t not in ("LineString", "MultiLineString"):
        raise invalid(f"{ptr}/type", f"the route must be a LineString, got {quote(t)}")
    cp = f"{ptr}/coordinates"
    c = obj.get("coordinates")
    if not isinstance(c, list):
        raise invalid(cp, "must be an array of positions")
    if t == "LineString":
        if len(c) < 2:
            raise invalid(cp, f"need at least 2 route points, got {len(c)}")
        return Source(positions(c, cp, 2), cp, z=_has_z(c))
    return _connected(c, cp)


def _has_z(positions_: list[Any]) -> bool:
    """Whether any of the (checked) positions has a third number."""
    return 3 in set(map(len, positions_))  # at C speed: a route may have 1e5 positions


def _connected(parts: list[Any], cp: str) -> Source:
    """A MultiLineString whose parts join end to start, as one path."""
    if not parts:
        raise invalid(cp, "needs at least 1 part")
    arrs = [positions(p, f"{cp}/{i}", 2) for i, p in enumerate(parts)]
    seams = []
    for i in range(1, len(arrs)):
        end, start = arrs[i - 1][-1], arrs[i][0]
        if np.array_equal(end, start):
            continue
        if abs(end[0]) == 180 and start[0] == -end[0] and start[1] == end[1]:
            seams.append(i)
            continue
        raise _unconnected(cp, i, start, end)
    sizes = [len(arrs[0])] + [len(a) - 1 for a in arrs[1:]]
    starts = np.cumsum([0, *sizes[:-1]]).astype(np.intp)
    joined = np.vstack([arrs[0], *(a[1:] for a in arrs[1:])])
    z = any(_has_z(part) for part in parts)
    return Source(joined, cp, parts=starts, seams=tuple(seams), z=z)


def _unconnected(cp: str, i: int, start: NDArray[np.float64], end: NDArray[np.float64]) -> Exception:
    return invalid(
        f"{cp}/{i}/0",
        f"part {i} starts at {start.tolist()}, not where part {i - 1} ends "
        f"({end.tolist()}); a MultiLineString route must be one connected path",
        "Route is not connected",
    )


def check_seams(source: Source, geographic: bool) -> None:
    """Refuse the antimeridian joins of a route whose x is not longitude: there ±180 are
    two places, and the parts do not meet."""
    if source.seams and not geographic and source.parts is not None:
        i = source.seams[0]
        end = source.arr[int(source.parts[i]) - 1]  # the row the two parts share
        raise _unconnected(source.ptr, i, np.array([-end[0], end[1]]), end)


def legacy_crs(obj: Any, ptr: str) -> str | None:
    """The CRS named by a GeoJSON 2008 ``crs`` member (as GDAL and QGIS write it), or None."""
    if not isinstance(obj, dict) or "crs" not in obj:
        return None
    c = obj["crs"]
    if c is None:
        return None
    p = f"{ptr}/crs"
    if not isinstance(c, dict) or c.get("type") not in ("name", "link"):
        raise invalid(p, 'must be {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::..."}}')
    if c["type"] == "link":
        raise invalid(f"{p}/type", "linked CRSs are not supported; name the CRS instead", "Unsupported CRS")
    props = c.get("properties")
    name = props.get("name") if isinstance(props, dict) else None
    if not isinstance(name, str) or not name:
        raise invalid(f"{p}/properties/name", "must be a CRS name such as 'urn:ogc:def:crs:EPSG::32633'")
    return name


def locator(sources: list[Source], starts: NDArray[np.intp]) -> Callable[[int], str]:
    """Row ``i`` of the stacked ``sources`` (each starting at ``starts``) to its pointer."""

    def where(i: int) -> str:
        k = int(np.searchsorted(starts, i, side="right")) - 1
        return sources[k].pointer(i - int(starts[k]))

    return where


LONLAT_ROUNDING_DEG = 1e-9  # past ±180 / ±90 by this much is a rounding of the edge (0.1 mm), not an error


def clip_lonlat(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.column_stack([np.clip(xy[:, 0], -180, 180), np.clip(xy[:, 1], -90, 90)])


def check_lonlat(xy: NDArray[np.float64], where: Callable[[int], str]) -> bool:
    """Longitudes within [-180, 180] and latitudes within [-90, 90].  Values past an edge by
    no more than a rounding (as Natural Earth's 180.00000000000006) are moved onto it, in
    place; True when there were any."""
    over = (np.abs(xy[:, 0]) > 180) | (np.abs(xy[:, 1]) > 90)
    if not over.any():
        return False
    bad = np.nonzero(
        (np.abs(xy[:, 0]) > 180 + LONLAT_ROUNDING_DEG) | (np.abs(xy[:, 1]) > 90 + LONLAT_ROUNDING_DEG)
    )[0]
    if len(bad):
        i = int(bad[0])
        lon, lat = xy[i]
        if abs(lat) > 90 + LONLAT_ROUNDING_DEG:
            raise invalid(where(i) + "/1", f"latitude {lat} is outside [-90, 90]")
        raise invalid(where(i) + "/0", f"longitude {lon} is outside [-180, 180]")
    xy[:] = clip_lonlat(xy)
    return True


def too_many(n: int, limit: int, ptr: str) -> Problem:
    return invalid(ptr, f"{n} obstacle vertices is above the limit of {limit}")
