"""OGC API – Features over the stored layers, under ``/ogc``: what QGIS, GDAL and OWSLib read.

Part 1 (Core, GeoJSON) and Part 2 (CRS by reference): a landing page,
``/ogc/conformance``, ``/ogc/collections`` with one collection per stored
layer, its items a page at a time with ``next`` and ``prev`` links, and one
feature by its id.  A feature's id is its row in the layer's version, the
order it was stored in.  Items come in CRS84 (lon/lat) unless ``crs`` names
EPSG:4326 (lat/lon, as that CRS orders its axes) or EPSG:3857; ``bbox-crs``
says which of them ``bbox`` is in.  Pages are bounded as
``/v1/layers/{name}/features`` bounds them (:mod:`._pages`), in features,
vertices and bytes.  The layer's version is each answer's ETag.

Every resource answers JSON, or HTML when ``f=html`` or a browser's
``Accept`` asks for it, and a query parameter that is unknown or malformed
is a 400, as Part 1 asks: both as :mod:`._ogc` does them for features and
processes alike.  The solvers are OGC API – Processes beside these
(:mod:`.processes`), on the same landing page.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any
from urllib.parse import urlencode

import anyio
import numpy as np
import orjson
import shapely
from fastapi import APIRouter, Request
from numpy.typing import NDArray
from pyproj import Transformer
from starlette.responses import Response

from ...geo import mistakes
from ...layers import LayerMeta, Layers
from ...layers.store import MAX_ROW, Box, Rows
from ...problems import problem
from .. import schemas
from ..processes import CONFORMANCE as PROCESSES_CONFORMANCE
from ..runner import GEOJSON
from . import _conditional, _pages
from ._docs import problem_spec
from ._ogc import (
    BAD,
    BBOX,
    CRS84,
    CRSS,
    EPSG_3857,
    EPSG_4326,
    F_ONLY,
    FEATURE_PARAMS,
    HTML,
    ITEMS_PARAMS,
    JSON,
    SHORT,
    answer,
    bad,
    base_url,
    params,
    query,
    wants_html,
    whole_number,
)

MAX_ID_CHARS = 1000  # longer than any id a layer holds is taken as none, unread

router = APIRouter(prefix="/ogc", tags=["OGC API – Features"])

CONFORMANCE = (
    "http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/core",
    "http://www.opengis.net/spec/ogcapi-common-2/1.0/conf/collections",
    "http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/core",
    "http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/geojson",
    "http://www.opengis.net/spec/ogcapi-features-2/1.0/conf/crs",
    "http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/html",
    "http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/json",
    "http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/html",
)
DEFAULT_LIMIT = 10
MERCATOR_LAT = 85.0511287798066  # where EPSG:3857's square world ends
_LAYER: dict[int | str, dict[str, Any]] = {
    **BAD,
    404: problem_spec("No such collection (layer), or no such feature"),
    422: problem_spec("An invalid collection name"),
    503: problem_spec("The layer store is unreachable; see Retry-After"),
}


def _crs(text: str | None, parameter: str) -> str:
    if text is None:
        return CRS84
    bracketed = text.startswith("[") and text.endswith("]")  # a safe CURIE, [EPSG:4326]
    uri = SHORT.get(text[1:-1]) if bracketed else SHORT.get(text, text)
    if uri not in CRSS:
        raise bad(parameter, f"{text[:120]!r} is not one this service gives; it gives {', '.join(CRSS)}")
    return uri


@cache
def _mercator(inverse: bool) -> Transformer:
    src, dst = ("EPSG:3857", "OGC:CRS84") if inverse else ("OGC:CRS84", "EPSG:3857")
    return Transformer.from_crs(src, dst, always_xy=True)


def _from_lonlat(crs: str) -> Callable[[NDArray[np.float64]], NDArray[np.float64]] | None:
    """Coordinates from lon/lat into ``crs``, in that CRS's axis order; None for CRS84 itself."""
    if crs == CRS84:
        return None
    if crs == EPSG_4326:
        return lambda xy: xy[:, ::-1]

    def mercator(xy: NDArray[np.float64]) -> NDArray[np.float64]:
        x, y = _mercator(False).transform(xy[:, 0], np.clip(xy[:, 1], -MERCATOR_LAT, MERCATOR_LAT))
        return np.column_stack([x, y])

    return mercator


