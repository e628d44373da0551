"""Every bad input gets a problem+json 4xx that says what and where; never a 500."""

import pytest

from service.web.schemas import EXAMPLE_HULL, EXAMPLE_TIGHTEN

PROBLEM = "application/problem+json"


def _post(client, body, path="/v1/tighten", **kw):
    if isinstance(body, (bytes, str)):
        return client.post(path, content=body, headers={"content-type": "application/json"}, **kw)
    return client.post(path, json=body, **kw)


def _problem(r, status):
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == PROBLEM
    doc = r.json()
    assert {"type", "title", "status", "detail"} <= set(doc) and doc["status"] == status
    return doc


_PSEUDO = {"type": "name", "properties": {"name": "EPSG:3857"}}
_OTHER = {"type": "Point", "coordinates": [5, 5]}
_POINT = {"type": "Point", "coordinates": [6, 6]}
_SQUARE = {"type": "Polygon", "coordinates": [[[4, 4], [5, 4], [5, 5], [4, 4]]]}


def _collection(*geometries):
    """Obstacles as a FeatureCollection of plain features, the shape most layers have."""
    return {
        "type": "FeatureCollection",
        "features": [{"type": "Feature", "properties": {}, "geometry": g} for g in geometries],
    }


def _with(**changes):
    body = dict(EXAMPLE_TIGHTEN)
    body.update(changes)
    return body


@pytest.mark.parametrize("raw", [b"{", b"", b"[1, 2", b"{'route': 1}", b"[" * 200_000])
def test_malformed_json_is_400(client, raw):
    _problem(_post(client, raw), 400)


@pytest.mark.parametrize(
    ("literal", "pointer"),
    [
        ("NaN", "/route/coordinates/1/0"),
        ("Infinity", "/route/coordinates/1/0"),
        ("-Infinity", "/route/coordinates/1/0"),
        ("1e999", "/route/coordinates/1/0"),
    ],
)
def test_non_finite_numbers_are_422_with_pointer(client, literal, pointer):
    raw = '{"route": {"type": "LineString", "coordinates": [[0, 0], [' + literal + ', 1]]}, "obstacles": '
    raw += '{"type": "MultiPoint", "coordinates": []}}'
    doc = _problem(_post(client, raw), 422)
    assert doc["errors"][0]["pointer"] == pointer


def test_nan_string_is_a_schema_error(client):
    body = _with(route={"type": "LineString", "coordinates": [[0, 0], ["NaN", 1]]})
    doc = _problem(_post(client, body), 422)
    assert doc["errors"][0]["pointer"] == "/route/coordinates/1/0"


@pytest.mark.parametrize(
    ("change", "pointer", "message"),
    [
        ({"route": {"type": "LineString", "coordinates": [[0, 0]]}}, "/route/coordinates", "at least 2"),
        ({"route": {"type": "Point", "coordinates": [0, 0]}}, "/route/type", "must be a LineString"),
        (
            {"route": {"type": "LineString", "coordinates": [[0, 0], [0, 91]]}},
            "/route/coordinates/1/1",
            "latitude 91",
        ),
        (
            {"route": {"type": "LineString", "coordinates": [[0, 0], [181, 0]]}},
            "/route/coordinates/1/0",
            "longitude 181",
        ),
        ({"crs": "EPSG:999999"}, "/crs", "unknown CRS"),
        ({"obstacles": {"type": "Circle", "coordinates": [0, 0]}}, "/obstacles/type", "unsupported"),
        ({"options": {"beta": -1}}, "/options/beta", "greater than"),
        ({"options": {"schedule": "slow"}}, "/options/schedule", ""),
        ({"options": {"unknown": 1}}, "/options/unknown", ""),
        (
            {"obstacles": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1]]]}},
            "/obstacles/coordinates/0",
            "at least 4",
        ),
        (
            {"obstacles": _collection(_OTHER, {**_POINT, "crs": _PSEUDO})},
            "/obstacles/features/1/geometry/crs",
            "cannot have a CRS of its own",
        ),
        (
            {"obstacles": _collection(_OTHER, {**_SQUARE, "crs": _PSEUDO})},
            "/obstacles/features/1/geometry/crs",
            "cannot have a CRS of its own",
        ),
        (
            {
                "obstacles": _collection(
                    _OTHER, {**_SQUARE, "coordinates": [[[0, 5], [1, 5], [1, 6], [0, 5]], 7]}
                )
            },
            "/obstacles/features/1/geometry/coordinates/1",
            "must be an array of positions",
        ),
        (
            {
                "obstacles": _collection(
                    _OTHER, {**_SQUARE, "coordinates": [[[0, 5], [1, 5], [1, 6], [0, 6]]]}
                )
            },
            "/obstacles/features/1/geometry/coordinates/0",
            "must be closed",
        ),
    ],
)
def test_schema_and_semantic_errors_are_422(client, change, pointer, message):
    doc = _problem(_post(client, _with(**change)), 422)
    assert doc["errors"][0]["pointer"] == pointer
    assert message in doc["errors"][0]["message"]


