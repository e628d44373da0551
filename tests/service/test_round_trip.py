"""What the service answers, it takes back: every path answer sent back as a route is
accepted, and comes back the same, to 1e-9 of its length.

A taut path runs along walls and bends at corners and at point obstacles, so as a
route it touches them everywhere; such a route still has one homotopy class, the
one the string wraps.  Only a route straight through a point obstacle, or into an
interior, is refused.  The data is no one's drawing here: Bubeneč's footprints and
streets (momepy's), the OpenStreetMap town of ``examples/osm-finland``, and Natural
Earth's land for the ocean.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import assume, given
from hypothesis import strategies as st

from .. import datasets
from .test_drawing import PACIFIC, land
from .test_route import _fc

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
REL = 1e-9


def _post(client, path: str, body: dict) -> dict:
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text
    return r.json()


def _back(client, path: str, answer: dict, obstacles, crs: str | None = None, **options) -> dict:
    """``answer`` (a Feature) sent back as the route, with the same obstacles: accepted, and the
    same length to REL."""
    body = {"route": answer, "obstacles": obstacles, "options": options}
    if crs:
        body["crs"] = crs
    r = client.post(path, json=body)
    assert r.status_code == 200, r.text[:600]
    again = r.json()
    first, second = answer["properties"]["length_m"], again["properties"]["length_m"]
    assert math.isclose(second, first, rel_tol=REL), (first, second)
    return again


@pytest.fixture(scope="module")
def bubenec():
    buildings, streets = datasets.bubenec()
    return _fc(buildings), streets


def test_tighten_answers_among_real_buildings_come_back_the_same(client, bubenec):
    obstacles, streets = bubenec
    routes = [datasets.bubenec_route(50), *(shapely.get_coordinates(s) for s in streets[:12])]
    tried = 0
    for xy in routes:
        body = {"route": {"type": "LineString", "coordinates": xy.tolist()}, "obstacles": obstacles}
        r = client.post("/v1/tighten", json={**body, "crs": "EPSG:3857"})
        if r.status_code != 200:  # a street drawn through a building: not an answer to send back
            continue
        answer = r.json()
        assert len(answer["properties"]["bends"]) >= 2
        _back(client, "/v1/tighten", answer, obstacles, "EPSG:3857")
        # As its bends alone, too.
        bends = _post(client, "/v1/tighten", {**body, "crs": "EPSG:3857", "options": {"draw": "bends"}})
        _back(client, "/v1/tighten", bends, obstacles, "EPSG:3857")
        tried += 1
    assert tried >= 8


def test_route_paths_between_walls_come_back_the_same(client, bubenec):
    obstacles, _ = bubenec
    xy = datasets.bubenec_route(50)
    body = {
        "from": xy[0].tolist(),
        "to": xy[-1].tolist(),
        "obstacles": obstacles,
        "crs": "EPSG:3857",
        "options": {"alternatives": 3},
    }
    paths = _post(client, "/v1/route", body)["features"]
    assert len(paths) >= 2
    for path in paths:
        _back(client, "/v1/tighten", path, obstacles, "EPSG:3857")


@pytest.mark.parametrize("path", ["/v1/tighten/batch", "/ogc/processes/tighten-batch/execution"])
def test_a_batchs_answers_come_back_the_same_one_by_one_and_as_a_batch(client, bubenec, path):
    """The answers of a tighten batch (``/v1/tighten/batch``, or OGC's ``tighten-batch`` process)
    among Bubeneč's footprints: each sent back to /v1/tighten, and all of them as the next batch,
    come back with the same lengths."""
    obstacles, streets = bubenec
    lines = [datasets.bubenec_route(50), *(shapely.get_coordinates(s) for s in streets[:12])]
    routes = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"name": f"r{k}"},
                "geometry": {"type": "LineString", "coordinates": xy.tolist()},
            }
            for k, xy in enumerate(lines)
        ],
    }

    def batch(fc: dict) -> list[dict]:
        body = {"routes": fc, "obstacles": obstacles, "crs": "EPSG:3857"}
        answer = _post(client, path, {"inputs": body} if path.startswith("/ogc") else body)
        return answer["features"]

    first = batch(routes)
    answered = [f for f in first if f.get("geometry") and "length_m" in f["properties"]]
    assert len(answered) >= 8  # a street drawn through a building is an error item, not an answer
    for f in answered:
        _back(client, "/v1/tighten", f, obstacles, "EPSG:3857")
    again = {f["properties"]["name"]: f for f in batch({"type": "FeatureCollection", "features": answered})}
    for f in answered:
        back = again[f["properties"]["name"]]["properties"]["length_m"]
        assert math.isclose(back, f["properties"]["length_m"], rel_tol=REL), (f["properties"]["name"], back)


@pytest.mark.parametrize("name", ["buildings", "scattered", "winding", "terrace", "osm-finland"])
def test_answers_on_every_example_come_back_the_same(client, name):
    route = json.loads((EXAMPLES / name / "route.geojson").read_text())
    obstacles = json.loads((EXAMPLES / name / "obstacles.geojson").read_text())
    answer = _post(client, "/v1/tighten", {"route": route, "obstacles": obstacles})
    again = _back(client, "/v1/tighten", answer, obstacles)
    # And again: a fixed point.
    _back(client, "/v1/tighten", again, obstacles)


def test_a_smooth_answer_with_a_clearance_comes_back(client):
    route = json.loads((EXAMPLES / "scattered" / "route.geojson").read_text())
    obstacles = json.loads((EXAMPLES / "scattered" / "obstacles.geojson").read_text())
    options = {"clearance_m": 3, "max_sweeps": 2000}
    answer = _post(client, "/v1/smooth", {"route": route, "obstacles": obstacles, "options": options})
    r = client.post("/v1/smooth", json={"route": answer, "obstacles": obstacles, "options": options})
    assert r.status_code == 200, r.text[:600]
    # A smooth path is an anytime answer: sent back it is a start nearer the end, never longer.
    assert r.json()["properties"]["length_m"] <= answer["properties"]["length_m"] * (1 + 1e-6)


def test_a_bend_on_a_point_obstacle_wraps_it_and_straight_through_one_is_refused(client):
    point = {"type": "Point", "coordinates": [13.3905, 52.5170]}
    bent = [[13.3880, 52.5160], [13.3905, 52.5170], [13.3930, 52.5160]]
    answer = _post(
        client, "/v1/tighten", {"route": {"type": "LineString", "coordinates": bent}, "obstacles": point}
    )
    # The string held by the point: the two legs, no shorter, on the side away from it.
    wrapped = _post(
        client,
        "/v1/tighten",
        {
            "route": {"type": "LineString", "coordinates": [bent[0], [13.3905, 52.5185], bent[2]]},
            "obstacles": point,
        },
    )
    assert math.isclose(answer["properties"]["length_m"], wrapped["properties"]["length_m"], rel_tol=REL)
    # The other way round the point it is the same length by symmetry, so check the side itself.
    below = [[13.3880, 52.5180], [13.3905, 52.5170], [13.3930, 52.5180]]
    under = _post(
        client, "/v1/tighten", {"route": {"type": "LineString", "coordinates": below}, "obstacles": point}
    )
    lats = [p[1] for p in under["geometry"]["coordinates"]]
    assert min(lats) == pytest.approx(52.5170, abs=1e-9)  # it still bends at the point, from above
    # Along a meridian, a geodesic: straight through the point, with no side to wrap it on.
    straight = [[13.3905, 52.5160], [13.3905, 52.5170], [13.3905, 52.5180]]
    r = client.post(
        "/v1/tighten", json={"route": {"type": "LineString", "coordinates": straight}, "obstacles": point}
    )
    assert r.status_code == 422 and r.json()["title"] == "Route touches an obstacle"


def test_an_ocean_answer_cut_at_the_antimeridian_comes_back(client):
    obstacles = {"type": "FeatureCollection", "features": land()}
    answer = _post(
        client,
        "/v1/tighten",
        {"route": {"type": "LineString", "coordinates": PACIFIC}, "obstacles": obstacles},
    )
    assert answer["geometry"]["type"] == "MultiLineString"
    again = _back(client, "/v1/tighten", answer, obstacles)
    assert again["geometry"]["type"] == "MultiLineString"


# searoute 1.6.0's Marseille to Istanbul (bench/bench_searoute.py), its ends on land dropped: a
# sea route no one here drew, whose answer runs 135 km along one edge of the Aegean coast.
MARSEILLE_ISTANBUL = [
    [5.2125, 43.1864],
    [6.0, 42.8],
    [6.656168, 42.493788],
    [7.314443, 42.186593],
    [7.591367, 42.057362],
    [8.422264, 41.66961],
    [8.967599, 41.295864],
    [9.262161, 41.309277],
    [9.409103, 41.384537],
    [9.713429, 41.353249],
    [9.887388, 41.335001],
    [10.257853, 41.296606],
    [10.780158, 41.184653],
    [10.977761, 40.96642],
    [11.071546, 40.862668],
    [11.478923, 40.411998],
    [12.425716, 40.022761],
    [12.608274, 39.94771],
    [12.689901, 39.914152],
    [13.743651, 39.480943],
    [14.008272, 39.338809],
    [14.946978, 38.807879],
    [15.727668, 38.366322],
    [15.711882, 38.273843],
    [15.608743, 38.230867],
    [15.557174, 38.032185],
    [15.6982, 37.892786],
    [16.152761, 37.900531],
    [16.419052, 37.905068],
    [18.393028, 37.938699],
    [20.319182, 37.971516],
    [20.680488, 37.977089],
    [20.98035, 38.076305],
    [21.158505, 38.131249],
    [21.353302, 38.219841],
    [21.9041, 38.3486],
    [22.828287, 38.02424],
    [22.947178, 37.960508],
    [23.020113, 37.909026],
    [23.175353, 37.880707],
    [23.401569, 37.850922],
    [23.505426, 37.837248],
    [23.6425, 37.8192],
    [23.885914, 37.616154],
    [23.888901, 37.615875],
    [24.063647, 37.621498],
    [24.083063, 37.715634],
    [24.114615, 37.769372],
    [24.372282, 37.856919],
    [24.520041, 37.90673],
    [24.657285, 38.115863],
    [25.337942, 39.153055],
    [25.5, 39.4],
    [25.700208, 39.600208],
    [25.766724, 39.666724],
    [26.2, 40.1],
    [26.768188, 40.440676],
    [27.277634, 40.60495],
    [28.449481, 40.805825],
    [28.501542, 40.82216],
    [28.977708, 40.971568],
    [28.995, 41.027893],
]


def test_a_sea_answer_along_a_coast_drawn_in_another_plane_comes_back(client):
    """Sent back, the drawn answer is solved in a plane of its own, not the one it was drawn from, and
    that plane's chords bow from the coast's geodesics by a millimetre there: the plane alone
    saw the answer enter the coast it runs along (422 before).  Judged on the geodesics, as
    the certificate judges an answer, it touches the coast and is taken back as it is."""
    obstacles = {"type": "FeatureCollection", "features": land()}
    route = {"type": "LineString", "coordinates": MARSEILLE_ISTANBUL}
    answer = _post(
        client, "/v1/tighten", {"route": route, "obstacles": obstacles, "options": {"on_crossing": "detour"}}
    )
    assert len(answer["geometry"]["coordinates"]) > 10 * len(
        answer["properties"]["bends"]
    )  # drawn, not bends only
    again = _back(client, "/v1/tighten", answer, obstacles)
    assert (
        again["properties"]["diagnostics"]["warnings"] == answer["properties"]["diagnostics"]["warnings"][1:]
    )
    detoured = _back(client, "/v1/tighten", answer, obstacles, on_crossing="detour")
    assert detoured["properties"]["diagnostics"].get("detours", []) == []


def test_a_cut_at_180_is_one_place_only_in_longitude(client):
    parts = [[[170.0, 10.0], [180.0, 10.0]], [[-180.0, 10.0], [-170.0, 10.0]]]
    route = {"type": "MultiLineString", "coordinates": parts}
    ok = _post(
        client, "/v1/tighten", {"route": route, "obstacles": {"type": "MultiPoint", "coordinates": []}}
    )
    assert ok["properties"]["length_m"] == pytest.approx(2 * 1_095_000, rel=0.01)  # 20° of longitude at 10° N
    # In metres, x = ±180 are 360 m apart: the parts do not meet.
    r = client.post(
        "/v1/tighten",
        json={"route": route, "obstacles": {"type": "MultiPoint", "coordinates": []}, "crs": "EPSG:3857"},
    )
    assert r.status_code == 422 and r.json()["title"] == "Route is not connected"
    assert r.json()["errors"][0]["pointer"] == "/route/coordinates/1/0"


@st.composite
def _blocks(draw):
    """A few separate square blocks on a grid, and a route across them, in metres."""
    n = draw(st.integers(2, 6))
    cells = draw(
        st.lists(st.tuples(st.integers(0, 5), st.integers(0, 3)), min_size=n, max_size=n, unique=True)
    )
    size = draw(st.floats(10.0, 40.0))
    blocks = [shapely.box(60 * i + 20, 60 * j + 20, 60 * i + 20 + size, 60 * j + 20 + size) for i, j in cells]
    # The route keeps to the streets between the blocks' rows, going round them above or below.
    rows = draw(st.lists(st.integers(0, 4), min_size=3, max_size=8))
    ys = [60.0 * j + 5.0 + draw(st.floats(0.0, 10.0)) for j in rows]
    xs = np.linspace(0.0, 380.0, len(ys))
    route = np.column_stack([xs, ys])
    return blocks, route


@given(_blocks())
def test_any_answer_among_blocks_comes_back_the_same(client, case):
    blocks, route = case
    line = shapely.LineString(route)
    assume(not any(line.intersects(b) for b in blocks))  # a route into a block is refused, rightly
    obstacles = _fc(blocks)
    body = {
        "route": {"type": "LineString", "coordinates": route.tolist()},
        "obstacles": obstacles,
        "crs": "EPSG:32633",
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text[:600]
    _back(client, "/v1/tighten", r.json(), obstacles, "EPSG:32633")
