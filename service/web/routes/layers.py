"""``/v1/layers``: obstacle layers stored once and referenced by name.

Reads are open.  Writes need ``Authorization: Bearer <STON_ADMIN_TOKEN>``;
with no token configured they answer 403 and say how to enable them.
"""

from __future__ import annotations

import re
import threading
from typing import Any

import anyio
import orjson
import shapely
from fastapi import APIRouter, Query, Request
from starlette.responses import Response

from ...errors import PreconditionFailed
from ...geo import mistakes
from ...layers import LayerMeta, Layers, check_name
from ...layers.model import MAX_ATTRIBUTION, Attributed
from ...layers.store import MAX_ROW, Rows
from ...pipeline.imports import geojson_importer
from ...problems import Problem, from_service, problem
from ...settings import Settings
from .. import auth, schemas
from ..runner import GEOJSON, read_body, watched
from . import _conditional, _pages
from ._docs import problem_spec, ref, request_body

router = APIRouter(prefix="/layers", tags=["layers"])


def _layers(request: Request) -> Layers:
    return request.app.state.layers


def _authorise(request: Request) -> None:
    settings: Settings = request.app.state.settings
    if settings.admin_token is None:
        raise problem(
            "Layer writes disabled",
            "this server takes no layer writes: set STON_ADMIN_TOKEN on it, then send "
            "'Authorization: Bearer <token>'",
        )
    if not auth.is_admin(request):
        raise problem(
            "Unauthorised",
            "layer writes need 'Authorization: Bearer <token>' with the server's STON_ADMIN_TOKEN",
            headers={"WWW-Authenticate": 'Bearer realm="ston-layers"'},
        )


def _json(doc: Any, status: int = 200, etag: str | None = None, **headers: str) -> Response:
    if etag is not None:
        headers["ETag"] = f'"{etag}"'
    return Response(orjson.dumps(doc), status_code=status, media_type="application/json", headers=headers)


_READ: dict[int | str, dict[str, Any]] = {
    404: problem_spec("No such layer"),
    422: problem_spec("An invalid layer name or query parameter"),
    503: problem_spec("The layer store is unreachable; see Retry-After"),
}
_WRITE: dict[int | str, dict[str, Any]] = {
    **_READ,
    401: problem_spec("No or a wrong bearer token"),
    403: problem_spec("Layer writes are disabled: no STON_ADMIN_TOKEN is set"),
}
_META = {
    "description": "The layer's metadata",
    "content": {"application/json": {"schema": ref(schemas.Layer)}},
}


