"""Features into a layer, in chunks: from a GeoJSON body (``PUT /v1/layers/{name}``) or
from any file GDAL reads (``ston layer import``, through pyogrio).

Neither reads a whole layer into Python objects.  A body is walked with
ijson, a streaming JSON parser, ``CHUNK`` features at a time; a file is read
with pyogrio ``CHUNK`` features at a time.  Each chunk is checked as a
request's obstacles are, with the same pointers, then handed to the
:class:`~service.layers.model.Importer`, which the store drains chunk by
chunk into the new version.
"""

from __future__ import annotations

import io
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import ijson
import numpy as np
import pyogrio
import pyogrio.raw
import shapely
from pyproj import CRS

from ..errors import BadCRS
from ..geo import geojson
from ..geo.projection import WGS84, check_finite, parse_crs, shapes_to_lonlat
from ..geo.repair import IMPORT_CROSSINGS, Budget
from ..jsonio import kept_json
from ..layers.model import Importer, Raw
from ..problems import CANCELLED, invalid, problem, row
from . import request

Progress = Callable[[str, int, int], None]  # stage, done, total
# What GDAL raises on a file it cannot read, whole or in part (a truncated .shp, say).
READ_ERRORS = (pyogrio.errors.DataSourceError, pyogrio.errors.DataLayerError, pyogrio.errors.CRSError)
CHUNK = 5_000  # features per chunk, from a body or a file: about 6 MB of Python objects at most
_LEADS_WITH_TYPE = re.compile(rb'\A\s*\{\s*"type"\s*:\s*"FeatureCollection"')


# yajl, ijson's fast parser, refuses integers beyond 64 bits ("integer overflow"), which JSON
# allows; a body with an integer of 19 digits or more (not the digits of a fraction, nor a
# number with one) is read by ijson's own Python parser instead (several times slower), and
# such integers become floats, as orjson reads them in every other body.
_LONG_INTEGER = re.compile(rb"(?<![0-9.])[0-9]{19,}(?![0-9.eE])")
_INT64 = 2**63


def _items(body: bytes, prefix: str) -> Iterator[Any]:
    if _LONG_INTEGER.search(body) is None:
        return ijson.items(io.BytesIO(body), prefix, use_float=True)
    slow = ijson.get_backend("python")
    return (_floats_for_big_ints(v) for v in slow.items(io.BytesIO(body), prefix, use_float=True))