# How bbox is ordered in each bbox-crs whose numbers, swapped, are still a place.
_ORDER = {
    CRS84: "minlon,minlat,maxlon,maxlat with bbox-crs CRS84 (the default)",
    EPSG_4326: "minlat,minlon,maxlat,maxlon with bbox-crs EPSG:4326, which orders latitude first",
}


def _bbox(text: str | None, crs: str) -> list[Box] | None:
    """The query's box as lon/lat boxes, from ``crs``'s own axis order: one, or two when its west
    edge is east of its east edge (a box across the antimeridian, OGC 17-069r4 7.15.3)."""
    if text is None:
        return None
    v = [float(p) for p in text.split(",")] if BBOX.fullmatch(text) else []
    if len(v) == 6:  # with heights: min x, min y, min z, max x, max y, max z
        v = [v[0], v[1], v[3], v[4]]
    if len(v) != 4 or not all(np.isfinite(v)):
        raise bad("bbox", f"{text[:80]!r} is not four numbers (or six, with heights)")
    if crs == EPSG_4326:
        v = [v[1], v[0], v[3], v[2]]
    elif crs == EPSG_3857:
        lim = 20037508.342789244
        if not all(-lim * 1.0001 <= c <= lim * 1.0001 for c in v):
            raise bad("bbox", f"{text[:80]!r} lies outside EPSG:3857's world, ±{lim:.0f} m")
        lon, lat = _mercator(True).transform([v[0], v[2]], [v[1], v[3]])
        v = [float(lon[0]), float(lat[0]), float(lon[1]), float(lat[1])]
    x0, y0, x1, y1 = v
    axes = "lat,lon" if crs == EPSG_4326 else "x,y"
    across = x0 > x1 and crs != EPSG_3857
    if not (-180 <= min(x0, x1) and max(x0, x1) <= 180 and -90 <= y0 <= y1 <= 90) or (x0 > x1 and not across):
        raise bad(
            "bbox", f"needs min before max for each axis ({axes}), inside -180..180 and -90..90 degrees"
        )
    if across:  # west of the antimeridian to 180, and from -180 on to the east edge
        return [(x0, y0, 180.0, y1), (-180.0, y0, x1, y1)]
    return [(x0, y0, x1, y1)]


def _collection(base: str, meta: LayerMeta) -> dict[str, Any]:
    here = f"{base}/collections/{meta.name}"
    credit = {"attribution": meta.attribution} if meta.attribution else {}
    return credit | {
        "id": meta.name,
        "title": meta.name,
        "description": f"Obstacle layer {meta.name!r}: {meta.features} features, {meta.vertices} vertices "
        f"(version {meta.version}, stored {meta.created})",
        "itemType": "feature",
        "extent": {"spatial": {"bbox": [meta.bbox], "crs": CRS84}},
        "crs": list(CRSS),
        "storageCrs": CRS84,
        "links": [
            {"rel": "self", "type": JSON, "href": here, "title": "this collection"},
            {"rel": "items", "type": GEOJSON, "href": f"{here}/items", "title": "its features"},
        ],
    }


@router.get(
    "",
    summary="The OGC API landing page",
    response_class=Response,
    responses=BAD,
    openapi_extra=params(F_ONLY),
)
async def landing(request: Request) -> Response:
    query(request, F_ONLY)
    base = base_url(request)
    root = base.removesuffix("/ogc")
    return answer(
        request,
        {
            "title": "STON route service",
            "description": "Obstacle layers as OGC API – Features collections, and the solvers as OGC API – "
            "Processes (also at /v1).",
            "links": [
                {"rel": "self", "type": JSON, "href": base, "title": "this page"},
                {
                    "rel": "service-desc",
                    "type": "application/vnd.oai.openapi+json;version=3.1",
                    "href": f"{root}/openapi.json",
                    "title": "the API definition",
                },
                {
                    "rel": "service-doc",
                    "type": "text/html",
                    "href": f"{root}/docs",
                    "title": "the API documentation",
                },
                {"rel": "conformance", "type": JSON, "href": f"{base}/conformance", "title": "conformance"},
                {"rel": "data", "type": JSON, "href": f"{base}/collections", "title": "the layers"},
                {
                    "rel": "http://www.opengis.net/def/rel/ogc/1.0/processes",
                    "type": JSON,
                    "href": f"{base}/processes",
                    "title": "the solvers, as processes",
                },
                {
                    "rel": "http://www.opengis.net/def/rel/ogc/1.0/job-list",
                    "type": JSON,
                    "href": f"{base}/jobs",
                    "title": "your jobs",
                },
                {"rel": "alternate", "type": HTML, "href": f"{base}?f=html", "title": "this page in HTML"},
            ],
        },
        "STON route service",
    )


