"""``POST /v1/tighten/batch`` and ``/v1/smooth/batch``: one obstacle set, many routes."""

from __future__ import annotations

import copy
import json
import tempfile
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from service.settings import Settings
from service.web.app import create_app

from . import _server
from ._server import cpu_seconds, records

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
OBSTACLES = json.loads((EXAMPLES / "buildings" / "obstacles.geojson").read_text())
ROUTE = json.loads((EXAMPLES / "buildings" / "route.geojson").read_text())
SEQ = "application/geo+json-seq"


@pytest.fixture(scope="module")
def client():
    s = Settings(data_dir=tempfile.mkdtemp(prefix="ston-batch-"), admin_token="t")
    with TestClient(create_app(s)) as c:
        yield c


def _route(fid, **props):
    f = copy.deepcopy(ROUTE)
    f["id"] = fid
    f["properties"] = {**f.get("properties", {}), **props}
    return f


def _batch(*features, obstacles=OBSTACLES, **extra):
    return {
        "routes": {"type": "FeatureCollection", "features": list(features)},
        "obstacles": obstacles,
        **extra,
    }


def test_answers_in_input_order_with_ids_properties_and_own_problems(client):
    bad = {
        "type": "Feature",
        "id": "bad",
        "properties": {"k": 1},
        "geometry": {"type": "Point", "coordinates": [0, 0]},
    }
    body = _batch(
        _route("a", colour="red"),
        bad,
        _route("b", ston_options={"max_sweeps": 1}),
        _route("c", ston_options={"beta": 7}),
    )
    r = client.post("/v1/tighten/batch", json=body)
    assert r.status_code == 200 and r.headers["content-type"] == "application/geo+json"
    doc = r.json()
    assert [f.get("id") for f in doc["features"]] == ["a", "bad", "b", "c"]
    a, bad_out, b, c = doc["features"]
    assert a["properties"]["colour"] == "red" and a["properties"]["name"] == ROUTE["properties"]["name"]
    assert a["properties"]["diagnostics"]["stop_reason"] == "converged"
    assert a["properties"]["length_m"] < a["properties"]["input_length_m"]
    assert b["properties"]["diagnostics"]["stop_reason"] == "max_sweeps"  # its own options
    assert "ston_options" not in b["properties"]
    assert bad_out["geometry"] is None and bad_out["properties"]["k"] == 1
    problem = bad_out["properties"]["problem"]
    assert problem["status"] == 422 and problem["errors"][0]["pointer"] == "/routes/features/1/geometry/type"
    assert (
        c["properties"]["problem"]["errors"][0]["pointer"]
        == "/routes/features/3/properties/ston_options/beta"
    )
    s = doc["summary"]
    assert (s["routes"], s["solved"], s["failed"], s["skipped"]) == (4, 2, 2, 0)
    assert [f["index"] for f in s["failures"]] == [1, 3]


def test_a_route_that_is_no_feature_gets_its_own_422_and_the_rest_are_solved(client):
    """Found by schemathesis: a route given as a list was a 500 for the whole batch."""
    r = client.post("/v1/tighten/batch", json=_batch([None, None], _route("a"), "x"))
    assert r.status_code == 200
    first, a, third = r.json()["features"]
    for out, k in ((first, 0), (third, 2)):
        p = out["properties"]["problem"]
        assert p["status"] == 422 and p["errors"][0]["pointer"] == f"/routes/features/{k}"
    assert a["properties"]["diagnostics"]["stop_reason"] == "converged"
    assert r.json()["summary"]["failed"] == 2


