"""``/v1/layers`` and layer references in requests, against both stores."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
import shapely

from ._city import feature_collection, houses
from .conftest import TOKEN

AUTH = {"Authorization": f"Bearer {TOKEN}"}


def _route(n_side: int = 20) -> dict:
    """Along the street between house rows 2 and 3, round the east end of row 2,
    and back along the street below, wavering within each street."""
    east, mid = 13.4 + n_side * 1e-4 + 1e-4, 13.4 + n_side * 1e-4 / 2
    return {
        "type": "LineString",
        "coordinates": [
            [13.3999, 52.50052],
            [mid, 52.50058],
            [east, 52.50052],
            [east, 52.50038],
            [mid, 52.50032],
        ],
    }


def _put(client, name, fc, **kw):
    return client.put(
        f"/v1/layers/{name}",
        content=orjson.dumps(fc),
        headers={**AUTH, "Content-Type": "application/json"},
        **kw,
    )


def test_layer_lifecycle(make_app):
    c = make_app()
    fc = feature_collection(houses(8))
    r = _put(c, "city", fc)
    assert r.status_code == 201, r.text
    meta = r.json()
    assert r.headers["etag"] == f'"{meta["version"]}"' and r.headers["location"] == "/v1/layers/city"
    assert meta["features"] == 64 and meta["store"] == make_app.kind
    assert _put(c, "city", fc).status_code == 200
    got = c.get("/v1/layers/city")
    assert got.status_code == 200 and got.json() == meta
    assert c.get("/v1/layers/city", headers={"If-None-Match": got.headers["etag"]}).status_code == 304
    assert [m["name"] for m in c.get("/v1/layers").json()["layers"]] == ["city"]
    assert c.delete("/v1/layers/city", headers=AUTH).status_code == 204
    assert c.get("/v1/layers/city").status_code == 404
    assert c.delete("/v1/layers/city", headers=AUTH).status_code == 404


def test_a_layer_keeps_the_attribution_it_was_stored_with(make_app):
    c = make_app()
    fc = feature_collection(houses(3))
    plain = _put(c, "city", fc).json()
    assert plain["attribution"] == ""
    credit = "© Stadt Zürich, CC BY 4.0"
    r = c.put(
        "/v1/layers/city",
        params={"attribution": credit},
        content=orjson.dumps(fc),
        headers={**AUTH, "Content-Type": "application/json"},
    )
    assert r.status_code == 200, r.text
    meta = r.json()
    # The same features with a credit line are a new version: readers see which they read.
    assert meta["attribution"] == credit and meta["version"] != plain["version"]
    assert c.get("/v1/layers/city").json()["attribution"] == credit
    assert c.get("/ogc/collections/city").json()["attribution"] == credit
    too_long = c.put(
        "/v1/layers/city",
        params={"attribution": "x" * 501},
        content=orjson.dumps(fc),
        headers={**AUTH, "Content-Type": "application/json"},
    )
    assert too_long.status_code == 422 and "attribution" in too_long.text


def test_features_in_view(make_app):
    c = make_app()
    p = houses(10)
    _put(c, "city", feature_collection(p))
    box = (13.4003, 52.5005, 13.4006, 52.5011)
    r = c.get("/v1/layers/city/features", params={"bbox": ",".join(map(str, box))})
    assert r.status_code == 200 and r.headers["content-type"] == "application/geo+json"
    doc = r.json()
    expect = {p.ids[k] for k in np.nonzero(shapely.intersects(p.geoms, shapely.box(*box)))[0]}
    assert {f["id"] for f in doc["features"]} == expect and not doc["truncated"]
    assert doc["features"][0]["properties"]["tag"] == "h"
    few = c.get("/v1/layers/city/features", params={"limit": 3}).json()
    assert few["numberReturned"] == 3 and few["truncated"]
    for bad in ("1,2,3", "a,b,c,d", "13.5,52,13.4,53", "0,0,0,91", "nan,0,1,1"):
        r = c.get("/v1/layers/city/features", params={"bbox": bad})
        assert r.status_code == 422, bad
        assert r.json()["errors"][0]["parameter"] == "bbox"


def test_writes_need_the_token(make_app):
    c = make_app()
    fc = feature_collection(houses(2))
    r = c.put("/v1/layers/city", json=fc)
    assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer")
    assert c.put("/v1/layers/city", json=fc, headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert c.delete("/v1/layers/city", headers={"Authorization": "Basic x"}).status_code == 401
    assert c.get("/v1/layers/city").status_code == 404  # nothing was written
    off = make_app(admin_token=None)
    r = off.put("/v1/layers/city", json=fc, headers=AUTH)
    assert r.status_code == 403 and "STON_ADMIN_TOKEN" in r.json()["detail"]


@pytest.mark.parametrize("blank", ["", "   ", "\t\n"])
def test_an_empty_token_is_no_token(make_app, blank, caplog):
    """A blank STON_ADMIN_TOKEN (compose's ``${STON_ADMIN_TOKEN:-}`` when unset)
    must not make an empty bearer token the key to writes."""
    with caplog.at_level("WARNING", logger="ston.error"):
        c = make_app(admin_token=blank)
    assert any("STON_ADMIN_TOKEN is set but empty" in r.getMessage() for r in caplog.records)
    fc = feature_collection(houses(2))
    for auth in ("Bearer", "Bearer ", f"Bearer {blank}", "bearer  "):
        r = c.put("/v1/layers/city", json=fc, headers={"Authorization": auth})
        assert r.status_code == 403, (auth, r.text)
        assert c.delete("/v1/layers/city", headers={"Authorization": auth}).status_code == 403
    assert c.get("/v1/layers/city").status_code == 404


def test_compose_will_not_start_without_a_token():
    import yaml

    from tests.deploy.test_manifests import DOCKER

    env = yaml.safe_load((DOCKER / "compose.yaml").read_text())["services"]["ston"]["environment"]
    assert env["STON_ADMIN_TOKEN"].startswith("${STON_ADMIN_TOKEN:?")


@pytest.mark.parametrize("name", ["City", "-x", "_x", "a" * 65, "a.b", "a b", "é"])
def test_bad_names_are_refused(make_app, name):
    c = make_app()
    for r in (
        c.put(f"/v1/layers/{name}", json=feature_collection(houses(2)), headers=AUTH),
        c.get(f"/v1/layers/{name}"),
        c.delete(f"/v1/layers/{name}", headers=AUTH),
    ):
        assert r.status_code == 422, r.text
        assert r.json()["errors"][0]["parameter"] == "name"


@pytest.mark.parametrize("path", ["..", "a%2Fb", "..%2F..%2Fetc"])
def test_names_never_reach_a_path(make_app, path):
    c = make_app()
    r = c.put(f"/v1/layers/{path}", json=feature_collection(houses(2)), headers=AUTH)
    assert r.status_code in (404, 405, 422), r.text
    assert c.get("/v1/layers").json()["layers"] == []


def test_import_repairs_and_refusals(make_app):
    c = make_app()
    bowtie = {
        "type": "Polygon",
        "coordinates": [[[13.4, 52.5], [13.401, 52.501], [13.401, 52.5], [13.4, 52.501], [13.4, 52.5]]],
    }
    square = {
        "type": "Polygon",
        "coordinates": [[[13.41, 52.5], [13.411, 52.5], [13.411, 52.501], [13.41, 52.5]]],
    }
    same = {
        "type": "Polygon",
        "coordinates": [[[13.411, 52.5], [13.411, 52.501], [13.41, 52.5], [13.411, 52.5]]],
    }
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "id": "bow", "properties": {}, "geometry": bowtie},
            {"type": "Feature", "id": "sq", "properties": None, "geometry": square},
            {"type": "Feature", "id": "sq-again", "properties": {}, "geometry": same},
            {"type": "Feature", "properties": {}, "geometry": None},
        ],
    }
    meta = _put(c, "fixed", fc).json()
    assert meta["features"] == 2
    assert meta["repairs"]["made_valid"] == 1 and meta["repairs"]["made_valid_features"] == ["bow"]
    assert meta["repairs"]["duplicates_merged"] == 1 and meta["repairs"]["duplicate_features"] == ["sq-again"]
    assert meta["repairs"]["empty_dropped"] == 1
    fc["features"][1]["geometry"]["coordinates"][0][1] = [213.0, 52.5]
    r = _put(c, "fixed", fc)
    assert (
        r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/features/1/geometry/coordinates/0/1/0"
    )
    assert c.get("/v1/layers/fixed").json()["version"] == meta["version"]  # the refused PUT changed nothing
    utm = {**feature_collection(houses(2)), "crs": "EPSG:4326"}
    assert _put(c, "ok", utm).status_code == 201
    big = make_app(max_layer_features=3)
    r = _put(big, "big", feature_collection(houses(2)))
    assert r.status_code == 413 and "3" in r.json()["detail"]


def test_a_projected_layer_is_stored_in_lon_lat(make_app):
    from pyproj import Transformer

    c = make_app()
    p = houses(3)
    fc = feature_collection(p)
    t = Transformer.from_crs(4326, 25833, always_xy=True)
    for f in fc["features"]:
        ring = np.array(f["geometry"]["coordinates"][0])
        f["geometry"]["coordinates"] = [np.column_stack(t.transform(ring[:, 0], ring[:, 1])).tolist()]
    fc["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::25833"}}
    meta = _put(c, "utm", fc).json()
    assert meta["bbox"] == pytest.approx([13.4, 52.5, 13.4003, 52.5005], abs=1e-9)


def _near(p, route, metres):
    """The features within about ``metres`` of the route's convex hull."""
    hull = shapely.MultiPoint(route["coordinates"]).convex_hull.buffer(
        metres / 111_320 / np.cos(np.radians(52.5))
    )
    return np.nonzero(shapely.intersects(p.geoms, hull))[0]


def _subset(p, keep):
    return feature_collection(type(p)(p.geoms[keep], [p.ids[k] for k in keep], [p.props[k] for k in keep]))


def test_a_layer_reference_answers_as_its_features_inline(make_app):
    c = make_app()
    p = houses(20)
    _put(c, "city", feature_collection(p))
    route = _route()
    keep = _near(p, route, 0)
    inline = _subset(p, keep)
    a = c.post("/v1/tighten", json={"route": route, "obstacles": {"layer": "city"}})
    b = c.post("/v1/tighten", json={"route": route, "obstacles": inline})
    assert a.status_code == b.status_code == 200, (a.text, b.text)
    pa, pb = a.json()["properties"], b.json()["properties"]
    assert pa["length_m"] == pytest.approx(pb["length_m"], rel=1e-9)
    assert pa["length_m"] < pa["input_length_m"]
    fetched = pa["diagnostics"]["layers"][0]
    assert fetched["name"] == "city" and fetched["store"] == make_app.kind
    # Those meeting the hull, and none much farther than the margin of a metre or so.
    assert len(keep) <= fetched["features_fetched"] <= len(_near(p, route, 3)) < len(p)
    assert fetched["version"] == c.get("/v1/layers/city").json()["version"]
    again = c.post("/v1/tighten", json={"route": route, "obstacles": {"layer": "city"}}).json()
    cached = again["properties"]["diagnostics"]["layers"][0]
    assert cached["tiles_cached"] == cached["tiles"] > 0
    assert again["properties"]["length_m"] == pa["length_m"]
    # The same answer, bit for bit, as the same features sent inline.
    assert a.json()["geometry"] == b.json()["geometry"]


def test_vertices_are_taken_once_per_cached_tile(make_app, monkeypatch):
    """A cached tile holds its features' coordinate arrays: a request over
    cached tiles splits no geometry into vertices again."""
    from service.layers import cache

    calls = []
    real = cache.feature_parts
    monkeypatch.setattr(cache, "feature_parts", lambda g: calls.append(len(g)) or real(g))
    c = make_app()
    _put(c, "city", feature_collection(houses(20)))
    body = {"route": _route(), "obstacles": {"layer": "city"}}
    first = c.post("/v1/tighten", json=body)
    assert first.status_code == 200 and calls, first.text
    # The PUT began the layer's mesh, whose build warms the other tiles in its own thread before
    # it is ready: counted only once that is over, the calls are the requests' own.
    layers = c.app.state.layers
    layers.meshes.get(layers.store.meta("city"), wait=120)
    calls.clear()
    for _ in range(3):
        assert c.post("/v1/tighten", json=body).json()["geometry"] == first.json()["geometry"]
    assert calls == []


def test_mixed_obstacles_and_messages_name_the_layer_feature(make_app):
    c = make_app()
    p = houses(20)
    _put(c, "city", feature_collection(p))
    route = _route()
    extra = {"type": "Point", "coordinates": [13.401, 52.50045]}
    r = c.post("/v1/smooth", json={"route": route, "obstacles": [extra, {"layer": "city"}]})
    assert r.status_code == 200, r.text
    # A route straight through a house: the message names the house by its
    # row and id, in the layer, and points at the reference.
    through = {"type": "LineString", "coordinates": [[13.40005, 52.4999], [13.40005, 52.50005]]}
    r = c.post("/v1/tighten", json={"route": through, "obstacles": [extra, {"layer": "city"}]})
    assert r.status_code == 422
    doc = r.json()
    assert doc["errors"][0]["pointer"] == "/obstacles/1"
    assert "feature 'h0' of layer 'city'" in doc["detail"]


def test_reference_errors(make_app):
    c = make_app()
    _put(c, "city", feature_collection(houses(4)))
    route = _route(4)
    version = c.get("/v1/layers/city").json()["version"]

    def post(obstacles):
        return c.post("/v1/tighten", json={"route": route, "obstacles": obstacles})

    assert post({"layer": "city", "version": version}).status_code == 200
    r = post({"layer": "city", "version": "0" * 16})
    assert r.status_code == 409 and version in r.json()["detail"]
    r = post({"layer": "nowhere"})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/obstacles/layer"
    r = post([{"type": "Point", "coordinates": [0, 0]}, {"layer": "Bad Name"}])
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/obstacles/1/layer"
    r = post({"layer": "city", "colour": "red"})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/obstacles/colour"
    assert post([]).status_code == 422
    assert post([{"layer": "city"}] * 17).status_code == 422


def test_a_put_is_seen_by_every_worker_at_once(make_app):
    """Two workers (two apps, each with its own cache) on one store: after a
    PUT has answered on one, the other never serves the old version."""
    a, b = make_app(), make_app()
    _put(a, "city", feature_collection(houses(20)))
    route = _route()
    first = b.post("/v1/tighten", json={"route": route, "obstacles": {"layer": "city"}}).json()
    v1 = first["properties"]["diagnostics"]["layers"][0]["version"]
    # The new version has lost the east half of row 2, which the route rounds.
    all_ = houses(20)
    x0, y0 = shapely.bounds(all_.geoms)[:, 0], shapely.bounds(all_.geoms)[:, 1]
    keep = np.nonzero(~((np.round((y0 - 52.5) / 1e-4) == 4) & (x0 >= 13.401)))[0]
    v2 = _put(a, "city", _subset(all_, keep)).json()["version"]
    second = b.post("/v1/tighten", json={"route": route, "obstacles": {"layer": "city"}}).json()
    used = second["properties"]["diagnostics"]["layers"][0]
    assert used["version"] == v2 != v1
    assert used["features_fetched"] < first["properties"]["diagnostics"]["layers"][0]["features_fetched"]


def test_readyz_names_the_store(make_app):
    r = make_app().get("/readyz")
    assert r.status_code == 200
    assert r.json()["layers"] == {"store": make_app.kind, "ok": True, "detail": None}


def test_store_down_gives_503_while_inline_requests_go_on(request, tmp_path):
    from fastapi.testclient import TestClient

    from service.settings import Settings
    from service.web.app import create_app

    cluster = request.getfixturevalue("postgres")
    with TestClient(
        create_app(Settings(data_dir=str(tmp_path), database_url=cluster.url, admin_token=TOKEN))
    ) as c:
        _put(c, "down", feature_collection(houses(4)))
        route = _route(4)
        inline = feature_collection(houses(4))
        cluster.stop()
        try:
            r = c.post("/v1/tighten", json={"route": route, "obstacles": {"layer": "down"}})
            assert r.status_code == 503 and r.headers["retry-after"] == "5"
            assert r.headers["content-type"] == "application/problem+json"
            assert "unreachable" in r.json()["detail"]
            assert c.get("/v1/layers/down").status_code == 503
            ok = c.post("/v1/tighten", json={"route": route, "obstacles": inline})
            assert ok.status_code == 200
            ready = c.get("/readyz").json()
            assert ready["status"] == "degraded" and ready["layers"]["ok"] is False
        finally:
            cluster.start()
        r = c.post("/v1/tighten", json={"route": route, "obstacles": {"layer": "down"}})
        assert r.status_code == 200, r.text
        assert c.get("/readyz").json()["status"] == "ready"


def test_smooth_fetches_what_its_clearance_can_reach(make_app):
    """A house beyond the route's hull but within the clearance of it is fetched."""
    c = make_app()
    _put(c, "city", feature_collection(houses(20)))
    route = _route()

    def fetched(clearance):
        body = {"route": route, "obstacles": {"layer": "city"}, "options": {"clearance_m": clearance}}
        r = c.post("/v1/smooth", json=body)
        assert r.status_code in (200, 422), r.text
        if r.status_code == 422:  # a street narrower than twice the clearance: the answer is a gap
            return None
        return r.json()["properties"]["diagnostics"]["layers"][0]["features_fetched"]

    # Rows 1 and 3 face the route's streets across 2 m or more of roadway.
    assert fetched(0.5) < fetched(3.0)


def test_a_layer_named_twice_is_fetched_once(make_app):
    c = make_app()
    _put(c, "city", feature_collection(houses(20)))
    once = c.post("/v1/tighten", json={"route": _route(), "obstacles": {"layer": "city"}}).json()
    twice = c.post(
        "/v1/tighten", json={"route": _route(), "obstacles": [{"layer": "city"}, {"layer": "city"}]}
    )
    assert twice.status_code == 200, twice.text
    doc = twice.json()
    assert len(doc["properties"]["diagnostics"]["layers"]) == 1
    assert doc["geometry"] == once["geometry"]


def test_lonlat_rounded_past_an_edge_goes_onto_it(make_app):
    c = make_app()
    # As GDAL writes Natural Earth's Fiji and Russia: 7 pm past the antimeridian.
    ring = [
        [179.5, -17.0],
        [180.00000000000006, -17.0],
        [180.00000000000006, -16.5],
        [179.5, -16.5],
        [179.5, -17.0],
    ]
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]}, "properties": {}}
        ],
    }
    r = _put(c, "fiji", fc)
    assert r.status_code == 201, r.text
    assert r.json()["bbox"][2] == 180.0
    stored = c.get("/v1/layers/fiji/features").json()["features"][0]["geometry"]["coordinates"][0]
    assert max(x for x, _ in stored) == 180.0
    # Past it by more than a rounding is the mistake it was.
    ring[1][0] = ring[2][0] = 180.001
    r = _put(c, "fiji", fc)
    assert r.status_code == 422 and "longitude 180.001" in r.text
    assert r.json()["errors"][0]["pointer"] == "/features/0/geometry/coordinates/0/1/0"


