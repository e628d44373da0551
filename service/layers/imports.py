"""Features into a layer: from a GeoJSON body (``PUT /v1/layers/{name}``) or
from any file GDAL reads (``ston layer import``, through pyogrio)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pyogrio
import pyogrio.raw
import shapely
from pyproj import CRS

from .. import geo, request
from ..problems import Problem, invalid
from ..projection import check_finite, parse_crs, to_wgs84
from .model import Prepared, prepare

Progress = Callable[[str, int, int], None]  # stage, done, total
CHUNK = 50_000  # features per read of a file


def _to_lonlat(geoms: Any, crs: CRS) -> Any:
    t = to_wgs84(crs)
    if t is None:
        return geoms
    return shapely.transform(geoms, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1])))


def from_geojson(doc: Any, limit: int) -> Prepared:
    """A FeatureCollection in any CRS, checked as a request's obstacles are, with the same pointers."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise invalid("", "a layer is a GeoJSON FeatureCollection")
    crs = parse_crs(request.crs_text(doc, ()))
    layer = geo.layer(doc, "")
    feats = doc["features"]
    if len(feats) > limit:
        raise Problem(
            413,
            "Layer too large",
            f"{len(feats)} features is above the layer limit of {limit} (STON_MAX_LAYER_FEATURES)",
        )
    if layer.sources:
        starts = np.cumsum([0] + [len(s.arr) for s in layer.sources])
        allxy = np.vstack([s.arr for s in layer.sources])
        where = geo.locator(layer.sources, starts)
        if crs.is_geographic:
            geo.check_lonlat(allxy, where)
        check_finite(allxy, where, "coordinate")
    ids: list[Any] = []
    props: list[bytes] = []
    texts: list[bytes | None] = []
    for i, f in enumerate(feats):
        p = f.get("properties")
        if p is not None and not isinstance(p, dict):
            raise invalid(f"/features/{i}/properties", "must be an object or null")
        ids.append(f.get("id") if type(f.get("id")) in (str, int, float) else None)
        props.append(orjson.dumps(p or {}))
        texts.append(orjson.dumps(f["geometry"]) if f.get("geometry") is not None else None)
    geoms = np.empty(len(texts), dtype=object)
    present = [i for i, t in enumerate(texts) if t is not None]
    if present:
        geoms[present] = shapely.from_geojson([texts[i] for i in present])
    geoms = _to_lonlat(geoms, crs)
    return prepare(geoms, ids, props, lambda i: f"/features/{i}", limit)


def from_file(
    path: str | Path,
    layer: str | None,
    limit: int,
    *,
    crs: str | None = None,
    id_field: str | None = None,
    where: str | None = None,
    progress: Progress | None = None,
) -> Prepared:
    """Every feature of one layer of a file GDAL reads, with its attributes as properties."""
    src = str(path)
    try:
        info = pyogrio.read_info(src, layer=layer)
    except pyogrio.errors.DataSourceError as e:
        raise Problem(422, "Unreadable file", f"{src}: {e}") from None
    file_crs = crs or info.get("crs")
    if not file_crs:
        raise Problem(422, "Unknown CRS", f"{src} does not say its CRS; name it with --crs")
    target = parse_crs(file_crs)
    total = int(info.get("features") or -1)
    if total > limit:
        raise Problem(413, "Layer too large", f"{src} has {total} features, above the layer limit of {limit}")
    fields = [str(f) for f in info["fields"]]
    # Files that count their features are read in chunks, for the progress bar;
    # streams that do not (an OSM extract) in one go.
    if where is not None:
        total = -1  # a filtered count is not known before reading
    chunks = range(0, total, CHUNK) if total > 0 else [0]
    wkb_parts: list[Any] = []
    field_parts: list[list[Any]] = []
    fid_parts: list[Any] = []
    for start in chunks:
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
        except pyogrio.errors.DataSourceError as e:
            raise Problem(422, "Unreadable file", f"{src}: {e}") from None
        wkb_parts.append(wkb)
        field_parts.append(data)
        fid_parts.append(fids)
        if progress:
            progress("read", sum(len(w) for w in wkb_parts), max(total, 0))
    wkb = np.concatenate(wkb_parts) if wkb_parts else np.empty(0, dtype=object)
    fids = np.concatenate(fid_parts)
    columns = [np.concatenate([d[k] for d in field_parts]) for k in range(len(fields))]
    name = _where(src, layer)
    # Real extracts hold broken shapes (an OpenStreetMap ring of two nodes):
    # GEOS mends what it can; what it cannot is dropped and reported.
    geoms = np.asarray(shapely.from_wkb(wkb, on_invalid="fix"), dtype=object)
    broken = [
        int(fids[k])
        for k in np.nonzero(shapely.is_missing(geoms) & np.array([w is not None for w in wkb]))[0]
    ]
    if progress:
        progress("repair", 0, len(geoms))
    geoms = _to_lonlat(geoms, target)
    if id_field is not None and id_field not in fields:
        raise Problem(422, "Unknown field", f"{name} has no field {id_field!r}; it has {', '.join(fields)}")
    key = id_field or ("id" if "id" in fields else None)
    ids = [_plain(v) for v in columns[fields.index(key)]] if key else [int(f) for f in fids]
    props = [
        orjson.dumps({f: _plain(c[k]) for f, c in zip(fields, columns, strict=True) if f != key})
        for k in range(len(geoms))
    ]
    out = prepare(geoms, ids, props, lambda i: f"{name} feature {int(fids[i])}", limit)
    if broken:
        out.repairs["empty_dropped"] -= len(broken)
        out.repairs["unreadable_dropped"] = len(broken)
        out.repairs["unreadable_features"] = broken[:20]
    if progress:
        progress("repair", len(geoms), len(geoms))
    return out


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