@pytest.mark.parametrize("path", ["/v1/tighten/batch", "/v1/route/batch"])
def test_a_route_naming_a_crs_of_its_own_is_checked_against_the_batchs(path, client):
    """A route feature with a GeoJSON 2008 crs member: the same as the batch's is solved, another is
    that route's 422 at its own crs member (a route batch took its coordinates as lon/lat)."""

    def named(name):
        return {**_route(name), "crs": {"type": "name", "properties": {"name": name}}}

    r = client.post(
        path, json=_batch(named("urn:ogc:def:crs:OGC:1.3:CRS84"), named("urn:ogc:def:crs:EPSG::32633"))
    )
    assert r.status_code == 200, r.text
    same, other = r.json()["features"]
    assert "problem" not in same["properties"]
    p = other["properties"]["problem"]
    assert p["title"] == "Conflicting CRS" and p["errors"][0]["pointer"] == "/routes/features/1/crs"
    assert "EPSG:32633" in p["detail"] and "the batch's coordinates are in EPSG:4326" in p["detail"]


def test_a_route_whose_detour_keeps_reaching_new_obstacles_is_refused_at_its_own_place(client, monkeypatch):
    """Each time a detour runs beyond the obstacles taken, they are taken again for it; past
    MAX_REACH rounds the route is refused, at the route itself: in a batch, its feature (a real
    detour that does so is a continent's; here the solve is made to say so every time)."""
    import numpy as np

    from service.pipeline import solve, stages

    rounds = []

    def reaches(req, pl, *args, **kw):
        rounds.append(1)
        return solve.Reaches(np.array([[13.3878, 52.5159]]))

    monkeypatch.setattr(solve, "path", reaches)
    body = {**_batch(_route("a")), "options": {"on_crossing": "detour"}}
    (item,) = client.post("/v1/tighten/batch", json=body).json()["features"]
    p = item["properties"]["problem"]
    assert p["title"] == "Detour too wide" and p["errors"][0]["pointer"] == "/routes/features/0"
    assert len(rounds) == stages.MAX_REACH
    single = client.post(
        "/v1/tighten", json={"route": ROUTE, "obstacles": OBSTACLES, "options": body["options"]}
    )
    assert single.status_code == 422 and single.json()["errors"][0]["pointer"] == "/route"


def test_each_route_is_answered_as_a_single_request(client):
    body = _batch(_route("a"), _route("b"))
    batch = client.post("/v1/tighten/batch", json=body).json()["features"]
    single = client.post("/v1/tighten", json={"route": ROUTE, "obstacles": OBSTACLES}).json()["properties"]
    for f in batch:
        assert f["properties"]["length_m"] == pytest.approx(single["length_m"], rel=1e-9)
    smooth = client.post("/v1/smooth/batch", json={**body, "options": {"clearance_m": 1.0}}).json()
    assert smooth["summary"]["solved"] == 2
    one = client.post(
        "/v1/smooth", json={"route": ROUTE, "obstacles": OBSTACLES, "options": {"clearance_m": 1.0}}
    )
    assert smooth["features"][0]["properties"]["length_m"] == pytest.approx(
        one.json()["properties"]["length_m"], rel=1e-6
    )


def test_against_a_stored_layer_and_a_mixed_list(client):
    assert client.put(
        "/v1/layers/block", json=OBSTACLES, headers={"Authorization": "Bearer t"}
    ).status_code in (200, 201)
    single = client.post("/v1/tighten", json={"route": ROUTE, "obstacles": {"layer": "block"}}).json()[
        "properties"
    ]
    doc = client.post(
        "/v1/tighten/batch", json=_batch(_route("a"), _route("b"), obstacles={"layer": "block"})
    ).json()
    assert [f["properties"]["length_m"] for f in doc["features"]] == [single["length_m"]] * 2
    assert doc["features"][0]["properties"]["diagnostics"]["layers"][0]["name"] == "block"
    extra = {"type": "Point", "coordinates": [0.0, 0.0]}
    mixed = client.post(
        "/v1/tighten/batch", json=_batch(_route("a"), obstacles=[extra, {"layer": "block"}])
    ).json()
    assert mixed["features"][0]["properties"]["length_m"] == pytest.approx(single["length_m"], rel=1e-9)


