"""The endpoints through TestClient: status, content type, body."""

import json
import math

import numpy as np
import pytest
from pyproj import Transformer
from shapely import LineString, Polygon

from service.web.schemas import EXAMPLE_HULL, EXAMPLE_SMOOTH, EXAMPLE_TIGHTEN


def _route(coords):
    return {"type": "LineString", "coordinates": coords}


def _fc(*geoms):
    return {
        "type": "FeatureCollection",
        "features": [{"type": "Feature", "properties": {}, "geometry": g} for g in geoms],
    }


@pytest.mark.parametrize("path", ["/v1/tighten", "/tighten"])
def test_tighten_example(client, path):
    r = client.post(path, json=EXAMPLE_TIGHTEN)
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/geo+json"
    f = r.json()
    coords = f["geometry"]["coordinates"]
    sent = EXAMPLE_TIGHTEN["route"]["coordinates"]
    assert coords[0] == sent[0] and coords[-1] == sent[-1]  # bit-for-bit end points
    p = f["properties"]
    assert p["length_m"] < p["input_length_m"]
    d = p["diagnostics"]
    assert d["converged"] and d["stop_reason"] == "converged"
    assert set(d["elapsed_ms"]) >= {"parse", "project", "solve", "serialise"}
    assert d["working_crs"].startswith("+proj=gnom") and d["crs"] == "EPSG:4326"
    assert d["snapshots"][0]["sweep"] == 1
    assert d["obstacle_points"] > 2


def test_length_equals_geometry_length_in_working_crs(client):
    r = client.post("/v1/tighten", json=EXAMPLE_TIGHTEN).json()
    tr = Transformer.from_crs("EPSG:4326", r["properties"]["diagnostics"]["working_crs"], always_xy=True)
    xy = np.array([tr.transform(*c) for c in r["geometry"]["coordinates"]])
    assert math.isclose(LineString(xy).length, r["properties"]["length_m"], rel_tol=1e-9)


def test_smooth_and_hull_examples(client):
    s = client.post("/v1/smooth", json=EXAMPLE_SMOOTH)
    assert s.status_code == 200 and s.headers["content-type"] == "application/geo+json"
    assert s.json()["properties"]["length_m"] <= s.json()["properties"]["input_length_m"]
    h = client.post("/hull", json=EXAMPLE_HULL)
    assert h.status_code == 200
    ring = h.json()["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and len(ring) >= 4
    assert Polygon(ring).exterior.is_ccw
    assert h.json()["properties"]["area_m2"] > 0


def test_verify_reports_gap_and_homotopy(client):
    body = {**EXAMPLE_TIGHTEN, "options": {"verify": True}}
    d = client.post("/v1/tighten", json=body).json()["properties"]["diagnostics"]
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) < 1e-6


def test_route_never_enters_a_building(client):
    # A 3 x 3 block of footprints in a UTM zone; the route weaves through it.
    blocks = []
    for i in range(3):
        for j in range(3):
            x0, y0 = 500000 + i * 60, 5800000 + j * 60
            blocks.append(
                {
                    "type": "Polygon",
                    "coordinates": [[[x0, y0], [x0 + 40, y0], [x0 + 40, y0 + 40], [x0, y0 + 40], [x0, y0]]],
                }
            )
    route = _route(
        [
            [499990, 5799990],
            [500050, 5799990],
            [500050, 5800170],
            [500110, 5800170],
            [500110, 5799990],
            [500170, 5799990],
            [500170, 5800170],
        ]
    )
    r = client.post("/v1/tighten", json={"route": route, "obstacles": _fc(*blocks), "crs": "EPSG:32633"})
    assert r.status_code == 200, r.text
    line = LineString(r.json()["geometry"]["coordinates"])
    for b in blocks:
        assert not line.relate_pattern(Polygon(b["coordinates"][0]), "T********")
    # UTM's scale error (4e-4 here) is far above 1e-6: solved on a local AEQD.
    d = r.json()["properties"]["diagnostics"]
    assert d["working_crs"].startswith("+proj=gnom") and "EPSG:32633" in d["working_crs_reason"]


def test_v1_info_and_health(client):
    info = client.get("/v1").json()
    assert {"numpy", "scipy", "shapely", "geos", "pyproj", "proj"} <= set(info["versions"])
    assert info["limits"]["max_body_bytes"] > 0
    assert {"/v1/tighten", "/v1/smooth", "/v1/hull", "/v1/layers", "/v1/tighten/batch"} <= set(
        info["endpoints"]
    )
    # The API's version is the package's.
    from importlib.metadata import version

    assert client.get("/openapi.json").json()["info"]["version"] == version("ston-route")
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").status_code == 200