@router.put(
    "/{name}",
    summary="Create or replace a layer from a GeoJSON FeatureCollection",
    response_class=Response,
    responses={
        **_WRITE,
        200: _META,
        201: _META,
        400: problem_spec("Malformed JSON, or a malformed If-Match / If-None-Match"),
        408: problem_spec("The body did not arrive within STON_BODY_TIMEOUT_S"),
        412: problem_spec("If-Match names no version in force, or If-None-Match: * and the layer exists"),
        413: problem_spec("Body or layer larger than the limit"),
        415: problem_spec("Body not sent as application/json or application/geo+json"),
        422: problem_spec("Invalid features or layer name, with JSON pointers"),
        507: problem_spec("The layer store has no room left; the version in force is untouched"),
    },
    openapi_extra=request_body(schemas.LayerBody),
)
async def put_layer(
    request: Request,
    name: schemas.LayerName,
    attribution: str | None = Query(
        None,
        max_length=MAX_ATTRIBUTION,
        description="the data's credit line, plain text (e.g. © OpenStreetMap contributors, ODbL 1.0); "
        "kept with the layer and shown wherever it is drawn",
    ),
) -> Response:
    """The features are read a chunk at a time, repaired once, here (``make_valid``,
    duplicates merged), and stored in WGS 84 lon/lat with a spatial index.
    Readers see the old version or the new one, never a mix; writes of one
    layer wait for each other.  ``If-Match`` (a version, or ``*``) makes the
    write conditional on the version in force, and ``If-None-Match: *`` on
    there being none."""
    _authorise(request)
    check_name(name)
    match = _conditional.parse(request.headers.get("if-match"))
    none = _conditional.parse(request.headers.get("if-none-match"))
    settings: Settings = request.app.state.settings
    layers = _layers(request)
    box = [await read_body(request, settings.max_layer_body_bytes)]
    gone = threading.Event()

    def work() -> tuple[LayerMeta, bool]:
        if none is not None:
            current = layers.current(name)
            if _conditional.none_match(none, current):
                assert current is not None
                raise from_service(
                    PreconditionFailed(
                        f"layer {name!r} exists, and If-None-Match says it must not", current.version
                    )
                )
        source = Attributed(
            geojson_importer(box.pop(), settings.max_layer_features, gone.is_set), attribution or ""
        )
        return layers.call(layers.store.put, name, source, if_match=_conditional.strong(match))

    async with request.app.state.admission.slot():
        meta, created = await watched(request, gone, work)
    # The version's navigation mesh is begun now, in the background (loaded instead when another
    # worker stored it), so that the first plan through the layer finds it ready or nearly so.
    if settings.mesh_on_write:
        layers.meshes.get(meta)
    return _json(meta.doc(), 201 if created else 200, meta.version, Location=f"/v1/layers/{name}")


@router.get("", summary="The stored layers", responses={503: _READ[503]})
async def list_layers(request: Request) -> Response:
    layers = _layers(request)
    metas = await anyio.to_thread.run_sync(layers.call, layers.store.list)
    return _json({"layers": [m.doc() for m in metas]})


@router.get(
    "/{name}",
    summary="A layer's metadata; its version is also the ETag",
    response_class=Response,
    responses={**_READ, 200: _META, 304: {"description": "If-None-Match holds the version in force"}},
)
async def get_layer(request: Request, name: schemas.LayerName) -> Response:
    layers = _layers(request)
    tags = _conditional.parse(request.headers.get("if-none-match"))
    meta = await anyio.to_thread.run_sync(_pages.meta_or_404, layers, name)
    if _conditional.none_match(tags, meta):
        return Response(status_code=304, headers={"ETag": _conditional.etag(meta.version)})
    return _json(meta.doc(), etag=meta.version)


_V1_ORDER = "minlon,minlat,maxlon,maxlat in WGS 84 degrees"


_BBOX = re.compile(schemas.BBOX_PATTERN)


def _bbox(text: str | None, meta: LayerMeta) -> tuple[float, float, float, float] | None:
    """The query's lon/lat box, or None for the whole layer (no spatial filter at all)."""
    if text is None:
        return None

    def bad(message: str) -> Problem:
        return problem(
            "Invalid request", f"bbox: {message}", errors=[{"parameter": "bbox", "message": message}]
        )

    if not _BBOX.match(text):
        raise bad(f"{text[:80]!r} is not four numbers minlon,minlat,maxlon,maxlat")
    v = [float(p) for p in text.split(",")]
    if not all(abs(x) < float("inf") for x in v):
        raise bad(f"{text[:80]!r} is not four numbers minlon,minlat,maxlon,maxlat")
    if not (-180 <= v[0] <= v[2] <= 180 and -90 <= v[1] <= v[3] <= 90):
        raise bad("needs -180 <= minlon <= maxlon <= 180 and -90 <= minlat <= maxlat <= 90 (WGS 84 degrees)")
    return v[0], v[1], v[2], v[3]


