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


def _ends() -> tuple[list[float], list[float], dict]:
    route = json.loads((FINLAND / "route.geojson").read_text())
    xy = route["geometry"]["coordinates"] if route.get("type") == "Feature" else route["coordinates"]
    return xy[0], xy[-1], json.loads((FINLAND / "obstacles.geojson").read_text())


def test_a_deadline_shorter_than_the_reading_of_the_obstacles_is_a_503_before_the_search(server):
    a, b, obstacles = _ends()
    # 276 buildings take well over a millisecond to read: the deadline has passed before the search.
    r = httpx.post(
        server.base + "/v1/route",
        json={"from": a, "to": b, "obstacles": obstacles, "options": {"deadline_ms": 1}},
        timeout=120,
    )
    assert r.status_code == 503 and r.headers["retry-after"] == "1", r.text
    assert "before the search began" in r.json()["detail"]


def test_the_same_plan_with_time_enough_is_answered(server):
    a, b, obstacles = _ends()
    r = httpx.post(
        server.base + "/v1/route",
        json={"from": a, "to": b, "obstacles": obstacles, "options": {"deadline_ms": 600_000}},
        timeout=600,
    )
    assert r.status_code == 200, r.text
    assert r.json()["features"][0]["properties"]["length_m"] > 0
