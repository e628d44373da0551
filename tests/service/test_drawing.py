"""Answers that draw right: points along each geodesic, the antimeridian cut where the geodesic crosses.

Ocean routes run among Natural Earth's 1:110m countries (geopandas' copy),
sent inline as the obstacles.  Each drawn chord is checked against its
geodesic in a gnomonic plane centred on it (where geodesics are straight),
straight in lon/lat and straight in Web Mercator alike.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import orjson
import pyogrio.raw
import pytest
import shapely
from pyproj import Geod, Transformer

from service.pipeline.options import DRAW_TOLERANCE_M
from service.web.schemas import EXAMPLE_TIGHTEN

from .. import datasets

GEOD = Geod(ellps="WGS84")
R = 6378137.0  # Web Mercator's sphere


@cache
def land() -> list[dict]:
    _, _, wkb, _ = pyogrio.raw.read(datasets.path("naturalearth"))
    return [
        {"type": "Feature", "geometry": orjson.loads(shapely.to_geojson(g)), "properties": {}}
        for g in shapely.from_wkb(wkb)
    ]


def _solve(client, coords, **options):
    body = {
        "route": {"type": "LineString", "coordinates": coords},
        "obstacles": {"type": "FeatureCollection", "features": land()},
        "options": options,
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def _parts(geometry) -> list[np.ndarray]:
    if geometry["type"] == "LineString":
        return [np.asarray(geometry["coordinates"])]
    return [np.asarray(p) for p in geometry["coordinates"]]


def _mercator(ll: np.ndarray) -> np.ndarray:
    return np.column_stack(
        [np.radians(ll[:, 0]) * R, R * np.log(np.tan(np.pi / 4 + np.radians(ll[:, 1]) / 2))]
    )


def _lonlat(xy: np.ndarray) -> np.ndarray:
    return np.column_stack(
        [np.degrees(xy[:, 0] / R), np.degrees(2 * np.arctan(np.exp(xy[:, 1] / R)) - np.pi / 2)]
    )


def _worst_stray(a: np.ndarray, b: np.ndarray) -> float:
    """Metres the straight lines from each a to each b, in lon/lat and in Web Mercator, stray from
    the geodesic between them at most.  Measured in the azimuthal equidistant plane centred on
    the geodesic's midpoint M: a geodesic through M is straight there, so a point's distance to
    the line through A and B is its distance to the geodesic, to well under a millimetre over
    these chords."""
    az, _, dist = GEOD.inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    m = np.column_stack(GEOD.fwd(a[:, 0], a[:, 1], az, np.asarray(dist) / 2)[:2])
    bu = b.copy()
    bu[:, 0] = a[:, 0] + (b[:, 0] - a[:, 0] + 180) % 360 - 180
    ma, mb = _mercator(a), _mercator(bu)

    def plane(pts: np.ndarray) -> np.ndarray:
        z, _, r = GEOD.inv(m[:, 0], m[:, 1], pts[:, 0], pts[:, 1])
        z = np.radians(z)
        return np.column_stack([r * np.sin(z), r * np.cos(z)])

    pa, pb = plane(a), plane(b)
    d = (pb - pa) / np.linalg.norm(pb - pa, axis=1)[:, None]
    worst = 0.0
    # Web Mercator ends at ±85.05°: beyond it a web map draws nothing, and only lon/lat counts.
    drawn = np.maximum(np.abs(a[:, 1]), np.abs(b[:, 1])) <= 85.0511287798066
    for t in np.linspace(0, 1, 9)[1:-1]:
        for pts, where in ((a + t * (bu - a), slice(None)), (_lonlat(ma + t * (mb - ma)), drawn)):
            rel = plane(pts) - pa
            off = np.abs(rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0])[where]
            worst = max(worst, float(np.max(off, initial=0.0)))
    return worst


def _chords(parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return np.vstack([p[:-1] for p in parts]), np.vstack([p[1:] for p in parts])


# A route at sea from off Lisbon to off New York, and one from off Tokyo across the
# antimeridian to off Washington state, each drawn by hand with a few vertices.
ATLANTIC = [[-9.8, 38.6], [-30.0, 40.0], [-60.0, 38.0], [-73.0, 39.8]]
PACIFIC = [[141.0, 34.5], [165.0, 42.0], [-170.0, 47.0], [-145.0, 48.0], [-125.5, 47.5]]
# Off Panama across the Pacific to the Celebes Sea: 17 500 km, 85 degrees from its centre,
# beyond one gnomonic plane (tests/service/test_pieces.py).
PANAMA_CELEBES = [
    [-80.0, 6.5], [-90, 5], [-110, 2], [-130, 0], [-150, -2], [-170, -3], [175, -2],
    [160, 3], [145, 5], [130, 4], [122, 4],
]  # fmt: skip


@pytest.mark.parametrize("coords", [ATLANTIC, PACIFIC], ids=["atlantic", "pacific"])
def test_each_drawn_chord_stays_on_its_geodesic_and_off_land(client, coords):
    doc = _solve(client, coords)
    parts = _parts(doc["geometry"])
    flat = np.vstack(parts)
    bends = doc["properties"]["bends"]
    assert bends[0] == 0 and bends[-1] == len(flat) - 1 and bends == sorted(bends)
    assert len(flat) > 10 * len(bends)  # ocean geodesics bend: points were added
    worst = _worst_stray(*_chords(parts))
    assert worst <= DRAW_TOLERANCE_M * 1.05, worst
    # The positions lie on the answer's geodesics: their geodesic lengths add up to length_m.
    total = sum(float(GEOD.line_length(p[:, 0], p[:, 1])) for p in parts)
    assert total == pytest.approx(doc["properties"]["length_m"], rel=1e-9, abs=1e-3)
    # Drawn as a web map draws it, straight in lon/lat between positions, it enters no land
    # (deeper than a centimetre: the answer bends at coastline vertices, on them).
    drawn = shapely.MultiLineString([p.tolist() for p in parts])
    for f in land():
        inner = shapely.geometry.shape(f["geometry"]).buffer(-1e-7)
        assert not drawn.intersects(inner), f


def test_the_antimeridian_is_cut_where_the_geodesic_crosses(client):
    doc = _solve(client, PACIFIC)
    assert doc["geometry"]["type"] == "MultiLineString"
    west, east = doc["geometry"]["coordinates"]
    (lon_w, lat_w), (lon_e, lat_e) = west[-1], east[0]
    assert (lon_w, lon_e) == (180.0, -180.0) and lat_w == lat_e
    # The geodesic through the positions either side of the cut, followed independently.
    p, q = west[-2], east[1]
    az, _, dist = GEOD.inv(p[0], p[1], q[0], q[1])
    s = np.linspace(0, dist, 200_001)
    lon, lat, _ = GEOD.fwd(np.full_like(s, p[0]), np.full_like(s, p[1]), np.full_like(s, az), s)
    k = int(np.argmax(np.asarray(lon) < 0))
    assert abs(lat[k] - lat_w) < 1e-5, (lat[k], lat_w)
    # The bends' indices count through both parts.
    flat = west + east
    assert all(-180 <= flat[i][0] <= 180 for i in doc["properties"]["bends"])


def test_draw_bends_gives_the_bends_alone_and_the_same_length(client):
    dense = _solve(client, ATLANTIC)
    bends = _solve(client, ATLANTIC, draw="bends")
    flat = np.vstack(_parts(dense["geometry"]))
    only = np.vstack(_parts(bends["geometry"]))
    assert bends["properties"]["bends"] == list(range(len(only)))
    assert np.array_equal(flat[dense["properties"]["bends"]], only)
    assert dense["properties"]["length_m"] == bends["properties"]["length_m"]
    # The check above is no formality: the bends alone, drawn straight, stray by kilometres.
    assert _worst_stray(only[:-1], only[1:]) > 10_000
    # A coarser tolerance draws with fewer points.
    coarse = _solve(client, ATLANTIC, draw_tolerance_m=50.0)
    assert len(np.vstack(_parts(coarse["geometry"]))) < len(flat) / 5


def test_city_answers_gain_no_points(client):
    doc = client.post("/v1/tighten", json=EXAMPLE_TIGHTEN).json()
    coords = doc["geometry"]["coordinates"]
    assert doc["properties"]["bends"] == list(range(len(coords)))


def test_a_projected_request_draws_straight_in_its_own_crs(client):
    # Web Mercator sent, as a web map's own coordinates: chords straight in EPSG:3857.
    to = Transformer.from_crs("OGC:CRS84", "EPSG:3857", always_xy=True)
    xy = np.column_stack(to.transform(*np.asarray(ATLANTIC).T)).tolist()
    body = {
        "route": {"type": "LineString", "coordinates": xy},
        "obstacles": {"type": "FeatureCollection", "features": land()},
        "crs": "EPSG:3857",
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    doc = r.json()
    pts = np.asarray(doc["geometry"]["coordinates"])
    ll = np.column_stack(to.transform(pts[:, 0], pts[:, 1], direction="INVERSE"))
    worst = _worst_stray(ll[:-1], ll[1:])
    assert worst <= DRAW_TOLERANCE_M * 1.05 and len(pts) > 10 * len(doc["properties"]["bends"])


def test_an_answer_sent_back_as_the_route_gives_the_same_answer(client):
    first = _solve(client, ATLANTIC)
    again = _solve(client, np.vstack(_parts(first["geometry"])).tolist())
    assert math.isclose(again["properties"]["length_m"], first["properties"]["length_m"], abs_tol=1.0)
    a = np.vstack(_parts(first["geometry"]))[first["properties"]["bends"]]
    b = np.vstack(_parts(again["geometry"]))[again["properties"]["bends"]]
    assert len(a) == len(b)
    _, _, d = GEOD.inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    assert float(np.max(d)) < 1.0


def test_over_a_pole_it_draws_and_past_its_budget_it_says_so(client, monkeypatch):
    from service.geo import drawing

    body = {
        "route": {"type": "LineString", "coordinates": [[0.0, 80.0], [90.0, 86.0], [180.0, 80.0]]},
        "obstacles": {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [45.0, 89.0]},
                    "properties": {},
                }
            ],
        },
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    parts = _parts(r.json()["geometry"])
    assert _worst_stray(*_chords(parts)) <= DRAW_TOLERANCE_M * 1.05
    assert not r.json()["properties"]["diagnostics"]["warnings"]
    # A drawing that would need more positions than it may have stops, and says how far it strays.
    monkeypatch.setattr(drawing, "MAX_POINTS", 300)
    doc = client.post("/v1/tighten", json=body).json()
    n = sum(len(p) for p in _parts(doc["geometry"]))
    assert n <= 300
    (warning,) = doc["properties"]["diagnostics"]["warnings"]
    assert "drawing stopped" in warning and "the bends are exact" in warning


def test_land_far_away_does_not_change_the_answer(client):
    every = _solve(client, PACIFIC)
    # The same route with only the land of the North Pacific's rim: the plane is the route's.
    rim = [
        f
        for f in land()
        if shapely.geometry.shape(f["geometry"]).intersects(shapely.box(120, 20, 180, 70))
        or shapely.geometry.shape(f["geometry"]).intersects(shapely.box(-180, 20, -110, 70))
    ]
    body = {
        "route": {"type": "LineString", "coordinates": PACIFIC},
        "obstacles": {"type": "FeatureCollection", "features": rim},
    }
    some = client.post("/v1/tighten", json=body).json()
    assert len(rim) < len(land()) / 3
    # To the core's convergence (its stopping rule scales with the obstacles' extent): micrometres.
    assert some["properties"]["length_m"] == pytest.approx(every["properties"]["length_m"], abs=1e-3)
    a = np.vstack(_parts(some["geometry"]))[some["properties"]["bends"]]
    b = np.vstack(_parts(every["geometry"]))[every["properties"]["bends"]]
    _, _, d = GEOD.inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    assert len(a) == len(b) and float(np.max(d)) < 1e-3


# Off Brest, round the Cape of Good Hope, to off Mumbai: 19 000 km with Natural Earth's whole
# world sent.  Russia and Antarctica reach 144 degrees from the route's centre.
CAPE = [
    [-6.0, 48.0], [-12, 43], [-20, 30], [-25, 15], [-18, 5], [5, -10], [10, -25], [18, -37],
    [35, -37], [50, -28], [60, -10], [66, 10], [72.5, 18.8],
]  # fmt: skip


def test_a_continent_sent_whole_is_cut_to_the_routes_cap_and_the_plane_is_the_routes(client):
    doc = _solve(client, CAPE)
    d = doc["properties"]["diagnostics"]
    assert d["working_crs"].startswith("+proj=gnom")
    assert "obstacle features reaching beyond the route's cap" in d["working_crs_reason"]
    drawn = shapely.MultiLineString([p.tolist() for p in _parts(doc["geometry"])])
    for f in land():
        assert not drawn.intersects(shapely.geometry.shape(f["geometry"]).buffer(-1e-7)), f


def _visibility_length(working: str, route: list[list[float]]) -> float:
    """The shortest path among the land's vertices by an independent visibility graph in the
    answer's gnomonic plane, as a geodesic length in metres."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    to = Transformer.from_crs("OGC:CRS84", working, always_xy=True)

    def plane(g):
        return shapely.transform(g, lambda xy: np.column_stack(to.transform(xy[:, 0], xy[:, 1])))

    # The path lies in the route's hull in the plane: it is kept within that hull grown by
    # 100 km, and the land is cut to it grown by 200 km, so the path never runs along the cut.
    # (The land goes to the plane from within 10 degrees of the lon/lat hull, which holds those.)
    rh = shapely.MultiPoint(np.column_stack(to.transform(*np.asarray(route).T))).convex_hull
    room, cut = rh.buffer(100_000), rh.buffer(200_000)
    near = shapely.LineString(route).convex_hull.buffer(10)
    polys = [
        plane(g.intersection(near)).intersection(cut)
        for f in land()
        if (g := shapely.geometry.shape(f["geometry"])).intersects(near)
    ]
    polys = [p for g in polys for p in shapely.get_parts(g) if p.geom_type == "Polygon" and not p.is_empty]
    inner = shapely.union_all(polys).buffer(-1e-3)  # neighbouring countries share their borders
    tree_pts = np.unique(np.vstack([shapely.get_coordinates(p.exterior)[:-1] for p in polys]), axis=0)
    ends = np.column_stack(to.transform(*np.asarray([route[0], route[-1]]).T))
    pts = np.vstack([ends, tree_pts])
    i, j = np.triu_indices(len(pts), 1)
    segs = shapely.linestrings(np.stack([pts[i], pts[j]], axis=1))
    ok = ~shapely.intersects(segs, inner) & shapely.covered_by(segs, room)
    w = np.hypot(*(pts[i[ok]] - pts[j[ok]]).T)
    n = len(pts)
    g = coo_matrix((np.r_[w, w], (np.r_[i[ok], j[ok]], np.r_[j[ok], i[ok]])), shape=(n, n)).tocsr()
    _, pred = dijkstra(g, indices=0, return_predecessors=True)
    path, k = [1], 1
    while k != 0:
        k = int(pred[k])
        path.append(k)
    ll = np.column_stack(to.transform(*pts[path[::-1]].T, direction="INVERSE"))
    return float(GEOD.line_length(ll[:, 0], ll[:, 1]))


def test_an_ocean_answer_is_the_shortest_path_of_an_independent_visibility_graph(client):
    doc = _solve(client, ATLANTIC)
    ref = _visibility_length(doc["properties"]["diagnostics"]["working_crs"], ATLANTIC)
    assert doc["properties"]["length_m"] == pytest.approx(ref, abs=0.05)
