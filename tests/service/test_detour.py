"""``options.on_crossing: "detour"``: a route that crosses obstacles taken round them, then tightened."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
import shapely
from pyproj import Transformer

from . import _polygons as P

A = [[13.3895, 52.5155], [13.3905, 52.5155], [13.3905, 52.5163], [13.3895, 52.5163], [13.3895, 52.5155]]
B = [[13.3904, 52.5158], [13.3912, 52.5158], [13.3912, 52.5166], [13.3904, 52.5166], [13.3904, 52.5158]]
THROUGH = [[13.3880, 52.5160], [13.3920, 52.5160]]


def _body(route, *rings, **options):
    feats = [
        {
            "type": "Feature",
            "id": chr(97 + k),
            "properties": {},
            "geometry": {"type": "Polygon", "coordinates": [r]},
        }
        for k, r in enumerate(rings)
    ]
    return {
        "route": {"type": "LineString", "coordinates": route},
        "obstacles": {"type": "FeatureCollection", "features": feats},
        "options": options,
    }


def test_without_the_option_a_crossing_is_still_refused(client):
    r = client.post("/v1/tighten", json=_body(THROUGH, A, B))
    assert r.status_code == 422 and r.json()["title"] == "Route crosses an obstacle"
    assert r.json()["detail"].endswith('; options.on_crossing "detour" takes it round')  # says what would
    r = client.post("/v1/tighten", json=_body(THROUGH, A, B, on_crossing="refuse"))
    assert r.status_code == 422


def test_overlapping_obstacles_are_gone_round_as_one_and_the_path_is_the_global_shortest(client):
    r = client.post("/v1/tighten", json=_body(THROUGH, A, B, on_crossing="detour", verify=True))
    assert r.status_code == 200, r.text
    p = r.json()["properties"]
    d = p["diagnostics"]
    (detour,) = d["detours"]
    assert [f["pointer"] for f in detour["features"]] == ["/obstacles/features/0", "/obstacles/features/1"]
    assert "id 'a'" in detour["features"][0]["name"] and detour["crs"] == "EPSG:4326"
    lon, lat = detour["at"]["coordinates"]
    assert lon == pytest.approx(13.3895, abs=1e-6) and lat == pytest.approx(
        52.5160, abs=1e-6
    )  # A's west wall
    assert (
        detour["added_m"] == pytest.approx(detour["around_m"] - detour["inside_m"]) and detour["added_m"] > 0
    )
    assert any("diagnostics.detours" in w for w in d["warnings"])
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9
    # The shorter side of the block is the south one, and the tightened path the shortest of all.
    plan = client.post(
        "/v1/route",
        json={"from": THROUGH[0], "to": THROUGH[1], "obstacles": _body(THROUGH, A, B)["obstacles"]},
    )
    assert plan.status_code == 200, plan.text
    best = plan.json()["features"][0]["properties"]["length_m"]
    assert p["length_m"] == pytest.approx(best, rel=1e-9)
    coords = np.asarray(r.json()["geometry"]["coordinates"])
    assert coords[:, 1].min() < 52.5155 + 1e-9  # round A's south corners
    assert p["input_length_m"] < p["length_m"] < p["input_length_m"] + detour["added_m"]


def test_an_end_inside_an_obstacle_cannot_be_detoured(client):
    inside = [[13.3900, 52.5160], [13.3920, 52.5170]]
    r = client.post("/v1/tighten", json=_body(inside, A, on_crossing="detour"))
    assert r.status_code == 422
    doc = r.json()
    assert doc["errors"][0]["pointer"] == "/obstacles/features/0"
    assert "cannot be taken round" in doc["detail"]


def test_a_wall_crossed_is_gone_round_its_nearer_end(client):
    wall = {"type": "LineString", "coordinates": [[13.3900, 52.5150], [13.3900, 52.5162]]}
    body = _body(THROUGH, on_crossing="detour")
    body["obstacles"]["features"] = [{"type": "Feature", "properties": {}, "geometry": wall}]
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    coords = np.asarray(r.json()["geometry"]["coordinates"])
    # Round the north end (0.0002 degrees off the route; the south one is 0.0010), bending at it.
    assert len(coords) == 3 and coords[1] == pytest.approx([13.3900, 52.5162], abs=1e-7)
    assert len(r.json()["properties"]["diagnostics"]["detours"]) == 1


def test_smooth_detours_and_keeps_its_clearance(client):
    r = client.post("/v1/smooth", json=_body(THROUGH, A, on_crossing="detour", clearance_m=3.0))
    assert r.status_code == 200, r.text
    to = Transformer.from_crs(4326, "+proj=aeqd +lat_0=52.516 +lon_0=13.39 +ellps=WGS84", always_xy=True)
    xy = np.column_stack(to.transform(*np.asarray(r.json()["geometry"]["coordinates"]).T))
    block = shapely.Polygon(np.column_stack(to.transform(*np.asarray(A).T)))
    assert shapely.LineString(xy).distance(block) >= 3.0 * (1 - 1e-3)


def test_a_chord_across_real_footprints_is_taken_round_them_and_tightened_exactly(client):
    """Bubeneč's footprints (momepy's data): the straight chord between the street route's ends crosses
    the most buildings of any such chord; detoured, the answer enters none and is exact in its class."""
    from tests import datasets

    buildings, _ = datasets.bubenec()
    ends = datasets.bubenec_route()[[0, -1]]
    crossed = int(shapely.intersects(buildings, shapely.LineString(ends)).sum())
    assert crossed == 19
    body = {
        "route": {"type": "LineString", "coordinates": ends.tolist()},
        "obstacles": P.collection(buildings),
        "crs": "EPSG:3857",
        "options": {"on_crossing": "detour", "verify": True},
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    d = r.json()["properties"]["diagnostics"]
    gone_round = {f["pointer"] for det in d["detours"] for f in det["features"]}
    assert len(gone_round) >= crossed
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9
    to = Transformer.from_crs(3857, d["working_crs"], always_xy=True)

    def fwd(xy):
        return np.column_stack(to.transform(xy[:, 0], xy[:, 1]))

    plane = [shapely.transform(b, fwd) for b in buildings]
    assert P.deepest(plane, fwd(np.asarray(r.json()["geometry"]["coordinates"]))) < 1e-6
    # No shorter than the global shortest path between the same ends (planned), and near it: each
    # crossing is taken round its shortest way, so only the classes of the runs can differ.
    plan = client.post(
        "/v1/route",
        json={
            "from": ends[0].tolist(),
            "to": ends[1].tolist(),
            "obstacles": body["obstacles"],
            "crs": "EPSG:3857",
        },
    )
    best = plan.json()["features"][0]["properties"]["length_m"]
    length = r.json()["properties"]["length_m"]
    assert best * (1 - 1e-9) <= length < 1.02 * best


def test_through_a_stored_layer_the_detour_fetches_what_its_way_round_reaches(tmp_path):
    """The way round runs beyond the chord's own hull: the layer is read again for it, and the
    answer is the one the same footprints sent inline give."""
    import tempfile

    from fastapi.testclient import TestClient

    from service.settings import Settings
    from service.web.app import create_app
    from tests import datasets

    buildings, _ = datasets.bubenec()
    to_ll = Transformer.from_crs(3857, 4326, always_xy=True)
    ll = [
        shapely.transform(b, lambda xy: np.column_stack(to_ll.transform(xy[:, 0], xy[:, 1])))
        for b in buildings
    ]
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "id": f"b{k}", "properties": {}, "geometry": shapely.geometry.mapping(b)}
            for k, b in enumerate(ll)
        ],
    }
    ends = np.column_stack(to_ll.transform(*datasets.bubenec_route()[[0, -1]].T)).tolist()
    s = Settings(data_dir=tempfile.mkdtemp(dir=tmp_path), admin_token="t")
    with TestClient(create_app(s)) as c:
        assert c.put("/v1/layers/bubenec", json=fc, headers={"Authorization": "Bearer t"}).status_code in (
            200,
            201,
        )
        route = {"type": "LineString", "coordinates": ends}
        opts = {"on_crossing": "detour", "verify": True}
        by_layer = c.post(
            "/v1/tighten", json={"route": route, "obstacles": {"layer": "bubenec"}, "options": opts}
        )
        inline = c.post("/v1/tighten", json={"route": route, "obstacles": fc, "options": opts})
    assert by_layer.status_code == 200, by_layer.text
    assert inline.status_code == 200, inline.text
    a, b = by_layer.json()["properties"], inline.json()["properties"]
    assert a["length_m"] == pytest.approx(b["length_m"], rel=1e-9)
    assert a["diagnostics"]["homotopy_verified"] is True and abs(a["diagnostics"]["optimality_gap"]) <= 1e-9
    (fetch,) = a["diagnostics"]["layers"]
    assert fetch["name"] == "bubenec" and fetch["features_fetched"] > 19  # more than the chord crosses
    names = [f["name"] for d in a["diagnostics"]["detours"] for f in d["features"]]
    assert names and all("of layer 'bubenec'" in n for n in names)


# searoute 1.6.0's Piraeus to Jeddah (bench/bench_searoute.py's searoute_route), through the Suez
# Canal, which Natural Earth's land closes: the route crosses Africa-Asia at Port Said.
PIRAEUS_JEDDAH = [
    [23.885914, 37.616154], [23.9657, 37.5496], [24.159791, 37.356151], [24.236675, 37.27952],
    [24.457626, 37.276785], [24.636616, 37.152415], [24.917963, 36.941755], [25.090282, 36.883539],
    [25.257671, 36.849342], [25.395483, 36.821188], [25.507264, 36.798352], [26.054742, 36.512579],
    [26.587212, 36.251066], [26.918874, 36.101606], [27.051888, 36.047808], [27.337183, 35.931621],
    [27.548237, 35.88019], [28.180712, 35.299346], [28.881234, 34.656009], [28.964326, 34.5797],
    [29.595152, 34.000371], [29.703004, 33.901323], [30.699385, 32.986279], [30.765996, 32.925106],
    [32.1, 31.7], [32.359877, 31.336373], [32.310104, 31.102922], [32.382202, 30.318359],
    [32.557983, 30.213982], [32.6, 29.7], [33.233643, 28.444544], [34.5, 27.0], [37.0, 23.6],
    [37.786499, 22.210682], [39.001465, 21.473518],
]  # fmt: skip


def test_a_way_round_never_runs_along_the_edge_of_the_cap_a_continent_was_cut_to(client):
    """Africa-Asia reaches far out of the route's cap, and is cut to it.  The way round it ran
    along the cut, across the Sahara, where the cut had taken the land away: a 6 308 km answer
    through Libya, Chad and Sudan, which its own check passed.  Now a way round that comes near
    the cap's edge has the obstacles taken again for a cap that holds it, and here no way round
    is found near the crossing: a 422 that says so, not a path across the land."""
    from .test_drawing import land

    body = {
        "route": {"type": "LineString", "coordinates": PIRAEUS_JEDDAH},
        "obstacles": {"type": "FeatureCollection", "features": land()},
        "options": {"on_crossing": "detour", "deadline_ms": 600_000},
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 422, r.text[:300]
    assert "no way round it was found near the crossing" in r.json()["detail"]


# searoute 1.6.0's Hamburg to New York, its ends on land dropped: it cuts Cape Cod's tip, which
# Natural Earth's United States holds.
HAMBURG_NEW_YORK = [
    [8.25, 53.9], [7.14885, 54.28797], [5.795345, 54.764853], [5.240728, 54.960262],
    [4.26265, 55.304869], [3.875166, 55.441392], [3.121767, 55.706838], [2.727554, 55.845732],
    [1.351983, 56.330389], [-1.4, 57.3], [-1.746, 57.664], [-2.874305, 58.649909],
    [-3.397818, 58.762202], [-4.799483, 58.7], [-5.2, 58.7], [-5.720463, 58.67623],
    [-5.722863, 58.67612], [-5.723212, 58.676105], [-6.489458, 58.64111], [-10.1362, 58.47456],
    [-11.841927, 58.396659], [-16.516959, 57.946839], [-17.704327, 57.823884], [-18.941948, 57.695725],
    [-19.4569, 57.6424], [-20.002106, 57.552768], [-23.465597, 56.983365], [-26.35425, 56.494332],
    [-30.003737, 55.657007], [-32.387, 55.1102], [-34.342459, 54.524551], [-36.435655, 53.89765],
    [-36.736047, 53.807684], [-38.1634, 53.3802], [-40.002313, 52.690451], [-41.89827, 51.979306],
    [-43.459, 51.3939], [-46.515249, 50.0], [-48.293, 49.1892], [-48.828117, 48.899093],
    [-50.001043, 48.263206], [-52.7, 46.8], [-54.0, 46.1], [-55.0, 45.0],
    [-62.183924, 44.501586], [-65.4, 43.2], [-68.3705, 42.119818], [-69.25, 41.8],
    [-69.5275, 41.5917], [-70.0641, 41.4823], [-70.2305, 41.4442], [-70.2864, 41.4528],
    [-70.5527, 41.4794], [-70.6342, 41.5038], [-70.6704, 41.4908], [-70.8432, 41.4056],
    [-70.8921, 41.3891], [-71.1677, 41.325], [-71.3569, 41.1171], [-71.4738, 41.0726],
    [-72.4247, 40.7393], [-73.027658, 40.535177], [-73.3345, 40.4313], [-73.8129, 40.4456],
]  # fmt: skip


def test_a_route_that_cuts_a_capes_tip_is_taken_round_the_tip_not_searched_round_the_continent(client):
    """The run through the United States is four points at Cape Cod.  Its way round was searched
    in a box round the whole feature, cut to the cap, so the box's corners lay beyond the
    obstacles taken; taken again for them, the feature was cut to a larger cap, and the box grew
    with it: 422 "Detour too wide" after four rounds.  The box now starts round the run and
    grows until it holds every way no longer than the one it found."""
    from .test_drawing import land

    feats = land()
    body = {
        "route": {"type": "LineString", "coordinates": HAMBURG_NEW_YORK},
        "obstacles": {"type": "FeatureCollection", "features": feats},
        "options": {"on_crossing": "detour", "deadline_ms": 600_000},
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text[:300]
    doc = r.json()
    assert [d["features"][0]["pointer"] for d in doc["properties"]["diagnostics"]["detours"]] == [
        "/obstacles/features/4"
    ]
    xy = np.asarray(doc["geometry"]["coordinates"])
    ground = shapely.union_all([shapely.from_geojson(orjson.dumps(f["geometry"])) for f in feats])
    assert not shapely.contains_xy(ground, xy[:, 0], xy[:, 1]).any()
    assert doc["properties"]["length_m"] < doc["properties"]["diagnostics"]["length_history_m"][0]
