"""``/v1/layers``: obstacle layers stored once and referenced by name.

Reads are open.  Writes need ``Authorization: Bearer <STON_ADMIN_TOKEN>``;
with no token configured they answer 403 and say how to enable them.
"""

from __future__ import annotations

import hmac
from typing import Any

import anyio
import orjson
import shapely
from fastapi import APIRouter, Query, Request
from starlette.responses import Response

from .. import schemas
from ..body import parse_json
from ..layers import LayerMeta, Layers, check_name
from ..layers.imports import from_geojson
from ..problems import Problem
from ..runner import GEOJSON, read_body
from ..settings import Settings
from ._docs import problem, ref, request_body

router = APIRouter(prefix="/layers", tags=["layers"])

MAX_FEATURES_LIMIT = 10_000


def _layers(request: Request) -> Layers:
    return request.app.state.layers


def _authorise(request: Request) -> None:
    settings: Settings = request.app.state.settings
    if settings.admin_token is None:
        raise Problem(
            403,
            "Layer writes disabled",
            "this server takes no layer writes: set STON_ADMIN_TOKEN on it, then send "
            "'Authorization: Bearer <token>'",
        )
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    expected = settings.admin_token.get_secret_value().encode()
    if scheme.lower() != "bearer" or not hmac.compare_digest(token.strip().encode(), expected):
        raise Problem(
            401,
            "Unauthorised",
            "layer writes need 'Authorization: Bearer <token>' with the server's STON_ADMIN_TOKEN",
            headers={"WWW-Authenticate": 'Bearer realm="ston-layers"'},
        )


def _json(doc: Any, status: int = 200, etag: str | None = None, **headers: str) -> Response:
    if etag is not None:
        headers["ETag"] = f'"{etag}"'
    return Response(orjson.dumps(doc), status_code=status, media_type="application/json", headers=headers)


def _meta_or_404(layers: Layers, name: str) -> LayerMeta:
    check_name(name)
    meta = layers.current(name)
    if meta is None:
        raise Problem(404, "Unknown layer", f"no layer named {name!r} is stored")
    return meta


_READ: dict[int | str, dict[str, Any]] = {
    404: problem("No such layer"),
    422: problem("An invalid layer name or query parameter"),
    503: problem("The layer store is unreachable; see Retry-After"),
}
_WRITE: dict[int | str, dict[str, Any]] = {
    **_READ,
    401: problem("No or a wrong bearer token"),
    403: problem("Layer writes are disabled: no STON_ADMIN_TOKEN is set"),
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
        400: problem("Malformed JSON"),
        408: problem("The body did not arrive within STON_BODY_TIMEOUT_S"),
        413: problem("Body or layer larger than the limit"),
        415: problem("Body not sent as application/json or application/geo+json"),
        422: problem("Invalid features or layer name, with JSON pointers"),
    },
    openapi_extra=request_body(schemas.LayerBody),
)
async def put_layer(request: Request, name: str) -> Response:
    """The features are repaired once, here (``make_valid``, duplicates merged),
    and stored in WGS 84 lon/lat with a spatial index.  Readers see the old
    version or the new one, never a mix."""
    _authorise(request)
    check_name(name)
    settings: Settings = request.app.state.settings
    layers = _layers(request)
    box = [await read_body(request, settings.max_layer_body_bytes)]
    request.app.state.admission.enter(settings.max_in_flight)
    try:

        def work() -> tuple[LayerMeta, bool]:
            prepared = from_geojson(parse_json(box.pop()), settings.max_layer_features)
            return layers.call(layers.store.put, name, prepared)

        meta, created = await anyio.to_thread.run_sync(work)
    finally:
        request.app.state.admission.leave()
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
async def get_layer(request: Request, name: str) -> Response:
    layers = _layers(request)
    meta = await anyio.to_thread.run_sync(_meta_or_404, layers, name)
    if request.headers.get("if-none-match", "").strip() in (f'"{meta.version}"', meta.version):
        return Response(status_code=304, headers={"ETag": f'"{meta.version}"'})
    return _json(meta.doc(), etag=meta.version)


def _bbox(text: str | None, meta: LayerMeta) -> tuple[float, float, float, float]:
    if text is None:
        x0, y0, x1, y1 = meta.bbox
        return x0, y0, x1, y1

    def bad(message: str) -> Problem:
        return Problem(
            422, "Invalid request", f"bbox: {message}", errors=[{"parameter": "bbox", "message": message}]
        )

    parts = text.split(",")
    try:
        v = [float(p) for p in parts]
    except ValueError:
        raise bad(f"{text[:80]!r} is not four numbers minlon,minlat,maxlon,maxlat") from None
    if len(v) != 4 or not all(abs(x) < float("inf") for x in v):
        raise bad(f"{text[:80]!r} is not four numbers minlon,minlat,maxlon,maxlat")
    if not (-180 <= v[0] <= v[2] <= 180 and -90 <= v[1] <= v[3] <= 90):
        raise bad("needs -180 <= minlon <= maxlon <= 180 and -90 <= minlat <= maxlat <= 90 (WGS 84 degrees)")
    return v[0], v[1], v[2], v[3]


@router.get(
    "/{name}/features",
    summary="The layer's features in a lon/lat box, as GeoJSON",
    response_class=Response,
    responses={
        **_READ,
        200: {"description": "A FeatureCollection in WGS 84 lon/lat", "content": {GEOJSON: {}}},
    },
)
async def layer_features(
    request: Request,
    name: str,
    bbox: str | None = Query(
        None, description="minlon,minlat,maxlon,maxlat in WGS 84 degrees; the whole layer if absent"
    ),
    limit: int = Query(1000, ge=1, le=MAX_FEATURES_LIMIT, description="at most this many features"),
) -> Response:
    layers = _layers(request)

    def work() -> dict[str, Any]:
        meta = _meta_or_404(layers, name)
        box = _bbox(bbox, meta)
        rows = layers.call(layers.store.rows, meta, box, props=True, limit=limit + 1)
        more = len(rows.fids) > limit
        geoms = rows.shapes()[:limit]
        feats = [
            {
                "type": "Feature",
                "id": orjson.loads(i) if i != b"null" else int(fid),
                "geometry": orjson.loads(g),
                "properties": orjson.loads(p),
            }
            for fid, i, g, p in zip(
                rows.fids[:limit],
                rows.ids,
                shapely.to_geojson(geoms) if len(geoms) else [],
                rows.props or [],
                strict=False,
            )
        ]
        return {
            "type": "FeatureCollection",
            "features": feats,
            "layer": {"name": meta.name, "version": meta.version},
            "numberReturned": len(feats),
            "truncated": more,
        }

    doc = await anyio.to_thread.run_sync(work)
    return Response(orjson.dumps(doc), media_type=GEOJSON, headers={"ETag": f'"{doc["layer"]["version"]}"'})


@router.delete(
    "/{name}",
    summary="Remove a layer",
    status_code=204,
    response_class=Response,
    responses=_WRITE,
)
async def delete_layer(request: Request, name: str) -> Response:
    _authorise(request)
    check_name(name)
    layers = _layers(request)
    gone = await anyio.to_thread.run_sync(layers.call, layers.store.delete, name)
    if not gone:
        raise Problem(404, "Unknown layer", f"no layer named {name!r} is stored")
    return Response(status_code=204)
