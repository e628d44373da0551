"""Geometry edge cases through the whole service, each its own test.

Coordinates are in a metric CRS (UTM 33N) so that the expected lengths are
plain plane geometry; ``options.verify`` has the service compare with the
exact shortest homotopic path where that is affordable.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ._ground import ground_length

X0, Y0 = 500_000.0, 5_800_000.0  # a UTM 33N position near Berlin
UTM = "EPSG:32633"


def _tighten(client, route, obstacles, **options):
    body = {
        "route": {"type": "LineString", "coordinates": np.asarray(route, dtype=float).tolist()},
        "obstacles": {
            "type": "MultiPoint",
            "coordinates": np.asarray(obstacles, dtype=float).reshape(-1, 2).tolist(),
        },
        "crs": "EPSG:32633",
        "options": options,
    }
    return client.post("/v1/tighten", json=body)


def _ok(r):
    assert r.status_code == 200, r.text
    return r.json()


def test_obstacle_exactly_on_the_route_is_422_naming_it(client):
    route = [[X0, Y0], [X0 + 100, Y0]]
    r = _tighten(client, route, [[X0 + 10, Y0 + 30], [X0 + 50, Y0]])
    assert r.status_code == 422
    assert "touches obstacle feature 0" in r.json()["detail"], r.json()["detail"]
    assert r.json()["errors"][0]["pointer"] == "/route"


def test_obstacle_exactly_on_a_processors_triangle_edge(client):
    # The base of the triangle (a, b, c) passes exactly through the obstacle:
    # the string must stop on it, not slip across.
    route = [[X0, Y0], [X0 + 100, Y0 + 100], [X0 + 200, Y0]]
    doc = _ok(_tighten(client, route, [[X0 + 100, Y0]], verify=True))
    props = doc["properties"]
    assert props["diagnostics"]["homotopy_verified"] is True
    # Metres on the ground, not UTM grid metres (which are 0.9996 of them here).
    assert props["length_m"] == pytest.approx(
        ground_length([[X0, Y0], [X0 + 100, Y0], [X0 + 200, Y0]], UTM), abs=1e-6
    )
    ys = np.array(doc["geometry"]["coordinates"])[:, 1]
    assert np.all(ys >= Y0)  # still above the obstacle


@given(st.lists(st.integers(-6, 6), min_size=7, max_size=7), st.booleans())
def test_near_collinear_obstacles_a_few_ulps_off_the_line(client, ulps, above):
    # Obstacles within a few ulps of the straight segment: naive cross products
    # misjudge their side; the answer must stay exact and homotopic.
    t = np.linspace(0.1, 0.9, 7)
    line = np.c_[X0 + 1000 * t, np.full(7, Y0 + 0.5)]
    for i, u in enumerate(ulps):
        for _ in range(abs(u)):
            line[i, 1] = np.nextafter(line[i, 1], math.copysign(np.inf, u))
    dy = 30.0 if above else -30.0
    route = [[X0, Y0], [X0 + 500, Y0 + dy], [X0 + 1000, Y0 + 1]]
    r = _tighten(client, route, line, verify=True)
    if r.status_code == 422:  # an obstacle landed exactly on the route: a clear refusal
        assert "touches" in r.json()["detail"]
        return
    props = _ok(r)["properties"]
    assert props["diagnostics"]["homotopy_verified"] is True
    assert -1e-9 <= props["diagnostics"]["optimality_gap"] <= 1e-6


def test_all_obstacles_coincident(client):
    route = [[X0, Y0], [X0 + 50, Y0 + 40], [X0 + 100, Y0]]
    obs = np.tile([X0 + 50, Y0 + 10], (1000, 1))
    props = _ok(_tighten(client, route, obs, verify=True))["properties"]
    taut = [[X0, Y0], [X0 + 50, Y0 + 10], [X0 + 100, Y0]]
    assert props["length_m"] == pytest.approx(ground_length(taut, UTM), rel=1e-9)
    assert props["diagnostics"]["homotopy_verified"] is True


def test_route_start_equals_end_around_an_obstacle(client):
    route = [[X0, Y0], [X0 + 100, Y0 - 50], [X0 + 100, Y0 + 50], [X0, Y0]]
    doc = _ok(_tighten(client, route, [[X0 + 60, Y0]], verify=True))
    coords = doc["geometry"]["coordinates"]
    assert coords[0] == coords[-1] == [X0, Y0]
    # Taut, the loop runs out to the obstacle and back.
    taut = [[X0, Y0], [X0 + 60, Y0], [X0, Y0]]
    assert doc["properties"]["length_m"] == pytest.approx(ground_length(taut, UTM), rel=1e-6)


def test_zero_length_route(client):
    doc = _ok(_tighten(client, [[X0, Y0], [X0, Y0]], [[X0 + 5, Y0 + 5]]))
    assert doc["properties"]["length_m"] == 0.0
    assert doc["geometry"]["coordinates"][0] == doc["geometry"]["coordinates"][-1] == [X0, Y0]


def test_obstacles_ten_thousand_kilometres_apart(client):
    # Web Mercator metres over most of the world.
    route = [[-9e6, -1e6], [0.0, 8e6], [9e6, -1e6]]
    body = {
        "route": {"type": "LineString", "coordinates": route},
        "obstacles": {"type": "MultiPoint", "coordinates": [[0.0, 0.0], [-1e7, 5e6], [1e7, 5e6]]},
        "crs": "EPSG:3857",
        "options": {"verify": True},
    }
    doc = _ok(client.post("/v1/tighten", json=body))
    props = doc["properties"]
    # Exact in the working plane, and the length is that of the returned
    # vertices on the ground (at this size a segment is a geodesic, not a
    # straight line on the Mercator map).
    assert -1e-9 <= props["diagnostics"]["optimality_gap"] <= 1e-9
    assert props["length_m"] == pytest.approx(
        ground_length(doc["geometry"]["coordinates"], "EPSG:3857"), rel=1e-9
    )
    assert props["diagnostics"]["homotopy_verified"] is True


def test_obstacles_a_millimetre_apart(client):
    obs = np.c_[X0 + 0.001 * np.arange(20), np.full(20, Y0 + 0.0005)]
    route = [[X0 - 0.001, Y0], [X0 + 0.01, Y0 + 0.003], [X0 + 0.02, Y0]]
    props = _ok(_tighten(client, route, obs, verify=True))["properties"]
    assert props["diagnostics"]["homotopy_verified"] is True
    # Both lengths go back through the gnomonic's inverse, which PROJ solves by
    # iteration to about 1e-10 m: a part in 1e8 of this 2 cm route.
    assert -1e-8 <= props["diagnostics"]["optimality_gap"] <= 1e-6


def test_a_hundred_thousand_obstacles(client):
    rng = np.random.default_rng(5)
    obs = np.c_[X0 + rng.random(100_000) * 1000, Y0 + rng.random(100_000) * 1000]
    x = np.linspace(0, 1000, 50)
    route = np.c_[X0 + x, Y0 + 500 + 300 * np.sin(x / 80)]
    doc = _ok(_tighten(client, route, obs))
    props = doc["properties"]
    assert props["diagnostics"]["converged"] and props["diagnostics"]["obstacle_points"] == 100_000
    assert props["length_m"] < props["input_length_m"]


def test_a_route_of_ten_thousand_vertices(client):
    rng = np.random.default_rng(6)
    obs = np.c_[X0 + rng.random(2000) * 1000, Y0 + rng.random(2000) * 1000]
    x = np.linspace(0, 1000, 10_000)
    route = np.c_[X0 + x, Y0 + 500 + 300 * np.sin(x / 40)]
    doc = _ok(_tighten(client, route, obs))
    props = doc["properties"]
    assert props["diagnostics"]["processors"]["initial"] == 10_000
    assert props["diagnostics"]["converged"]
    assert props["length_m"] < props["input_length_m"]


def test_ordinals_read_as_english():
    from service.pipeline.output import ordinal

    assert [ordinal(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22, 23, 101, 111, 112)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "23rd", "101st", "111th", "112th",
    ]  # fmt: skip