@router.get(
    "/conformance",
    summary="The conformance classes this API implements",
    response_class=Response,
    responses=BAD,
    openapi_extra=params(F_ONLY),
)
async def conformance(request: Request) -> Response:
    query(request, F_ONLY)
    return answer(request, {"conformsTo": [*CONFORMANCE, *PROCESSES_CONFORMANCE]}, "Conformance")


def _layers(request: Request) -> Layers:
    return request.app.state.layers


@router.get(
    "/collections",
    summary="Every stored layer, as a collection",
    response_class=Response,
    responses={**BAD, 503: _LAYER[503]},
    openapi_extra=params(F_ONLY),
)
async def collections(request: Request) -> Response:
    query(request, F_ONLY)
    layers = _layers(request)
    metas = await anyio.to_thread.run_sync(layers.call, layers.store.list)
    base = base_url(request)
    return answer(
        request,
        {
            "title": "Collections",
            "description": "The stored obstacle layers",
            "links": [{"rel": "self", "type": JSON, "href": f"{base}/collections", "title": "the layers"}],
            "collections": [_collection(base, m) for m in metas],
            "crs": list(CRSS),
        },
        "Collections",
    )


@router.get(
    "/collections/{name}",
    summary="One layer, as a collection",
    response_class=Response,
    responses={**_LAYER, 304: {"description": "If-None-Match holds the version in force"}},
    openapi_extra=params(F_ONLY),
)
async def collection(request: Request, name: schemas.LayerName) -> Response:
    query(request, F_ONLY)
    layers = _layers(request)
    meta = await anyio.to_thread.run_sync(layers.call, _pages.meta_or_404, layers, name)
    tags = _conditional.parse(request.headers.get("if-none-match"))
    if _conditional.none_match(tags, meta):
        return Response(status_code=304, headers={"ETag": _conditional.etag(meta.version)})
    return answer(request, _collection(base_url(request), meta), name, ETag=_conditional.etag(meta.version))


def _encoder(crs: str) -> Callable[[Rows], list[bytes]]:
    move = _from_lonlat(crs)

    def encode(rows: Rows) -> list[bytes]:
        shapes = rows.shapes()
        if move is not None:
            shapes = shapely.transform(shapes, move)
        return [
            b'{"type":"Feature","id":%s,"geometry":%s,"properties":%s}' % (i, g.encode(), p)
            for i, g, p in zip(rows.feature_ids(), shapely.to_geojson(shapes), rows.props or [], strict=True)
        ]

    return encode