@router.get(
    "/{name}/features",
    summary="The layer's features in a lon/lat box, as GeoJSON, a page at a time",
    response_class=Response,
    responses={
        **_READ,
        200: {
            "description": "A FeatureCollection in WGS 84 lon/lat, with a next link",
            "content": {GEOJSON: {}},
        },
        409: problem_spec("The layer was replaced twice while the page was read; retry"),
        413: problem_spec("One feature alone is larger than a page"),
    },
)
async def layer_features(
    request: Request,
    name: schemas.LayerName,
    bbox: str | None = Query(
        None,
        description="minlon,minlat,maxlon,maxlat in WGS 84 degrees; the whole layer if absent",
        json_schema_extra={"pattern": schemas.BBOX_PATTERN},
    ),
    limit: int = Query(1000, ge=1, le=_pages.MAX_FEATURES_LIMIT, description="at most this many features"),
    after: int | None = Query(
        None, ge=-1, le=MAX_ROW, description="the page after this row: what a next link gives"
    ),
    version: str | None = Query(None, max_length=64, description="the version a next link pages through"),
) -> Response:
    """Pages hold at most ``limit`` features, 200 000 vertices (counted from the
    index before any geometry is read) and about 4 MiB of GeoJSON; a ``next``
    link gives the page after, of the same version (409 once it is gone)."""
    layers = _layers(request)

    def work() -> tuple[bytes, str]:
        meta = _pages.meta_or_404(layers, name)
        box = _bbox(bbox, meta)
        if version is not None and version != meta.version:
            meta = _pages.pinned(layers, meta, version)

        def read(meta: LayerMeta) -> tuple[bytes, str]:
            hints = mistakes.swapped_bbox(box, _pages.extent(meta), name, _V1_ORDER) if box else []
            return _page(layers.store, meta, box, after, limit, bbox, hints), meta.version

        return layers.read_again(
            meta, read, fresh=lambda: _pages.meta_or_404(layers, name), pinned=version is not None
        )

    async with request.app.state.admission.slot():
        body, v = await anyio.to_thread.run_sync(layers.call, work)
    return Response(body, media_type=GEOJSON, headers={"ETag": _conditional.etag(v)})


def _encode(rows: Rows) -> list[bytes]:
    """The /v1 form of a feature: its own id as stored, or else its row."""
    return [
        b'{"type":"Feature","id":%s,"geometry":%s,"properties":%s}' % (i, g.encode(), p)
        for i, g, p in zip(
            rows.feature_ids(), shapely.to_geojson(rows.shapes()), rows.props or [], strict=True
        )
    ]


def _page(
    store: Any,
    meta: LayerMeta,
    box: tuple[float, float, float, float] | None,
    after: int | None,
    limit: int,
    bbox: str | None,
    warnings: list[str],
) -> bytes:
    page = _pages.read(store, meta, box, after=after, before=None, limit=limit, encode=_encode)
    links = []
    if page.more and page.last is not None:
        q = f"after={page.last}&limit={limit}&version={meta.version}" + (f"&bbox={bbox}" if bbox else "")
        links.append({"rel": "next", "type": GEOJSON, "href": f"/v1/layers/{meta.name}/features?{q}"})
    tail = orjson.dumps(
        {
            "layer": {"name": meta.name, "version": meta.version},
            "numberReturned": len(page.features),
            "truncated": page.more,
            "links": links,
        }
        | ({"warnings": warnings} if warnings else {})
    )
    return b'{"type":"FeatureCollection","features":[' + b",".join(page.features) + b"]," + tail[1:]


@router.delete(
    "/{name}",
    summary="Remove a layer",
    status_code=204,
    response_class=Response,
    responses=_WRITE,
)
async def delete_layer(request: Request, name: schemas.LayerName) -> Response:
    """``If-Match`` (a version, or ``*``) makes the removal conditional on the version in force."""
    _authorise(request)
    check_name(name)
    match = _conditional.strong(_conditional.parse(request.headers.get("if-match")))
    layers = _layers(request)
    gone = await anyio.to_thread.run_sync(lambda: layers.call(layers.store.delete, name, if_match=match))
    if not gone:
        raise problem("Unknown layer", f"no layer named {name!r} is stored")
    return Response(status_code=204)