def _floats_for_big_ints(v: Any) -> Any:
    if type(v) is int:
        return float(v) if not -_INT64 <= v < 2 * _INT64 else v
    if isinstance(v, dict):
        return {k: _floats_for_big_ints(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_floats_for_big_ints(x) for x in v]
    return v


def _top(body: bytes, key: str) -> list[Any]:
    """The body's top-level ``key`` member (empty if absent), by a pass of the streaming parser."""
    try:
        return list(_items(body, key))
    except ijson.JSONError as e:
        raise problem("Malformed JSON", f"the body is not valid JSON: {str(e)[:120]}") from None


def _collection_crs(body: bytes) -> CRS:
    """The body's CRS: the GeoJSON 2008 ``crs`` member of the collection, or WGS 84 lon/lat."""
    if b'"crs"' not in body:  # the common case, decided without a parse
        return WGS84
    crs = _top(body, "crs")
    return request.crs({"crs": crs[0]} if crs else {}, ())


def geojson_importer(body: bytes, limit: int, stop: Callable[[], bool] | None = None) -> Importer:
    """A FeatureCollection body in any CRS, checked as a request's obstacles are, with the same pointers.

    ``stop()`` (the client hung up) ends the import between chunks."""
    if not _LEADS_WITH_TYPE.match(body):
        kind = _top(body, "type")
        if kind != ["FeatureCollection"]:
            raise invalid("", "a layer is a GeoJSON FeatureCollection")
    crs = _collection_crs(body)
    return Importer(_body_chunks(body, crs, stop), limit, Budget(IMPORT_CROSSINGS, stop))


def _body_chunks(body: bytes, crs: CRS, stop: Callable[[], bool] | None) -> Iterator[Raw]:
    items = _items(body, "features.item")
    first = 0
    while True:
        try:
            feats = [f for _, f in zip(range(CHUNK), items, strict=False)]
        except ijson.JSONError as e:
            raise problem("Malformed JSON", f"the body is not valid JSON: {str(e)[:120]}") from None
        if not feats:
            if first == 0:
                _features_member(body)
            return
        if stop is not None and stop():
            raise CANCELLED
        yield _checked(feats, first, crs)
        first += len(feats)


def _features_member(body: bytes) -> None:
    """422 unless the collection has a ``features`` array (RFC 7946 3.3), for a body that gave none."""
    got = _top(body, "features")
    if not got:
        raise invalid("/features", "is required: a FeatureCollection holds its features in an array")
    if not isinstance(got[0], list):
        raise invalid("/features", "must be an array of features")


def _checked(feats: list[Any], first: int, crs: CRS) -> Raw:
    """A chunk of features, numbered from ``first``, checked and as lon/lat shapes."""
    layer = geojson.layer({"type": "FeatureCollection", "features": feats}, "", first=first)
    rounded = False
    if layer.sources:
        starts = np.cumsum([0] + [len(s.arr) for s in layer.sources])
        allxy = np.vstack([s.arr for s in layer.sources])
        where = geojson.locator(layer.sources, starts)
        rounded = crs.is_geographic and geojson.check_lonlat(allxy, where)
        check_finite(allxy, where, "coordinate")
    ids: list[Any] = []
    props: list[bytes] = []
    texts: list[bytes | None] = []
    for f in feats:  # geojson.layer has checked each one's id and properties (RFC 7946 3.2)
        ids.append(f.get("id"))
        props.append(kept_json(f.get("properties") or {}))
        texts.append(kept_json(f["geometry"]) if f.get("geometry") is not None else None)
    geoms = np.empty(len(texts), dtype=object)
    present = [i for i, t in enumerate(texts) if t is not None]
    if present:
        geoms[present] = shapely.from_geojson([texts[i] for i in present])
    if rounded:  # onto the edge they were rounded past, as check_lonlat moved them
        geoms = shapely.transform(geoms, geojson.clip_lonlat)
    return shapes_to_lonlat(geoms, crs), ids, props, _pointer(first)


def _pointer(first: int) -> Callable[[int], str]:
    def where(i: int) -> str:
        return f"/features/{first + i}"

    return where


def file_importer(
    path: str | Path,
    layer: str | None,
    limit: int,
    *,
    crs: str | None = None,
    id_field: str | None = None,
    where: str | None = None,
    progress: Progress | None = None,
) -> Importer:
    """Every feature of one layer of a file GDAL reads, with its attributes as properties, in chunks.

    A GeoJSON FeatureCollection asked for with none of GDAL's options is read as
    ``PUT /v1/layers/{name}`` reads a body (:func:`geojson_importer`), so the same
    file stored either way gives the same features with the same ids (each
    feature's ``id`` member), not GDAL's FIDs or an ``id`` property."""
    src = str(path)
    if (
        layer is None
        and crs is None
        and id_field is None
        and where is None
        and Path(src).suffix.lower() in (".geojson", ".json")
        and Path(src).is_file()
    ):
        body = Path(src).read_bytes()
        if _LEADS_WITH_TYPE.match(body) or _top(body, "type") == ["FeatureCollection"]:
            return geojson_importer(body, limit)
    try:
        if layer is None:
            layer = only_layer(src)
        info = pyogrio.read_info(src, layer=layer)
    except READ_ERRORS as e:
        raise problem("Unreadable file", f"{src}: {e}") from None
    file_crs = crs or info.get("crs")
    if not file_crs:
        raise problem("Unknown CRS", f"{src} does not say its CRS; name it with --crs")
    try:
        target = parse_crs(file_crs)
    except BadCRS as e:
        raise problem(row(e).title, f"{src}: its CRS {e}") from None
    total = int(info.get("features") or -1)
    if total > limit:
        raise problem("Layer too large", f"{src} has {total} features, above the layer limit of {limit}")
    fields = [str(f) for f in info["fields"]]
    if id_field is not None and id_field not in fields:
        name = _where(src, layer)
        raise problem("Unknown field", f"{name} has no field {id_field!r}; it has {', '.join(fields)}")
    imp = Importer([], limit)
    imp.source = _file_chunks(imp, src, layer, target, fields, id_field, where, total, progress)
    return imp


def only_layer(src: str, hint: str = "name one with --source-layer") -> str | None:
    """The layer to read when none is named: the file's one layer, or an OpenStreetMap
    extract's ``multipolygons`` (its buildings and areas, the obstacles it holds).
    Any other file of several layers is refused, naming them and saying what to do
    (``hint``), rather than read from whichever GDAL lists first."""
    names = [str(n) for n, _ in pyogrio.list_layers(src)]
    if len(names) <= 1:
        return None
    if "multipolygons" in names and "points" in names:
        return "multipolygons"
    raise problem(
        "Several layers",
        f"{src} has {len(names)} layers ({', '.join(names[:10])}{', ...' if len(names) > 10 else ''}); {hint}",
    )


def _file_chunks(
    imp: Importer,
    src: str,
    layer: str | None,
    target: CRS,
    fields: list[str],
    id_field: str | None,
    where: str | None,
    total: int,
    progress: Progress | None,
) -> Iterator[Raw]:
    name = _where(src, layer)
    key = id_field or ("id" if "id" in fields else None)
    if where is not None:
        total = -1  # a filtered count is not known before reading
    # Files that count their features are read a chunk at a time; streams that
    # do not (an OSM extract) are read by their own GDAL reader in one go.
    starts = range(0, total, CHUNK) if total > 0 else [0]
    done = 0
    for start in starts:
        try:
            _, fids, wkb, data = pyogrio.raw.read(
                src,
                layer=layer,
                skip_features=start,
                max_features=CHUNK if total > 0 else None,
                return_fids=True,
                force_2d=True,
                where=where,
            )
        except READ_ERRORS as e:
            raise problem("Unreadable file", f"{src}: {e}") from None
        except ValueError as e:  # GDAL's word on a filter it cannot apply: the only ValueError here
            if where is None:
                raise
            raise problem(
                "Invalid filter",
                f"{name} cannot be filtered by {where!r} (OGR SQL on its fields: {', '.join(fields) or 'none'}): {e}",
            ) from None
        # Real extracts hold broken shapes (an OpenStreetMap ring of two nodes):
        # GEOS mends what it can; what it cannot is dropped and reported.
        geoms = np.asarray(shapely.from_wkb(wkb, on_invalid="fix"), dtype=object)
        broken = shapely.is_missing(geoms) & np.array([w is not None for w in wkb], dtype=bool)
        if broken.any():
            imp.unreadable([int(f) for f in fids[broken]])
            keep = ~broken
            geoms, fids, wkb = geoms[keep], fids[keep], wkb[keep]
            data = [d[keep] for d in data]
        geoms = shapes_to_lonlat(geoms, target)
        columns = dict(zip(fields, data, strict=True))
        ids = [_plain(v) for v in columns[key]] if key else [int(f) for f in fids]
        props = [
            kept_json({f: _plain(c[k]) for f, c in columns.items() if f != key}) for k in range(len(geoms))
        ]
        done += len(geoms)
        yield geoms, ids, props, _namer(name, fids)
        if progress:
            progress("read", done, max(total, 0))


def _namer(name: str, fids: Any) -> Callable[[int], str]:
    def where(i: int) -> str:
        return f"{name} feature {int(fids[i])}"

    return where


def _where(src: str, layer: str | None) -> str:
    return f"{src} (layer {layer})" if layer else src


def _plain(v: Any) -> Any:
    """A field value as JSON has it."""
    if v is None or (isinstance(v, float) and v != v):
        return None
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, (str, int, float, bool)):
        return v
    return str(v)
