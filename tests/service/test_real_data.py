"""Real-shaped city data sent the way map clients and GIS tools send it.

The terrace example is 144 row houses in twelve blocks drawn as OpenStreetMap
draws them: one node for the corner two houses share, 7 decimals, a repeated
node here and there.  Every expectation is computed independently of the
service: pyproj for ground lengths and areas, a local transverse Mercator
(k = 1 at the data, scale error under 1e-8 here) for distances, and the exact
reference of ston_core for the shortest path.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import Transformer
from shapely import LineString, Polygon

from ston_core.reference import shortest_homotopic_path

from ._ground import GEOD, ground_length, lonlat
from ._ground import map_positions as _map

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "terrace"
OBSTACLES = json.loads((EXAMPLES / "obstacles.geojson").read_text())
ROUTE = json.loads((EXAMPLES / "route.geojson").read_text())
# The same district moved to Dallas, so that a Texas state plane (US feet) applies.
DALLAS = (-96.80 - 13.3880, 32.78 - 52.5160)
FIVE_CRS = ["EPSG:4326", "EPSG:4269", "EPSG:3857", "EPSG:32614", "EPSG:2276"]


def _moved(obj, dlon, dlat):
    return _map(obj, lambda p: [round(p[0] + dlon, 7), round(p[1] + dlat, 7)])


def _in(obj, crs):
    if crs == "EPSG:4326":
        return copy.deepcopy(obj)
    tr = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    return _map(obj, lambda p: list(tr.transform(*p)))


def _local(lon0, lat0):
    """lon/lat to a transverse Mercator with scale 1 at the data: a ruler for the test."""
    crs = f"+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
    return Transformer.from_crs("EPSG:4326", crs, always_xy=True)


def _polygons(layer):
    return [f["geometry"]["coordinates"][0] for f in layer["features"]]


def _exact_ground_length(route_ll, layer_ll):
    """The exact shortest homotopic path among the buildings' corners, on the ground."""
    lon0, lat0 = np.mean(np.asarray(route_ll), axis=0)
    ruler = _local(lon0, lat0)
    corners = np.unique(np.vstack([np.asarray(r) for r in _polygons(layer_ll)]), axis=0)
    cx, cy = ruler.transform(corners[:, 0], corners[:, 1])
    rx, ry = ruler.transform(*np.asarray(route_ll).T)
    path, _ = shortest_homotopic_path(np.c_[rx, ry], np.c_[cx, cy])
    lon, lat = ruler.transform(path[:, 0], path[:, 1], direction="INVERSE")
    return float(GEOD.line_length(lon, lat))


def _post(client, path, body):
    return client.post(path, json=body)


def _ok(r):
    assert r.status_code == 200, r.text
    return r.json()


# -- 1. ground metres in every CRS ------------------------------------------------


def test_the_same_route_in_five_crss_gives_the_same_ground_length(client):
    route_ll, obs_ll = _moved(ROUTE, *DALLAS), _moved(OBSTACLES, *DALLAS)
    coords = route_ll["geometry"]["coordinates"]
    exact = _exact_ground_length(coords, obs_ll)
    true_input = ground_length(coords, "EPSG:4326")
    lengths = {}
    for crs in FIVE_CRS:
        body = {"route": _in(route_ll, crs), "obstacles": _in(obs_ll, crs), "crs": crs}
        props = _ok(_post(client, "/v1/tighten", body))["properties"]
        d = props["diagnostics"]
        lengths[crs] = props["length_m"]
        assert props["length_m"] == pytest.approx(exact, rel=1e-6), crs
        assert props["input_length_m"] == pytest.approx(true_input, rel=1e-6), crs
        assert d["length_history_m"][0] == pytest.approx(true_input, rel=1e-6)
        assert d["length_history_m"][-1] == pytest.approx(props["length_m"], rel=1e-12)
        assert d["working_crs"].startswith("+proj=gnom") and crs in d["working_crs_reason"]
    assert max(lengths.values()) / min(lengths.values()) - 1 < 1e-6