def test_cors_is_off_unless_origins_are_configured(client):
    pre = {"Origin": "https://map.example", "Access-Control-Request-Method": "POST"}
    r = client.options("/v1/tighten", headers=pre)
    assert "access-control-allow-origin" not in r.headers
    from fastapi.testclient import TestClient

    from service.settings import Settings
    from service.web.app import create_app

    with TestClient(create_app(Settings(cors_origins=["https://map.example"]))) as c:
        ok = c.options("/v1/tighten", headers={**pre, "Access-Control-Request-Headers": "content-type"})
        assert ok.status_code == 200 and ok.headers["access-control-allow-origin"] == "https://map.example"
        other = c.options("/v1/tighten", headers={**pre, "Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in other.headers
        odd = c.options("/v1/tighten", headers={**pre, "Access-Control-Request-Headers": "x-anything"})
        assert odd.status_code == 400


@pytest.mark.parametrize(
    "content_type",
    ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x", None],
)
def test_solver_endpoints_take_only_json(client, content_type):
    import json

    headers = {"content-type": content_type} if content_type else {}
    for path in ("/v1/tighten", "/v1/smooth", "/v1/hull"):
        body = json.dumps(EXAMPLE_HULL if path.endswith("hull") else EXAMPLE_TIGHTEN).encode()
        r = client.post(path, content=body, headers=headers)
        assert r.status_code == 415 and r.headers["content-type"] == "application/problem+json"
    geo = client.post("/v1/tighten", json=EXAMPLE_TIGHTEN, headers={"content-type": "application/geo+json"})
    assert geo.status_code == 200


def test_no_redirect_is_built_from_the_host_header(client):
    r = client.post("/v1/tighten/", json={}, headers={"host": "evil.example"}, follow_redirects=False)
    assert r.status_code == 404 and "location" not in r.headers


def test_head_on_health_endpoints(client):
    for path in ("/healthz", "/readyz"):
        r = client.head(path)
        assert r.status_code == 200 and r.content == b""


def test_openapi_lists_versioned_and_alias_paths(client):
    paths = client.get("/openapi.json").json()["paths"]
    for p in ("/v1/tighten", "/v1/smooth", "/v1/hull", "/tighten", "/smooth", "/hull"):
        assert "post" in paths[p]
        assert "example" in paths[p]["post"]["requestBody"]["content"]["application/json"]


def test_openapi_file_is_current(client):
    from service.web.openapi_doc import DEFAULT, render

    assert DEFAULT.read_text() == render(), "openapi/openapi.json is stale: run `make openapi`"


def test_json_body_round_trip_keeps_precision(client):
    body = json.loads(json.dumps(EXAMPLE_TIGHTEN))
    body["route"]["coordinates"][0] = [13.388000000000001, 52.516000000000002]
    out = client.post("/v1/tighten", json=body).json()["geometry"]["coordinates"]
    assert out[0] == body["route"]["coordinates"][0]


def test_hull_stopped_at_the_deadline_encloses_every_point(client):
    from shapely import MultiPoint
    from shapely.geometry import shape

    rng = np.random.default_rng(3)
    pts = (rng.random((60_000, 2)) * 1000.0).tolist()
    body = {
        "points": {"type": "MultiPoint", "coordinates": pts},
        "crs": "EPSG:3857",
        "options": {"deadline_ms": 1},
    }
    r = client.post("/v1/hull", json=body)
    assert r.status_code == 200, r.text
    doc = r.json()
    diag = doc["properties"]["diagnostics"]
    assert diag["stop_reason"] == "deadline" and not diag["converged"]
    assert "encloses every point" in diag["warnings"][0]
    poly = shape(doc["geometry"])
    assert poly.is_valid and poly.buffer(1e-6).contains(MultiPoint(pts))
    assert poly.area >= MultiPoint(pts).convex_hull.area


def test_every_status_an_ogc_execution_sends_for_a_bad_body_is_in_the_document(client):
    """A body without a Content-Type (415) or of broken JSON (400) on an OGC process execution is
    answered as the document says it may be."""
    documented = client.get("/openapi.json").json()["paths"]["/ogc/processes/{name}/execution"]["post"][
        "responses"
    ]
    r = client.post("/ogc/processes/tighten/execution", content=b'{"inputs": {}}')
    assert r.status_code == 415 and "415" in documented
    r = client.post(
        "/ogc/processes/tighten/execution",
        content=b'{"inputs": ',
        headers={"Content-Type": "application/json"},
    )
    assert r.status_code == 400 and "400" in documented
    assert {"408", "413"} <= set(documented)