def test_route_crossing_a_polygon_names_the_feature(client):
    square = {"type": "Polygon", "coordinates": [[[1, -1], [2, -1], [2, 1], [1, 1], [1, -1]]]}
    other = {"type": "Point", "coordinates": [5, 5]}
    body = {
        "route": {"type": "LineString", "coordinates": [[0, 0], [3, 0]]},
        "obstacles": {
            "type": "FeatureCollection",
            "features": [
                {"type": "Feature", "properties": {}, "geometry": other},
                {"type": "Feature", "properties": {}, "geometry": square},
            ],
        },
        "crs": "EPSG:32633",
    }
    doc = _problem(_post(client, body), 422)
    assert "1" in doc["detail"] and "interior" in doc["detail"]
    # Where it enters, in the request's CRS, for a client to put on its map.
    (entry,) = doc["errors"]
    assert entry["pointer"] == "/obstacles/features/1" and entry["crs"] == "EPSG:32633"
    assert entry["at"]["type"] == "Point" and entry["at"]["coordinates"] == pytest.approx([1, 0], abs=1e-6)
    assert "[1.000, 0.000] (EPSG:32633)" in entry["message"]


def test_end_point_inside_a_polygon_is_422(client):
    square = {"type": "Polygon", "coordinates": [[[1, -1], [2, -1], [2, 1], [1, 1], [1, -1]]]}
    body = {
        "route": {"type": "LineString", "coordinates": [[1.5, 0], [0, 3]]},
        "obstacles": square,
        "crs": "EPSG:32633",
    }
    (entry,) = _problem(_post(client, body), 422)["errors"]
    assert "end point inside" in entry["message"] and entry["crs"] == "EPSG:32633"
    assert entry["at"]["coordinates"] == pytest.approx([1.5, 0], abs=1e-6)


def test_a_route_touching_a_point_says_where_in_lon_lat(client):
    body = {
        # A meridian is a geodesic: the point is on the route.
        "route": {"type": "LineString", "coordinates": [[13.4, 52.5], [13.4, 52.502]]},
        "obstacles": {"type": "Point", "coordinates": [13.4, 52.501]},
    }
    doc = _problem(_post(client, body), 422)
    assert [e["crs"] for e in doc["errors"]] == ["EPSG:4326", "EPSG:4326"]
    assert doc["errors"][1]["at"]["coordinates"] == pytest.approx([13.4, 52.501], abs=1e-9)


def test_route_through_a_point_obstacle_is_422(client):
    body = {
        "route": {"type": "LineString", "coordinates": [[0, 0], [2, 0]]},
        "obstacles": {"type": "Point", "coordinates": [1, 0]},
        "crs": "EPSG:32633",
    }
    doc = _problem(_post(client, body), 422)
    assert "obstacle feature 0" in doc["detail"]


@pytest.mark.parametrize(
    ("points", "message"),
    [
        ({"type": "MultiPoint", "coordinates": []}, "at least 3"),
        ({"type": "MultiPoint", "coordinates": [[0, 0], [1, 1]]}, "at least 3"),
        ({"type": "MultiPoint", "coordinates": [[0, 0], [1, 1], [2, 2]]}, "collinear"),
    ],
)
def test_degenerate_hull_is_422(client, points, message):
    doc = _problem(_post(client, {**EXAMPLE_HULL, "points": points, "crs": "EPSG:32633"}, "/v1/hull"), 422)
    assert message in doc["detail"]


def _app_with(**settings):
    """A client of an app with its own settings: no global is patched."""
    from fastapi.testclient import TestClient

    from service.settings import Settings
    from service.web.app import create_app

    return TestClient(create_app(Settings(**settings)))