def test_a_coastline_layer_serves_an_ocean_route_across_the_antimeridian(make_app):
    # Natural Earth's countries stored as a layer; off Tokyo to off Washington state, across 180.
    import pyogrio.raw

    from .. import datasets

    _, _, wkb, _ = pyogrio.raw.read(datasets.path("naturalearth"))
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": orjson.loads(shapely.to_geojson(g))}
            for g in shapely.from_wkb(wkb)
        ],
    }
    c = make_app(max_body_bytes=64 * 2**20)
    assert _put(c, "land", fc).status_code == 201
    route = {
        "type": "LineString",
        "coordinates": [[141.0, 34.5], [165.0, 42.0], [-170.0, 47.0], [-145.0, 48.0], [-125.5, 47.5]],
    }
    by_layer = c.post("/v1/tighten", json={"route": route, "obstacles": {"layer": "land"}})
    inline = c.post("/v1/tighten", json={"route": route, "obstacles": fc})
    assert by_layer.status_code == 200, by_layer.text
    a, b = by_layer.json(), inline.json()
    assert a["properties"]["diagnostics"]["working_crs"].startswith("+proj=gnom")
    assert a["geometry"]["type"] == "MultiLineString"  # cut where the geodesic crosses 180
    assert a["properties"]["length_m"] == pytest.approx(b["properties"]["length_m"], abs=1e-6)
    assert a["properties"]["diagnostics"]["layers"][0]["features_fetched"] > 0