@router.get(
    "/collections/{name}/items",
    summary="A layer's features, a page at a time",
    response_class=Response,
    responses={
        **_LAYER,
        200: {"description": "A GeoJSON FeatureCollection", "content": {GEOJSON: {}}},
        409: problem_spec(
            "The layer was replaced twice while the page was read, or the version paged is gone"
        ),
        413: problem_spec("One feature alone is larger than a page"),
    },
    openapi_extra=params(ITEMS_PARAMS),
)
async def items(request: Request, name: schemas.LayerName) -> Response:
    """``limit`` (default 10, at most 10 000; more is taken as the most), ``bbox`` and
    ``bbox-crs``, ``crs``; ``datetime`` is accepted and matches every feature, as layers have no
    time.  ``after``/``before`` and ``version`` are what the ``next`` and ``prev`` links carry."""
    q = query(request, ITEMS_PARAMS)
    crs = _crs(q.get("crs"), "crs")
    boxes = _bbox(q.get("bbox"), _crs(q.get("bbox-crs"), "bbox-crs"))
    box = boxes[0] if boxes else None
    limit = min(whole_number(q, "limit", 1, MAX_ROW) or DEFAULT_LIMIT, _pages.MAX_FEATURES_LIMIT)
    after, before = whole_number(q, "after", -1, MAX_ROW), whole_number(q, "before", 0, MAX_ROW)
    if after is not None and before is not None:
        raise bad("before", "a page is either after a row or before one, not both")
    version = q.get("version")
    layers = _layers(request)
    base = base_url(request)

    def work() -> tuple[_pages.Page, LayerMeta]:
        meta = _pages.meta_or_404(layers, name)
        if version is not None and version != meta.version:
            meta = _pages.pinned(layers, meta, version)

        def read(meta: LayerMeta) -> tuple[_pages.Page, LayerMeta]:
            store = _pages.Either(layers.store, boxes) if boxes and len(boxes) > 1 else layers.store
            page = _pages.read(
                store, meta, box, after=after, before=before, limit=limit, encode=_encoder(crs)
            )
            return page, meta

        return layers.read_again(
            meta, read, fresh=lambda: _pages.meta_or_404(layers, name), pinned=version is not None
        )

    async with request.app.state.admission.slot():
        page, meta = await anyio.to_thread.run_sync(layers.call, work)
    here = f"{base}/collections/{name}/items"
    keep = {k: v for k, v in q.items() if k in ("bbox", "bbox-crs", "crs", "datetime", "f")}
    keep["limit"] = str(limit)

    def link(rel: str, **cursor: Any) -> dict[str, str]:
        query = urlencode({**keep, **cursor}, safe=",")
        return {"rel": rel, "type": GEOJSON, "href": f"{here}?{query}"}

    here_cursor = {"after": after} if after is not None else {"before": before} if before is not None else {}
    links = [link("self", **here_cursor)]
    backward = before is not None
    if (page.more if not backward else True) and page.last is not None:
        links.append(link("next", after=page.last, version=meta.version))
    if (page.more if backward else after is not None) and page.first is not None and page.first > 0:
        links.append(link("prev", before=page.first, version=meta.version))
    links.append({"rel": "collection", "type": JSON, "href": f"{base}/collections/{name}"})
    tail: dict[str, Any] = {"numberReturned": len(page.features), "links": links}
    order = _ORDER.get(_crs(q.get("bbox-crs"), "bbox-crs"))
    single = box is not None and boxes is not None and len(boxes) == 1
    hints = mistakes.swapped_bbox(box, _pages.extent(meta), name, order) if box and single and order else []
    if hints:
        tail["warnings"] = hints
    if box is None:
        tail["numberMatched"] = meta.features
    body = (
        b'{"type":"FeatureCollection","features":['
        + b",".join(page.features)
        + b"],"
        + orjson.dumps(tail)[1:]
    )
    headers = {"ETag": _conditional.etag(meta.version), "Content-Crs": f"<{crs}>"}
    if wants_html(request):
        return answer(request, {"title": f"{name}: features", **orjson.loads(body)}, name, **headers)
    return Response(body, media_type=GEOJSON, headers=headers)


@router.get(
    "/collections/{name}/items/{feature_id}",
    summary="One feature of a layer, by its id",
    response_class=Response,
    responses={
        **_LAYER,
        200: {"description": "A GeoJSON Feature", "content": {GEOJSON: {}}},
        409: problem_spec("The layer was replaced while the feature was read; retry"),
    },
    openapi_extra=params(FEATURE_PARAMS),
)
async def item(request: Request, name: schemas.LayerName, feature_id: str) -> Response:
    q = query(request, FEATURE_PARAMS)
    crs = _crs(q.get("crs"), "crs")
    layers = _layers(request)

    def work() -> tuple[bytes | None, LayerMeta]:
        meta = _pages.meta_or_404(layers, name)
        if len(feature_id) > MAX_ID_CHARS:
            return None, meta
        rows = layers.store.with_id(meta, feature_id)
        return (_encoder(crs)(rows)[0] if len(rows.fids) else None), meta

    body, meta = await anyio.to_thread.run_sync(layers.call, work)
    if body is None:
        raise problem(
            "Unknown feature",
            f"layer {name!r} has no feature with id {feature_id[:40]!r}: a feature's id is the one it was "
            "stored with, or its row when it had none, as its items say",
        )
    base = base_url(request)
    links = orjson.dumps(
        [
            {"rel": "self", "type": GEOJSON, "href": f"{base}/collections/{name}/items/{feature_id}"},
            {"rel": "collection", "type": JSON, "href": f"{base}/collections/{name}"},
        ]
    )
    return Response(
        body[:-1] + b',"links":' + links + b"}",
        media_type=GEOJSON,
        headers={"ETag": _conditional.etag(meta.version), "Content-Crs": f"<{crs}>"},
    )