def test_web_mercator_lengths_are_ground_lengths_not_map_lengths(client):
    body = {"route": _in(ROUTE, "EPSG:3857"), "obstacles": _in(OBSTACLES, "EPSG:3857"), "crs": "EPSG:3857"}
    doc = _ok(_post(client, "/v1/tighten", body))
    props = doc["properties"]
    on_map = LineString(doc["geometry"]["coordinates"]).length
    assert on_map / props["length_m"] == pytest.approx(1.64, abs=0.01)  # sec(52.5 degrees)
    assert props["length_m"] == pytest.approx(
        ground_length(doc["geometry"]["coordinates"], "EPSG:3857"), rel=1e-9
    )
    assert "scale error of EPSG:3857" in props["diagnostics"]["working_crs_reason"]


def test_a_projected_crs_true_to_scale_over_the_data_is_used_as_it_is(client):
    # A site grid: transverse Mercator with scale 1 through the data.
    crs = "+proj=tmerc +lat_0=52.5170 +lon_0=13.3895 +k=1 +x_0=1000 +y_0=2000 +ellps=WGS84 +units=m +no_defs"
    body = {"route": _in(ROUTE, crs), "obstacles": _in(OBSTACLES, crs), "crs": crs}
    doc = _ok(_post(client, "/v1/tighten", body))
    d = doc["properties"]["diagnostics"]
    assert "is used as it is" in d["working_crs_reason"]
    assert not d["working_crs"].startswith("+proj=gnom")
    assert doc["properties"]["length_m"] == pytest.approx(
        _exact_ground_length(ROUTE["geometry"]["coordinates"], OBSTACLES), rel=1e-6
    )


def test_hull_area_and_perimeter_are_geodesic_in_web_mercator(client):
    pts_ll = np.vstack([np.asarray(r) for r in _polygons(OBSTACLES)])
    body = {
        "points": {"type": "MultiPoint", "coordinates": _in(pts_ll.tolist(), "EPSG:3857")},
        "crs": "EPSG:3857",
    }
    props = _ok(_post(client, "/v1/hull", body))["properties"]
    ruler = _local(*pts_ll.mean(axis=0))
    x, y = ruler.transform(pts_ll[:, 0], pts_ll[:, 1])
    ring = np.asarray(shapely.MultiPoint(np.c_[x, y]).convex_hull.exterior.coords)
    lon, lat = ruler.transform(ring[:, 0], ring[:, 1], direction="INVERSE")
    area, perimeter = GEOD.polygon_area_perimeter(lon, lat)
    assert props["area_m2"] == pytest.approx(abs(area), rel=1e-4)
    assert props["perimeter_m"] == pytest.approx(perimeter, rel=1e-4)


# -- 2. verify on shared walls ------------------------------------------------------


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:3857", "EPSG:32633"])
def test_verify_works_on_a_terrace_with_shared_walls(client, crs):
    body = {
        "route": _in(ROUTE, crs),
        "obstacles": _in(OBSTACLES, crs),
        "crs": crs,
        "options": {"verify": True},
    }
    d = _ok(_post(client, "/v1/tighten", body))["properties"]["diagnostics"]
    assert d["homotopy_verified"] is True
    assert abs(d["optimality_gap"]) < 1e-9


def _feature(ring, fid=None, holes=()):
    f = {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring, *holes]}}
    if fid is not None:
        f["id"] = fid
    return f


def _ll(xy, lon0=13.40, lat0=52.52):
    """Local metres to lon/lat, as OpenStreetMap rounds them."""
    return [[round(lon0 + x / 67_800.0, 7), round(lat0 + y / 111_300.0, 7)] for x, y in xy]


def _box(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]


ODD_SHAPES = {
    # A courtyard block: a ring of houses round a yard, as one polygon with a hole.
    "courtyard": [_feature(_ll(_box(0, 0, 40, 30)), "way/1", holes=[_ll(_box(10, 8, 30, 22))])],
    # Two footprints drawn over each other.
    "overlapping": [_feature(_ll(_box(0, 0, 25, 30))), _feature(_ll(_box(15, 5, 40, 25)))],
    # A bow tie: a ring that crosses itself.
    "self-intersecting": [_feature(_ll([[0, 0], [40, 30], [40, 0], [0, 30], [0, 0]]))],
    # A ring with two distinct points: A, A, B, A.
    "two-point ring": [_feature(_ll([[0, 0], [0, 0], [40, 30], [0, 0]]))],
    # A terrace with shared walls and a repeated node.
    "terrace": [_feature(_ll(_box(8 * k, 0, 8 * k + 8, 30))) for k in range(5)],
}