def test_a_paging_cursor_past_every_row_is_refused_not_a_500(make_app):
    """A cursor of 2^63 - 1 (one past it would overflow the stores' 64-bit integers) gets a 4xx
    that names it, on the layer's features and on its OGC items alike; one within range pages."""
    c = make_app()
    assert _put(c, "city", feature_collection(houses(3))).status_code == 201
    big = str(2**63 - 1)
    r = c.get("/v1/layers/city/features", params={"after": big})
    assert r.status_code == 422, r.text
    assert "after" in r.text
    for key in ("after", "before"):
        r = c.get("/ogc/collections/city/items", params={key: big})
        assert r.status_code == 400, r.text
        assert key in r.json()["detail"]
    r = c.get("/v1/layers/city/features", params={"after": str(2**62)})
    assert r.status_code == 200 and r.json()["features"] == []


def test_integers_past_64_bits_are_read_as_orjson_reads_them(make_app):
    """JSON allows integers of any size; ijson's fast parser refuses those past 64 bits, so a
    body that has one is read by its Python parser, and the integer kept as a float, as every
    other body's is (issue 42: a PUT of one was 400 "Malformed JSON")."""
    c = make_app()
    big = 478547082982872449024
    raw = (
        '{"type":"FeatureCollection","features":[{"type":"Feature","id":"a","properties":{"n":'
        + str(big)
        + ',"m":-99999999999999999999},"geometry":{"type":"Point","coordinates":[13.4,52.5]}}]}'
    ).encode()
    r = c.put("/v1/layers/big", content=raw, headers={**AUTH, "Content-Type": "application/json"})
    assert r.status_code == 201, r.text
    props = c.get("/v1/layers/big/features").json()["features"][0]["properties"]
    assert props == {"n": float(big), "m": -1e20} == orjson.loads(raw)["features"][0]["properties"]


def test_only_an_integer_of_19_digits_takes_the_slower_parser():
    from service.pipeline.imports import _LONG_INTEGER

    assert _LONG_INTEGER.search(b'{"n": 1234567890123456789012}')
    assert _LONG_INTEGER.search(b"[-1234567890123456789012, 1]")
    for fast in (
        b"[13.3880000000000000000000001]",
        b"[1234567890123456789012.5]",
        b"[12345678901234567890e3]",
    ):
        assert _LONG_INTEGER.search(fast) is None, fast
    assert _LONG_INTEGER.search(b"[123456789012345678]") is None  # 18 digits: within 64 bits