def test_body_over_the_limit_is_413():
    with _app_with(max_body_bytes=2048) as client:
        _problem(_post(client, b"[" + b"0," * 4000 + b"0]"), 413)

        def chunks():
            for _ in range(100):
                yield b" " * 100

        r = client.post("/v1/tighten", content=chunks(), headers={"content-type": "application/json"})
        _problem(r, 413)


def test_obstacle_vertex_limit_is_422():
    near = [[13.3905 + 1e-4 * k, 52.5165] for k in range(5)]
    with _app_with(max_obstacle_vertices=3) as client:
        body = _with(obstacles={"type": "MultiPoint", "coordinates": near})
        doc = _problem(_post(client, body), 422)
        assert "limit of 3" in doc["detail"]
        # Obstacles far from the route are not solved, so they count toward no limit.
        far = _with(obstacles={"type": "MultiPoint", "coordinates": [[13.0, 52.0]] * 5})
        r = _post(client, far)
        assert r.status_code == 200 and r.json()["properties"]["diagnostics"]["obstacle_points"] == 0


def test_unknown_path_is_problem_404(client):
    _problem(client.get("/v2/nothing"), 404)


def test_invalid_polygon_is_repaired_with_a_warning(client):
    bowtie = {"type": "Polygon", "coordinates": [[[1, 1], [2, 2], [2, 1], [1, 2], [1, 1]]]}
    body = {
        "route": {"type": "LineString", "coordinates": [[0, 0], [1.5, 3.5], [3, 0]]},
        "obstacles": bowtie,
        "crs": "EPSG:32633",
    }
    r = _post(client, body)
    assert r.status_code == 200, r.text
    assert any("repaired" in w for w in r.json()["properties"]["diagnostics"]["warnings"])


def _point_layer(coords):
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": c}}
            for c in coords
        ],
    }


ROUTE = {"type": "LineString", "coordinates": [[13.0, 52.0], [13.01, 52.0]]}


@pytest.mark.parametrize(
    ("coords", "pointer", "message"),
    [
        (
            [[13.005, 52.001], [13.005, 52.002], [13.005, 95.0]],
            "/obstacles/features/2/geometry/coordinates/1",
            "latitude",
        ),
        ([[13.005, 52.001], [190.0, 52.0]], "/obstacles/features/1/geometry/coordinates/0", "longitude"),
        ([[13.005, 52.001], [True, 52.0]], "/obstacles/features/1/geometry/coordinates/0", "numbers"),
        ([[13.005, 52.001], ["13", 52.0]], "/obstacles/features/1/geometry/coordinates/0", "numbers"),
        ([[13.005, 52.001], [13.0]], "/obstacles/features/1/geometry/coordinates", "2 or 3"),
        # An altitude takes the general path; its latitude is still checked there.
        (
            [[13.005, 52.001, 40.0], [13.005, -91.0, 3.0]],
            "/obstacles/features/1/geometry/coordinates/1",
            "latitude",
        ),
    ],
)
def test_point_feature_errors_name_the_feature(client, coords, pointer, message):
    doc = _problem(_post(client, {"route": ROUTE, "obstacles": _point_layer(coords)}), 422)
    assert doc["errors"][0]["pointer"] == pointer
    assert message in doc["errors"][0]["message"]


def test_point_features_mixed_with_polygons_keep_their_feature_indices(client):
    layer = _point_layer([[13.005, 52.001], [13.005, 52.002]])
    square = [[13.004, 51.999], [13.006, 51.999], [13.006, 51.9995], [13.004, 51.9995], [13.004, 51.999]]
    layer["features"].insert(
        1, {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [square]}}
    )
    # The route runs straight through the polygon, feature 1 of the layer.
    route = {"type": "LineString", "coordinates": [[13.0, 51.99925], [13.01, 51.99925]]}
    doc = _problem(_post(client, {"route": route, "obstacles": layer}), 422)
    # It names the feature and where the route first enters it: the square's west wall.
    assert doc["errors"][0]["pointer"] == "/obstacles/features/1"
    assert doc["detail"].endswith(
        "enters the interior of obstacle feature 1 at [13.004, 51.99925] (EPSG:4326); "
        'options.on_crossing "detour" takes it round'
    ), doc["detail"]


def test_densify_m_is_accepted_and_ignored_with_a_warning(client):
    """No sampling is left for densify_m to tune: even 5e-324 m is harmless."""
    body = _with(options={"densify_m": 5e-324})
    r = _post(client, body)
    assert r.status_code == 200, r.text
    warnings = r.json()["properties"]["diagnostics"]["warnings"]
    assert any("densify_m is ignored" in w for w in warnings), warnings
    plain = _post(client, _with()).json()
    assert r.json()["geometry"] == plain["geometry"]