@pytest.mark.parametrize("case", list(ODD_SHAPES))
def test_verify_on_odd_real_world_shapes(client, case):
    feats = ODD_SHAPES[case]
    route = {
        "type": "LineString",
        "coordinates": _ll([[-10, -5], [20, -8], [50, -5], [55, 15], [50, 40], [-10, 40]]),
    }
    body = {"route": route, "obstacles": {"type": "FeatureCollection", "features": feats}}
    body["options"] = {"verify": True}
    doc = _ok(_post(client, "/v1/tighten", body))
    d = doc["properties"]["diagnostics"]
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) < 1e-9
    ruler = _local(13.40, 52.52)
    path = LineString(np.c_[ruler.transform(*np.asarray(doc["geometry"]["coordinates"]).T)])
    for f in feats:
        ring = np.asarray(f["geometry"]["coordinates"][0])
        poly = shapely.make_valid(Polygon(np.c_[ruler.transform(*ring.T)]))
        assert not path.relate_pattern(poly, "T********"), case
    if case in ("self-intersecting", "two-point ring"):
        assert any("repaired" in w for w in d["warnings"])


# -- 3. honest stop reasons ---------------------------------------------------------


def test_no_answer_claims_convergence_it_did_not_reach(client):
    body = {"route": ROUTE, "obstacles": OBSTACLES}
    taut = _ok(_post(client, "/v1/tighten", body))["properties"]["length_m"]
    claimed = stopped = 0
    for ms in range(1, 75):
        d_body = {**body, "options": {"deadline_ms": ms}}
        props = _ok(_post(client, "/v1/tighten", d_body))["properties"]
        d = props["diagnostics"]
        if d["converged"]:
            claimed += 1
            assert d["stop_reason"] == "converged"
            assert props["length_m"] == pytest.approx(taut, rel=1e-9), ms
        else:
            stopped += 1
            assert d["stop_reason"] == "deadline" and any("deadline" in w for w in d["warnings"])
            assert props["length_m"] >= taut * (1 - 1e-12)
    assert claimed + stopped == 74


# -- 4. input as GIS tools write it -------------------------------------------------


def _geopandas_route(*features):
    """A FeatureCollection as ``GeoDataFrame.to_json()`` writes it."""
    feats = [
        {"id": str(i), "type": "Feature", "properties": {"name": f"r{i}"}, "geometry": g, "bbox": None}
        for i, g in enumerate(features)
    ]
    return {"type": "FeatureCollection", "features": feats}


def test_a_route_as_a_feature_collection_of_one_feature(client):
    plain = _ok(_post(client, "/v1/tighten", {"route": ROUTE, "obstacles": OBSTACLES}))
    gdf = _geopandas_route(ROUTE["geometry"])
    doc = _ok(_post(client, "/v1/tighten", {"route": gdf, "obstacles": OBSTACLES}))
    assert doc["geometry"] == plain["geometry"]


def test_a_route_feature_collection_of_several_features_points_to_batches(client):
    gdf = _geopandas_route(ROUTE["geometry"], ROUTE["geometry"])
    r = _post(client, "/v1/tighten", {"route": gdf, "obstacles": OBSTACLES})
    assert r.status_code == 422
    doc = r.json()
    assert doc["errors"][0]["pointer"] == "/route/features"
    assert "holds 2 features" in doc["detail"] and "batch" in doc["detail"]


def test_a_connected_multilinestring_route_is_one_path(client):
    c = ROUTE["geometry"]["coordinates"]
    multi = {"type": "MultiLineString", "coordinates": [c[:10], c[9:30], c[29:]]}
    plain = _ok(_post(client, "/v1/tighten", {"route": ROUTE, "obstacles": OBSTACLES}))
    doc = _ok(_post(client, "/v1/tighten", {"route": multi, "obstacles": OBSTACLES}))
    assert doc["geometry"] == plain["geometry"]
    broken = {"type": "MultiLineString", "coordinates": [c[:10], c[10:]]}
    r = _post(client, "/v1/tighten", {"route": broken, "obstacles": OBSTACLES})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/route/coordinates/1/0"
    assert "not where part 0 ends" in r.json()["detail"]


