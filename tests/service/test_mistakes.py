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


# -- the same warnings on every entry point --

SWAPPED = [[y, x] for x, y in ROUTE["coordinates"]]


def _as_routes(coords):
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": coords}}
        ],
    }


def _one(doc):
    """The one answer's warnings, whatever shape the entry point answers in."""
    if "result" in doc:  # an OGC execution's document
        doc = doc["result"]
    if doc.get("type") == "FeatureCollection" and "summary" in doc:  # a batch: its one route
        doc = doc["features"][0]
    if doc.get("type") == "FeatureCollection":  # a plan: said once for all its paths, and on each
        each = [f["properties"]["diagnostics"]["warnings"] for f in doc["features"]]
        assert all(w == doc["diagnostics"]["warnings"] for w in each)
        return doc["diagnostics"]["warnings"]
    return doc["properties"]["diagnostics"]["warnings"]


ENTRIES = {
    "tighten": ("/v1/tighten", lambda c, extra: {"route": {"type": "LineString", "coordinates": c}, **extra}),
    "smooth": ("/v1/smooth", lambda c, extra: {"route": {"type": "LineString", "coordinates": c}, **extra}),
    "route": ("/v1/route", lambda c, extra: {"from": c[0], "to": c[-1], **extra}),
    "tighten batch": ("/v1/tighten/batch", lambda c, extra: {"routes": _as_routes(c), **extra}),
    "smooth batch": ("/v1/smooth/batch", lambda c, extra: {"routes": _as_routes(c), **extra}),
    "route batch": ("/v1/route/batch", lambda c, extra: {"routes": _as_routes(c), **extra}),
    "OGC tighten": (
        "/ogc/processes/tighten/execution",
        lambda c, extra: {
            "inputs": {"route": {"type": "LineString", "coordinates": c}, **extra},
            "response": "document",
        },
    ),
    "OGC tighten-batch": (
        "/ogc/processes/tighten-batch/execution",
        lambda c, extra: {"inputs": {"routes": _as_routes(c), **extra}, "response": "document"},
    ),
}


@pytest.mark.parametrize("entry", list(ENTRIES))
def test_every_entry_point_warns_of_the_same_mistakes(client, entry):
    path, body = ENTRIES[entry]
    what = "from and to" if "route" in entry else "route"
    said = {}
    for mistake, coords, extra in (
        ("degrees in metres", ROUTE["coordinates"], {"obstacles": OBSTACLES, "crs": "EPSG:3857"}),
        ("latitude first", SWAPPED, {"obstacles": OBSTACLES}),
        ("none", ROUTE["coordinates"], {"obstacles": OBSTACLES}),
        ("elevations", [[x, y, 30.0] for x, y in ROUTE["coordinates"]], {"obstacles": OBSTACLES}),
    ):
        r = client.post(path, json=body(coords, extra))
        assert r.status_code == 200, (entry, mistake, r.text[:400])
        said[mistake] = _one(r.json())
    assert said["none"] == []
    (w,) = said["degrees in metres"]
    assert "look like longitude and latitude in degrees, but EPSG:3857 is in metres" in w
    assert (f"so {what} are" if what != "route" else "so the route is") in w
    (w,) = said["latitude first"]
    assert f"none of the obstacles of /obstacles is near {'the route' if what == 'route' else what}" in w
    assert "are they in the order longitude, latitude" in w
    (w,) = said["elevations"]
    assert "a third number (an elevation), which the answer does not" in w
    assert w.startswith("from and to carry" if what != "route" else "the route's positions carry")


def test_the_cli_says_the_same_warnings(tmp_path, capsys):
    from service.cli import main

    route = tmp_path / "swapped.geojson"
    route.write_text(json.dumps({"type": "LineString", "coordinates": SWAPPED}))
    for args in (
        ["tighten", str(route), str(EX / "obstacles.geojson")],
        [
            "route",
            ",".join(map(str, SWAPPED[0])),
            ",".join(map(str, SWAPPED[-1])),
            str(EX / "obstacles.geojson"),
        ],
    ):
        assert main([*args, "-o", str(tmp_path / "out.geojson")]) == 0, args
        err = capsys.readouterr().err
        assert "ston: warning: none of the obstacles" in err and "longitude, latitude" in err, err


def test_fewer_paths_than_asked_for_are_said_and_why(client):
    # One building between from and to: two ways round it, and no third.
    block = [
        [13.3900, 52.5165],
        [13.3910, 52.5165],
        [13.3910, 52.5176],
        [13.3900, 52.5176],
        [13.3900, 52.5165],
    ]
    body = {
        "from": [13.3880, 52.5170],
        "to": [13.3930, 52.5170],
        "obstacles": {"type": "Polygon", "coordinates": [block]},
        "options": {"alternatives": 4},
    }
    doc = client.post("/v1/route", json=body).json()
    assert doc["diagnostics"]["found"] == 2 and doc["diagnostics"]["alternatives_asked"] == 4
    (w,) = doc["diagnostics"]["warnings"]
    assert (
        w.startswith("4 paths were asked for and 2 were found: every other way") and "2 times the best" in w
    )
    assert all(f["properties"]["diagnostics"]["warnings"] == [w] for f in doc["features"])
    # As many as asked: nothing to say.
    doc = client.post("/v1/route", json={**body, "options": {"alternatives": 2}}).json()
    assert doc["diagnostics"]["warnings"] == []


def test_a_route_with_elevations_is_told_they_are_dropped(client):
    route = {
        "type": "LineString",
        "coordinates": [[x, y, 30.0 + k] for k, (x, y) in enumerate(ROUTE["coordinates"])],
    }
    (w,) = _warnings(client, {"route": route, "obstacles": OBSTACLES})
    assert "carry a third number (an elevation)" in w
    parts = {
        "type": "MultiLineString",
        "coordinates": [ROUTE["coordinates"][:2], [ROUTE["coordinates"][1], [*ROUTE["coordinates"][2], 5.0]]],
    }
    (w,) = _warnings(client, {"route": parts, "obstacles": OBSTACLES})
    assert "an elevation" in w
    # None carried: nothing said.
    assert _warnings(client, {"route": ROUTE, "obstacles": OBSTACLES}) == []
