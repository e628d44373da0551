"""A plan's deadline bounds all of it: the obstacles' parse and the corridor's triangulation spend
from it, as the search does, and every corridor tried spends from the one budget (issue 42, M1).
Against a real uvicorn."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest

from . import _server

FINLAND = Path(__file__).resolve().parents[2] / "examples" / "osm-finland"


@pytest.fixture(scope="module")
def server():
    srv = _server.start()
    yield srv
    srv.stop()


def _plan(server, deadline_ms: int) -> httpx.Response:
    """osm-finland's street, from its first point to its last, among its 276 buildings."""
    route = json.loads((FINLAND / "route.geojson").read_text())
    xy = route["geometry"]["coordinates"] if route.get("type") == "Feature" else route["coordinates"]
    obstacles = json.loads((FINLAND / "obstacles.geojson").read_text())
    body = {"from": xy[0], "to": xy[-1], "obstacles": obstacles, "options": {"deadline_ms": deadline_ms}}
    return httpx.post(server.base + "/v1/route", json=body, timeout=600)


def test_a_deadline_shorter_than_the_reading_of_the_obstacles_is_a_503_before_the_search(server):
    # 276 buildings take well over a millisecond to read: the deadline has passed before the search.
    r = _plan(server, 1)
    assert r.status_code == 503 and r.headers["retry-after"] == "1", r.text
    assert "before the search began" in r.json()["detail"]


def test_the_same_plan_with_time_enough_is_answered(server):
    r = _plan(server, 600_000)
    assert r.status_code == 200, r.text
    assert r.json()["features"][0]["properties"]["length_m"] > 0


def test_the_deadline_stops_the_reading_of_many_inline_obstacles_itself(server):
    """The osm-finland buildings sent 40 times over (11 040 features): with a deadline of 1 ms the
    plan stops while they are read, every 4 096 features asked, rather than once all are in."""
    obstacles = json.loads((FINLAND / "obstacles.geojson").read_text())
    many = {"type": "FeatureCollection", "features": obstacles["features"] * 40}
    route = json.loads((FINLAND / "route.geojson").read_text())
    xy = route["geometry"]["coordinates"] if route.get("type") == "Feature" else route["coordinates"]
    body = {"from": xy[0], "to": xy[-1], "obstacles": many, "options": {"deadline_ms": 1}}
    r = httpx.post(server.base + "/v1/route", json=body, timeout=600)
    assert r.status_code == 503 and r.headers["retry-after"] == "1", r.text
    assert r.json()["detail"].startswith("the deadline passed while the obstacles of /obstacles were read")


@pytest.mark.parametrize(
    "geometry",
    [
        {"type": "Polygon", "coordinates": [[[0, 0], [1e-5, 0], [1e-5, 1e-5], [0, 1e-5], [0, 0]]]},
        {"type": "Point", "coordinates": [5e-5, 5e-5]},  # read in bulk, all as one array
    ],
)
def test_after_the_walk_over_many_obstacles_the_deadline_is_asked_again(geometry):
    """The walk asks the deadline every 4 096 features; the steps over them all after it (their
    positions made arrays, their lon/lat and index) are each followed by another look, so a
    deadline that passes during them stops the read there."""
    import numpy as np
    from pyproj import CRS

    from service.errors import Deadline
    from service.geo import geojson
    from service.pipeline import refs

    feats = [{"type": "Feature", "properties": {}, "geometry": geometry}] * (geojson.CHECK_EVERY + 100)
    asked = []

    def expired() -> bool:
        asked.append(1)
        return len(asked) >= 2  # the walk's own look passes; the next one finds it gone

    with pytest.raises(Deadline, match="while the obstacles of /obstacles were read"):
        refs.obstacles(
            {"type": "FeatureCollection", "features": feats},
            "/obstacles",
            crs=CRS.from_epsg(4326),
            route_ll=np.array([[0.0, 0.0], [1e-4, 1e-4]]),
            grow_m=0.0,
            layers=None,
            expired=expired,
        )
    assert len(asked) == 2  # the walk's look, then the one after it