def _gdal_crs(name):
    return {"type": "name", "properties": {"name": name}}


def test_the_legacy_crs_member_as_gdal_writes_it_is_honoured(client):
    crs = "EPSG:32633"
    obs, route = _in(OBSTACLES, crs), _in(ROUTE, crs)
    obs["crs"] = _gdal_crs("urn:ogc:def:crs:EPSG::32633")
    doc = _ok(_post(client, "/v1/tighten", {"route": route, "obstacles": obs}))
    assert doc["properties"]["diagnostics"]["crs"] == "EPSG:32633"
    explicit = _ok(
        _post(client, "/v1/tighten", {"route": route, "obstacles": _in(OBSTACLES, crs), "crs": crs})
    )
    assert doc["geometry"] == explicit["geometry"]


@pytest.mark.parametrize("where", ["body", "route"])
def test_a_conflicting_legacy_crs_is_422_naming_both(client, where):
    obs = _in(OBSTACLES, "EPSG:32633")
    obs["crs"] = _gdal_crs("urn:ogc:def:crs:EPSG::32633")
    body = {"route": _in(ROUTE, "EPSG:32633"), "obstacles": obs}
    if where == "body":
        body["crs"] = "EPSG:3857"
        first, second = "/crs", "/obstacles/crs"
    else:
        body["route"]["crs"] = _gdal_crs("urn:ogc:def:crs:EPSG::25833")
        first, second = "/route/crs", "/obstacles/crs"
    r = _post(client, "/v1/tighten", body)
    assert r.status_code == 422, r.text
    pointers = [e["pointer"] for e in r.json()["errors"]]
    assert set(pointers) == {first, second}
    assert "EPSG:32633" in r.json()["detail"]


def _house(x0=0.0, y0=0.0, w=20.0, h=12.0, fid="way/7"):
    return _feature(_ll(_box(x0, y0, x0 + w, y0 + h)), fid)


@pytest.mark.parametrize(
    ("start", "end"),
    [([0, 0], [60, 30]), ([10, 0], [60, 30]), ([-30, -20], [20, 6])],
    ids=["corner", "wall", "end-on-wall"],
)
def test_a_route_may_start_or_end_on_a_wall_or_corner(client, start, end):
    feats = [_house(), _house(30, 20, 10, 10, "way/8")]
    route = {"type": "LineString", "coordinates": _ll([start, [25, -15], [50, 15], end])}
    body = {
        "route": route,
        "obstacles": {"type": "FeatureCollection", "features": feats},
        "options": {"verify": True},
    }
    doc = _ok(_post(client, "/v1/tighten", body))
    assert doc["geometry"]["coordinates"][0] == route["coordinates"][0]
    assert doc["geometry"]["coordinates"][-1] == route["coordinates"][-1]
    ruler = _local(13.40, 52.52)
    path = LineString(np.c_[ruler.transform(*np.asarray(doc["geometry"]["coordinates"]).T)])
    for f in feats:
        poly = Polygon(np.c_[ruler.transform(*np.asarray(f["geometry"]["coordinates"][0]).T)])
        assert not path.relate_pattern(poly, "T********")


def test_messages_name_the_feature_id_and_use_the_request_crs(client):
    crs = "EPSG:3857"
    feats = [
        _house(),
        {
            "type": "Feature",
            "id": "tree/42",
            "properties": {},
            "geometry": {"type": "Point", "coordinates": _ll([[60, 5]])[0]},
        },
    ]
    # Straight through the tree, along its meridian.
    route = {"type": "LineString", "coordinates": _ll([[60, -20], [60, 30]])}
    body = {
        "route": _in(route, crs),
        "obstacles": _in({"type": "FeatureCollection", "features": feats}, crs),
        "crs": crs,
    }
    r = _post(client, "/v1/tighten", body)
    assert r.status_code == 422, r.text
    doc = r.json()
    assert "obstacle feature 1 (id 'tree/42')" in doc["detail"]
    assert "(EPSG:3857)" in doc["detail"]
    x, y = body["obstacles"]["features"][1]["geometry"]["coordinates"]
    assert f"[{x:.3f}, {y:.3f}]" in doc["detail"]
    assert {"/route", "/obstacles/features/1"} == {e["pointer"] for e in doc["errors"]}


