"""Likely mistakes in valid requests are warned about, in the request's own terms."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

EX = Path(__file__).resolve().parents[2] / "examples" / "buildings"
ROUTE = json.loads((EX / "route.geojson").read_text())["geometry"]
OBSTACLES = json.loads((EX / "obstacles.geojson").read_text())


def _warnings(client, body):
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    return r.json()["properties"]["diagnostics"]["warnings"]


def test_a_correct_request_has_no_warning(client):
    assert _warnings(client, {"route": ROUTE, "obstacles": OBSTACLES}) == []


def test_degrees_sent_in_a_crs_in_metres(client):
    (w,) = _warnings(client, {"route": ROUTE, "obstacles": OBSTACLES, "crs": "EPSG:3857"})
    assert "look like longitude and latitude in degrees, but EPSG:3857 is in metres" in w


def test_a_route_well_outside_its_crs_area_of_use(client):
    # Zone 32 (EPSG:32632, 6°E..12°E) used for Frankfurt (Oder), at 14.5°E: 42% of a zone outside.
    route = {"type": "LineString", "coordinates": [[900000, 5820000], [900100, 5820050]]}
    obstacle = {"type": "Point", "coordinates": [900050, 5820010]}
    (w,) = _warnings(client, {"route": route, "obstacles": obstacle, "crs": "EPSG:32632"})
    assert "the route lies outside the area of use of EPSG:32632" in w and "of its size" in w
    # The same place in LV95 proper: nothing to say.
    lv95 = {"type": "LineString", "coordinates": [[2600000, 1200000], [2600100, 1200050]]}
    near = {"type": "Point", "coordinates": [2600050, 1200010]}
    assert _warnings(client, {"route": lv95, "obstacles": near, "crs": "EPSG:2056"}) == []


@pytest.mark.parametrize("crs", [None, "EPSG:4326"])
def test_latitude_first_is_named_as_the_likely_cause(client, crs):
    swapped = {"type": "LineString", "coordinates": [[y, x] for x, y in ROUTE["coordinates"]]}
    body = {"route": swapped, "obstacles": OBSTACLES} | ({"crs": crs} if crs else {})
    (w,) = _warnings(client, body)
    assert "none of the obstacles of /obstacles is near the route" in w
    assert "lon 13.388..13.3922, lat 52.516..52.5176" in w and " km from it" in w
    assert "would lie among them: are they in the order longitude, latitude" in w


def test_obstacles_far_away_for_another_reason(client):
    moved = {"type": "LineString", "coordinates": [[x + 1.0, y] for x, y in ROUTE["coordinates"]]}
    (w,) = _warnings(client, {"route": moved, "obstacles": OBSTACLES})
    assert "none of the obstacles of /obstacles is near the route" in w and "swapped" not in w
    # A route among them, only in a gap: nothing to say.
    gap = {"type": "LineString", "coordinates": [[13.3895, 52.5175], [13.3896, 52.5175]]}
    assert not any("near the route" in w for w in _warnings(client, {"route": gap, "obstacles": OBSTACLES}))