def test_a_solver_failure_is_a_500_problem_not_a_422(monkeypatch):
    # The exact reference losing its way is the engine's fault, not the
    # request's: the error table answers it 500, with a problem document.
    from fastapi.testclient import TestClient

    from service.web.app import create_app
    from ston_core import reference
    from ston_core.errors import ReferenceFailure

    def lost(*_a, **_k):
        raise ReferenceFailure("walk did not terminate")

    monkeypatch.setattr(reference.Reference, "shortest", lost)
    body = _with(options={"verify": True})
    with TestClient(create_app(), raise_server_exceptions=False) as c:
        doc = _problem(_post(c, body), 500)
    assert doc["title"] == "Solver failure"
    assert doc["type"].endswith("/solver-failure")
    assert "ReferenceFailure: walk did not terminate" in doc["detail"]
    assert "(request " in doc["detail"]  # what a bug report should quote


def test_every_row_of_the_error_table():
    from service.problems import ERRORS, Obstacle, Place, from_core
    from ston_core.errors import (
        ClearanceError,
        DegenerateInputError,
        EngineError,
        ReferenceFailure,
        RouteTouchesObstacleError,
        StonError,
    )

    def locate(i):
        return Obstacle(f"/obstacles/features/{i}", f"feature {i}", Place((1.0, 2.0), "EPSG:3857", False))

    touch = from_core(RouteTouchesObstacleError("obstacle 4 lies on segment 2", 4, 2), "/obstacles", locate)
    assert (touch.status, touch.title) == (422, "Route touches an obstacle")
    assert touch.detail == "/route: the route segment 2 touches feature 4 at [1.000, 2.000] (EPSG:3857)"
    assert [e["pointer"] for e in touch.errors] == ["/route", "/obstacles/features/4"]
    assert [e["at"]["coordinates"] for e in touch.errors] == [[1.0, 2.0]] * 2
    near = from_core(ClearanceError("segment 0 passes 0.1 from obstacle 7", 7), "/obstacles", locate)
    assert (near.status, near.title) == (422, "Route inside the clearance")
    assert "comes within the clearance of feature 7" in near.detail
    # Without a locator the core's own message is kept, at the row's pointer.
    bare = from_core(ClearanceError("segment 0 passes 0.1 from obstacle 7", 7), "/obstacles")
    assert bare.detail == "/route: segment 0 passes 0.1 from obstacle 7"
    flat = from_core(DegenerateInputError("all hull points are collinear"), "/points")
    assert (flat.status, flat.errors[0]["pointer"]) == (422, "/points")
    failed = from_core(ReferenceFailure("walk did not terminate"))
    assert (failed.status, failed.title) == (500, "Solver failure")
    assert [row[0] for row in ERRORS][:4] == [
        RouteTouchesObstacleError,
        ClearanceError,
        StonError,
        EngineError,
    ]


def test_every_store_row_of_the_error_table():
    from service import errors as E
    from service.problems import ERRORS, from_service

    cases = {
        E.StoreUnavailable("the PostGIS store is unreachable: refused"): (503, "5"),
        E.StoreBusy("every connection is in use"): (503, "1"),
        E.StoreFull("no space left on the device"): (507, None),
        E.PreconditionFailed("If-Match names v1, the version in force is v2", "v2"): (412, None),
        E.VersionGone("v1"): (409, None),
        E.LayerChanged("layer 'city' was replaced while it was read"): (409, None),
        E.TooMuchData("1e6 vertices near the route, above the limit of 2e5", "/obstacles/0"): (422, None),
        E.Deadline("the deadline passed while layer 'city' was read"): (503, "1"),
    }
    for e, (status, retry) in cases.items():
        p = from_service(e)
        assert p.status == status, e
        assert p.headers.get("Retry-After") == retry, e
        assert str(e) in p.detail
    assert from_service(E.PreconditionFailed("no", "v2")).headers["ETag"] == '"v2"'
    assert from_service(E.TooMuchData("too many", "/obstacles/0")).errors[0]["pointer"] == "/obstacles/0"
    # Every failure class of service.errors has its row.
    classes = [c for c in vars(E).values() if isinstance(c, type) and issubclass(c, E.ServiceError)]
    assert {c for c in classes if c is not E.ServiceError} <= {row.cls for row in ERRORS}