# -- smooth and clearance -------------------------------------------------------------


def _clearance_on_the_ground(coords, feats):
    ruler = _local(13.40, 52.52)
    path = LineString(np.c_[ruler.transform(*np.asarray(coords).T)])
    return [
        path.distance(Polygon(np.c_[ruler.transform(*np.asarray(f["geometry"]["coordinates"][0]).T)]))
        for f in feats
    ]


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:3857"])
def test_smooth_pushes_a_route_out_to_the_clearance(client, crs):
    feats = [_house(0, 0, 20, 12, "way/1"), _house(30, 0, 20, 12, "way/2")]
    # Passes 1 m above both houses, on a definite side of each, with 2 m asked.
    route = {"type": "LineString", "coordinates": _ll([[-10, 13], [10, 13], [40, 13], [60, 13]])}
    body = {
        "route": _in(route, crs),
        "obstacles": _in({"type": "FeatureCollection", "features": feats}, crs),
        "crs": crs,
        "options": {"clearance_m": 2.0},
    }
    doc = _ok(_post(client, "/v1/smooth", body))
    coords = lonlat(doc["geometry"]["coordinates"], crs)
    # The ends stay where they are; within 2 m of them the clearance gives way.
    assert min(_clearance_on_the_ground(coords, feats)) >= 2.0
    assert any("pushed out" in w for w in doc["properties"]["diagnostics"]["warnings"])


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:3857"])
@pytest.mark.parametrize(("off", "clearance"), [(0.0, 2.0), (0.7, 2.0), (0.0, 0.0)])
def test_an_end_at_a_wall_lets_the_clearance_give_way_and_the_path_keeps_out_of_the_house(
    client, crs, off, clearance
):
    """A door: smooth and a plan start on a house's wall, or 0.7 m from it, with 2 m asked.  The
    start stays where it is, the clearance gives way near it (said), and the path leaves along
    the wall, never through the house, and keeps the clearance once it is 2.5 m from the start.
    (Smooth used to leave through the house and withhold its answer with a 500; a plan from the
    wall, which the plane puts a rounding error inside the house, was refused, with or without a
    clearance.)"""
    house = _house(0, 0, 20, 12, "way/1")
    start = _ll([[-off, 6]])[0]
    end = _ll([[-8, 25]])[0]
    feats = {"type": "FeatureCollection", "features": [house]}
    bodies = {
        "/v1/smooth": {"route": {"type": "LineString", "coordinates": [start, _ll([[-3, 20]])[0], end]}},
        "/v1/route": {"from": start, "to": _ll([[30, 6]])[0]},
    }
    ruler = _local(13.40, 52.52)
    walls = Polygon(np.c_[ruler.transform(*np.asarray(house["geometry"]["coordinates"][0]).T)])
    for path, body in bodies.items():
        body = {
            **_in(body, crs),
            "obstacles": _in(feats, crs),
            "crs": crs,
            "options": {"clearance_m": clearance},
        }
        doc = _ok(_post(client, path, body))
        feature = doc["features"][0] if path == "/v1/route" else doc
        coords = lonlat(feature["geometry"]["coordinates"], crs)
        assert np.allclose(coords[0], start, atol=1e-9)
        said = feature["properties"]["diagnostics"]["warnings"]
        end = "from" if path == "/v1/route" else "the route's start"  # each in the request's terms
        gives = [
            w
            for w in said
            if w.startswith(f"{end} lies within the clearance of obstacle feature 0 (id 'way/1')")
        ]
        assert len(gives) == (1 if clearance else 0), said
        line = LineString(np.c_[ruler.transform(*np.asarray(coords).T)])
        assert line.intersection(walls).length < 1e-6, path  # along the wall at most, never in
        p0 = np.asarray(line.coords[0])
        far = [q for q in line.coords if np.hypot(*(np.asarray(q) - p0)) > 2.5]
        assert far and min(walls.distance(shapely.Point(q)) for q in far) >= clearance * (1 - 1e-6), path