def test_the_stream_is_a_geojson_text_sequence(client):
    with client.stream(
        "POST", "/v1/tighten/batch", json=_batch(_route("a"), _route("b")), headers={"Accept": SEQ}
    ) as r:
        assert r.status_code == 200 and r.headers["content-type"] == SEQ
        raw = b"".join(r.iter_bytes())
    texts = raw.split(b"\x1e")
    assert texts[0] == b"" and all(t.endswith(b"\n") for t in texts[1:])
    recs = [json.loads(t) for t in texts[1:]]
    assert [x.get("id") for x in recs[:2]] == ["a", "b"] and all(x["type"] == "Feature" for x in recs)
    assert recs[-1]["geometry"] is None and recs[-1]["properties"]["ston_summary"]["solved"] == 2


def test_batch_errors_are_the_whole_batch(client):
    assert (
        client.post("/v1/tighten/batch", json={"obstacles": OBSTACLES}).json()["errors"][0]["pointer"]
        == "/routes"
    )
    r = client.post("/v1/tighten/batch", json=_batch())
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/routes/features"
    r = client.post("/v1/tighten/batch", json=_batch(_route("a"), options={"beta": 2}))
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/options/beta"
    r = client.post("/v1/tighten/batch", json={**_batch(_route("a")), "colour": 1})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/colour"
    small = TestClient(create_app(Settings(data_dir=tempfile.mkdtemp(), max_batch_routes=2)))
    r = small.post("/v1/tighten/batch", json=_batch(_route("a"), _route("b"), _route("c")))
    assert r.status_code == 422 and "limit of 2" in r.json()["detail"]


def test_routes_not_started_by_the_deadline_are_skipped_not_lost(client):
    heavy = {"schedule": "paper", "max_sweeps": 10**6, "epsilon": 1e-12}
    body = _batch(*(_route(f"r{k}") for k in range(6)), options=heavy, deadline_ms=400)
    doc = client.post("/v1/tighten/batch", json=body).json()
    s = doc["summary"]
    assert s["routes"] == 6 == s["solved"] + s["failed"] + s["skipped"] == len(doc["features"])
    assert s["skipped"] >= 1 and s["skipped_indices"]
    for k in s["skipped_indices"]:
        f = doc["features"][k]
        assert f["id"] == f"r{k}" and f["properties"]["problem"]["title"] == "Skipped"


@pytest.fixture(scope="module")
def server():
    srv = _server.start({"STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-batch-srv-")})
    yield srv
    srv.stop()


def _slow_batch(n):
    # Each route is solved by the paper's schedule to a tight tolerance: a
    # measurable amount of work apiece.
    return _batch(
        *(_route(f"r{k}") for k in range(n)),
        options={"schedule": "paper", "epsilon": 1e-9, "max_sweeps": 400},
    )


def test_over_http_the_first_answers_come_while_later_routes_are_solved(server):
    """The server does most of the batch's work after the client has its first
    record: the stream is not an answer buffered whole."""
    pid = server.proc.pid
    c0 = cpu_seconds(pid)
    with httpx.stream(
        "POST", server.base + "/v1/tighten/batch", json=_slow_batch(8), headers={"Accept": SEQ}, timeout=120
    ) as r:
        assert r.status_code == 200 and r.headers["content-type"] == SEQ
        recs = records(r)
        first = next(recs)
        c1 = cpu_seconds(pid)
        rest = list(recs)
    c2 = cpu_seconds(pid)
    assert first["id"] == "r0" and rest[-1]["properties"]["ston_summary"]["solved"] == 8
    assert c2 - c1 > 0.5 * (c2 - c0), (c0, c1, c2)


def test_closing_the_stream_stops_the_batch(server):
    pid = server.proc.pid
    with httpx.stream(
        "POST", server.base + "/v1/tighten/batch", json=_slow_batch(60), headers={"Accept": SEQ}, timeout=120
    ) as r:
        assert next(records(r))["id"] == "r0"
    time.sleep(0.5)  # the hang-up reaches the worker at its next check
    before = cpu_seconds(pid)
    time.sleep(1.0)
    assert cpu_seconds(pid) - before < 0.3
    assert httpx.get(server.base + "/healthz", timeout=5).status_code == 200