def test_smooth_refuses_a_gap_narrower_than_twice_the_clearance(client):
    feats = [_house(0, 0, 20, 12, "way/1"), _house(23, 0, 20, 12, "way/2")]
    route = {"type": "LineString", "coordinates": _ll([[21.5, -20], [21.5, 30]])}
    body = {
        "route": route,
        "obstacles": {"type": "FeatureCollection", "features": feats},
        "options": {"clearance_m": 2.0},
    }
    r = _post(client, "/v1/smooth", body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "obstacle feature 0 (id 'way/1')" in detail and "obstacle feature 1 (id 'way/2')" in detail
    assert "3 m apart" in detail and "twice clearance_m (4 m)" in detail
    assert r.json()["errors"][0]["pointer"] == "/options/clearance_m"


def test_a_batch_says_a_clearance_that_cannot_be_kept_where_the_route_or_the_batch_gave_it(client):
    """A route's own ston_options clearance is pointed at there; the batch's, at the batch's options."""
    feats = [_house(0, 0, 20, 12, "way/1"), _house(23, 0, 20, 12, "way/2")]
    line = {"type": "LineString", "coordinates": _ll([[21.5, -20], [21.5, 30]])}
    own = {"type": "Feature", "properties": {"ston_options": {"clearance_m": 2.0}}, "geometry": line}
    shared = {"type": "Feature", "properties": {}, "geometry": line}
    body = {
        "routes": {"type": "FeatureCollection", "features": [own, shared]},
        "obstacles": {"type": "FeatureCollection", "features": feats},
        "options": {"clearance_m": 1.8},
    }
    r = _post(client, "/v1/smooth/batch", body)
    assert r.status_code == 200, r.text
    first, second = (f["properties"]["problem"] for f in r.json()["features"])
    assert first["title"] == second["title"] == "Clearance cannot be kept"
    assert first["errors"][0]["pointer"] == "/routes/features/0/properties/ston_options/clearance_m"
    assert second["errors"][0]["pointer"] == "/options/clearance_m"


def test_the_legacy_crs_member_names_the_hull_points_crs_too(client):
    pts = _in({"type": "MultiPoint", "coordinates": np.vstack(_polygons(OBSTACLES)).tolist()}, "EPSG:32633")
    legacy = {**pts, "crs": _gdal_crs("urn:ogc:def:crs:EPSG::32633")}
    a = _ok(_post(client, "/v1/hull", {"points": legacy}))
    b = _ok(_post(client, "/v1/hull", {"points": pts, "crs": "EPSG:32633"}))
    assert a["geometry"] == b["geometry"] and a["properties"]["diagnostics"]["crs"] == "EPSG:32633"


def test_collinear_corners_converge(client):
    """Row houses along a street put many obstacle corners on one line.  A
    processor there could be retired and put back sweep after sweep, moving
    the string by nothing, and the run never converged (it hit the
    deadline).  Churn that moves the string less than the tolerance is
    convergence (eq. 6)."""
    body = json.loads((Path(__file__).parent / "data" / "collinear-corners.json").read_text())
    body["options"] = {"densify_m": 1.0, "deadline_ms": 20_000}
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    d = r.json()["properties"]["diagnostics"]
    assert d["stop_reason"] == "converged" and d["sweeps"] < 20, (d["stop_reason"], d["sweeps"])
    assert d["processors"]["final"] < d["processors"]["initial"]
    body["options"]["verify"] = True
    exact = client.post("/v1/tighten", json=body).json()["properties"]["diagnostics"]
    assert exact["homotopy_verified"] is True and abs(exact["optimality_gap"]) < 1e-9


def test_real_openstreetmap_buildings_tighten_exactly(client):
    """examples/osm-finland: real footprints as OpenStreetMap draws them
    (shared walls, odd vertices, a mended ring) and a real street."""
    ex = Path(__file__).resolve().parents[2] / "examples" / "osm-finland"
    body = {
        "route": json.loads((ex / "route.geojson").read_text()),
        "obstacles": json.loads((ex / "obstacles.geojson").read_text()),
        "options": {"verify": True},
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    p = r.json()["properties"]
    d = p["diagnostics"]
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) < 1e-9
    assert p["length_m"] < p["input_length_m"]
    smooth = client.post("/v1/smooth", json={**body, "options": {"clearance_m": 2.0}})
    assert smooth.status_code == 200, smooth.text
