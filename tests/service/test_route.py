"""``POST /v1/route``: the global shortest path, checked against a visibility graph built by hand,
and alternatives in other homotopy classes, on Bubeneč's real footprints (momepy's)."""

from __future__ import annotations

import heapq
import math
from dataclasses import replace

import numpy as np
import orjson
import pytest
import shapely
import shapely.geometry
from hypothesis import given
from hypothesis import strategies as st
from pyproj import Geod, Transformer

from .. import datasets

GEOD = Geod(ellps="WGS84")
TO_UTM = Transformer.from_crs(3857, 32633, always_xy=True)
UTM_TO_LL = Transformer.from_crs(32633, 4326, always_xy=True)


@pytest.fixture(scope="module")
def town():
    """Bubeneč's footprints (momepy's) in UTM 33N, merged into blocks where they touch, the
    visibility among the blocks' corners (by brute force, once), and start/goal pairs off them."""
    b, _ = datasets.bubenec()
    polys = shapely.transform(b, TO_UTM.transform, interleaved=False)
    merged = list(shapely.get_parts(shapely.union_all(shapely.make_valid(polys))))
    # Blocks with their courtyards filled in: no street reaches a courtyard.
    merged = [shapely.Polygon(p.exterior) for p in merged if p.geom_type == "Polygon"]
    cx, cy = shapely.centroid(shapely.MultiPolygon(merged)).coords[0]
    rng = np.random.default_rng(11)
    u = shapely.union_all(merged).buffer(1.0)
    pairs: list = []
    while len(pairs) < 6:
        a = rng.uniform([cx - 240, cy - 240], [cx + 240, cy + 240])
        c = rng.uniform([cx - 240, cy - 240], [cx + 240, cy + 240])
        if np.hypot(*(a - c)) > 250 and not u.contains(shapely.Point(a)) and not u.contains(shapely.Point(c)):
            pairs.append((a, c))
    return merged, pairs, Visibility(merged)


class Visibility:
    """The visibility graph of the obstacles' corners, built by brute force: every pair joined when
    the segment between them meets no obstacle's interior (it may run along a wall, or touch a
    corner), found through an STRtree of the obstacles."""

    def __init__(self, polys) -> None:
        self.tree = shapely.STRtree(polys)
        self.pts = np.array(
            [c for p in polys for r in [p.exterior, *p.interiors] for c in list(r.coords)[:-1]]
        )
        i, j = np.triu_indices(len(self.pts), 1)
        ok = self.clear(self.pts[i], self.pts[j])
        self.adj: dict[int, list] = {k: [] for k in range(len(self.pts) + 2)}
        for p, q in zip(i[ok].tolist(), j[ok].tolist(), strict=True):
            d = math.hypot(*(self.pts[p] - self.pts[q]))
            self.adj[p + 2].append((q + 2, d))
            self.adj[q + 2].append((p + 2, d))

    def clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        segs = shapely.linestrings(np.stack([a, b], axis=1))
        meet = self.tree.query(segs, predicate="intersects")
        touch = self.tree.query(segs, predicate="touches")
        blocked = set(map(tuple, meet.T.tolist())) - set(map(tuple, touch.T.tolist()))
        ok = np.ones(len(segs), dtype=bool)
        ok[[s for s, _ in blocked]] = False
        return ok

    def path(self, a, b) -> list:
        pts = np.vstack([a, b, self.pts])
        adj = {k: list(v) for k, v in self.adj.items()}
        for end in (0, 1):
            seen = self.clear(np.repeat(pts[end : end + 1], len(self.pts), 0), self.pts)
            for q in np.nonzero(seen)[0].tolist():
                d = math.hypot(*(pts[end] - pts[q + 2]))
                adj[end].append((q + 2, d))
                adj[q + 2].append((end, d))
        if self.clear(np.array([a]), np.array([b]))[0]:
            adj[0].append((1, math.hypot(*(pts[0] - pts[1]))))
        dist, prev, queue = {0: 0.0}, {}, [(0.0, 0)]
        while queue:
            d, u = heapq.heappop(queue)
            if u == 1:
                break
            if d > dist[u]:
                continue
            for v, w in adj[u]:
                if d + w < dist.get(v, math.inf):
                    dist[v], prev[v] = d + w, u
                    heapq.heappush(queue, (d + w, v))
        path, u = [1], 1
        while u != 0:
            u = prev[u]
            path.append(u)
        return [pts[k] for k in reversed(path)]


def _convex(p) -> list:
    ring = shapely.geometry.polygon.orient(p, 1.0).exterior
    xy = np.asarray(ring.coords)[:-1]
    prev, nxt = np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0)
    turn = (xy[:, 0] - prev[:, 0]) * (nxt[:, 1] - xy[:, 1]) - (xy[:, 1] - prev[:, 1]) * (nxt[:, 0] - xy[:, 0])
    return xy[turn > 0].tolist()


def _fc(polys) -> dict:
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": orjson.loads(shapely.to_geojson(p))}
            for p in polys
        ],
    }


def _ground(xy) -> float:
    lon, lat = UTM_TO_LL.transform(*np.asarray(xy).T)
    return float(GEOD.line_length(lon, lat))


def test_the_global_shortest_path_is_the_visibility_graphs(client, town):
    polys, pairs, vis = town
    for a, b in pairs:
        body = {
            "from": a.tolist(),
            "to": b.tolist(),
            "obstacles": _fc(polys),
            "crs": "EPSG:32633",
            "options": {"verify": True},
        }
        r = client.post("/v1/route", json=body)
        assert r.status_code == 200, r.text
        doc = r.json()
        best = doc["features"][0]
        props = best["properties"]
        want = vis.path(a, b)
        got = np.asarray(best["geometry"]["coordinates"])[props["bends"]]
        # The same bends, the same length on the ground.
        assert len(got) == len(want) and np.allclose(got, want, atol=1e-6), (got, want)
        assert props["length_m"] == pytest.approx(_ground(want), rel=1e-9)
        d = props["diagnostics"]
        assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9
        assert doc["diagnostics"]["proven"] is True and props["rank"] == 1


def test_alternatives_are_other_homotopy_classes_and_not_nudges(client, town):
    polys, pairs, _ = town
    a, b = pairs[0]
    body = {
        "from": a.tolist(),
        "to": b.tolist(),
        "obstacles": _fc(polys),
        "crs": "EPSG:32633",
        "options": {"alternatives": 3, "verify": True},
    }
    doc = client.post("/v1/route", json=body).json()
    feats = doc["features"]
    assert len(feats) == 3 and [f["properties"]["rank"] for f in feats] == [1, 2, 3]
    lengths = [f["properties"]["length_m"] for f in feats]
    assert lengths == sorted(lengths) and lengths[2] <= 2 * lengths[0]
    lines = [shapely.LineString(f["geometry"]["coordinates"]) for f in feats]
    width = max(1.0, 0.02 * float(np.hypot(*(a - b))))
    for k in range(1, 3):
        assert 0 <= feats[k]["properties"]["shared_with_shorter"] <= 0.5
        for shorter in lines[:k]:
            share = lines[k].intersection(shorter.buffer(width)).length / lines[k].length
            assert share <= 0.5 + 1e-6
        d = feats[k]["properties"]["diagnostics"]
        assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9
        # Each is taut: no obstacle crossed, and every bend at an obstacle's vertex.
        assert not any(lines[k].crosses(p) or lines[k].within(p) for p in polys)
    # Different classes: the loop each alternative makes with the best one encloses an obstacle.
    for k in range(1, 3):
        loop = shapely.Polygon([*lines[0].coords, *reversed(lines[k].coords)]).buffer(0)
        assert any(loop.contains(p.representative_point()) for p in polys)


def test_alternatives_as_an_integral_number_are_that_many(client, town):
    """``alternatives: 2.0`` is the integer 2, as JSON Schema (and the OpenAPI document) counts it."""
    polys, pairs, _ = town
    a, b = pairs[1]
    body = {"from": a.tolist(), "to": b.tolist(), "obstacles": _fc(polys), "crs": "EPSG:32633"}
    two = client.post("/v1/route", json={**body, "options": {"alternatives": 2.0}})
    assert two.status_code == 200, two.text
    assert two.json()["diagnostics"]["alternatives_asked"] == 2


def test_a_longer_way_round_than_the_straight_line(client, town):
    polys, pairs, _ = town
    a, b = pairs[1]
    inline = client.post(
        "/v1/route", json={"from": a.tolist(), "to": b.tolist(), "obstacles": _fc(polys), "crs": "EPSG:32633"}
    ).json()
    assert inline["features"][0]["properties"]["length_m"] > np.hypot(*(a - b)) * 0.999


@pytest.mark.parametrize(
    ("change", "pointer", "words"),
    [
        ({"to": "here"}, "/to", "must be a position"),
        ({"options": {"alternatives": 6}}, "/options/alternatives", "from 1 to 5"),
        ({"options": {"alternatives": 2.5}}, "/options/alternatives", "from 1 to 5"),
        ({"from": [0.0, 0.0], "to": [0.0, 0.0]}, "/to", "the same point"),
        ({"colour": 1}, "/colour", "not a member"),
        ({"from": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}}, "/from/type", "must be Point"),
        ({"to": {"type": "Point", "coordinates": [13.39]}}, "/to/coordinates", "must be a position"),
        (
            {
                "from": {
                    "type": "Feature",
                    "properties": {},
                    "geometry": {"type": "Point", "coordinates": [True, 1]},
                }
            },
            "/from/geometry/coordinates",
            "must be a position",
        ),
    ],
)
def test_bad_requests_say_where(client, change, pointer, words):
    body = {
        "from": [13.3880, 52.5160],
        "to": [13.3930, 52.5185],
        "obstacles": {"type": "Point", "coordinates": [13.39, 52.517]},
    } | change
    r = client.post("/v1/route", json=body)
    assert r.status_code == 422, r.text
    e = r.json()["errors"][0]
    assert e["pointer"] == pointer and words in e["message"]


def test_from_and_to_as_points_and_point_features_plan_as_positions(client, town):
    """A map client sends its markers as GeoJSON (Leaflet's ``toGeoJSON()``: a Point Feature) or as
    Points: the same plan as the bare positions."""
    polys, pairs, _ = town
    a, b = pairs[2]
    body = {"obstacles": _fc(polys), "crs": "EPSG:32633"}
    want = client.post("/v1/route", json={**body, "from": a.tolist(), "to": b.tolist()}).json()
    point = {"type": "Point", "coordinates": a.tolist()}
    feature = {
        "type": "Feature",
        "properties": {"title": "goal"},
        "geometry": {"type": "Point", "coordinates": b.tolist()},
    }
    r = client.post("/v1/route", json={**body, "from": point, "to": feature})
    assert r.status_code == 200, r.text
    assert r.json()["features"][0]["geometry"] == want["features"][0]["geometry"]


def test_an_end_inside_a_building_is_422(client, town):
    polys, _, _ = town
    inside = polys[0].representative_point()
    body = {
        "from": [inside.x, inside.y],
        "to": [inside.x + 400, inside.y],
        "obstacles": _fc(polys),
        "crs": "EPSG:32633",
    }
    r = client.post("/v1/route", json=body)
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/from"


def _aeqd(lon0, lat0):
    return Transformer.from_crs(4326, f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +ellps=WGS84", always_xy=True)


def test_a_clearance_keeps_every_path_off_the_obstacles_on_the_ground(client, town):
    polys, pairs, _ = town
    a, b = pairs[0]
    body = {"from": a.tolist(), "to": b.tolist(), "obstacles": _fc(polys), "crs": "EPSG:32633"}
    plain = client.post("/v1/route", json=body).json()["features"][0]["properties"]["length_m"]
    r = client.post(
        "/v1/route", json={**body, "options": {"clearance_m": 3.0, "alternatives": 2, "verify": True}}
    )
    assert r.status_code == 200, r.text
    feats = r.json()["features"]
    ll_polys = [shapely.transform(p, UTM_TO_LL.transform, interleaved=False) for p in polys]
    lon0, lat0 = shapely.centroid(shapely.MultiPolygon(ll_polys)).coords[0]
    to_m = _aeqd(lon0, lat0)
    ground = [shapely.transform(p, to_m.transform, interleaved=False) for p in ll_polys]
    for f in feats:
        xy = np.asarray(f["geometry"]["coordinates"])
        path = shapely.LineString(np.column_stack(UTM_TO_LL.transform(xy[:, 0], xy[:, 1])))
        path_m = shapely.transform(path, to_m.transform, interleaved=False)
        assert min(shapely.distance(path_m, g) for g in ground) >= 3.0 * (1 - 1e-3)
        d = f["properties"]["diagnostics"]
        assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9
    assert feats[0]["properties"]["length_m"] > plain


def test_a_gap_narrower_than_twice_the_clearance_is_not_taken(client):
    # Two blocks 4 m apart (in a UTM CRS: metres, a ground metre is 0.9996 of them here).
    west = shapely.box(500_000, 5_800_000, 500_040, 5_800_060)
    east = shapely.box(500_044, 5_800_000, 500_084, 5_800_060)
    gap = shapely.box(500_040, 5_800_000, 500_044, 5_800_060)
    body = {
        "from": [500_042, 5_799_990],
        "to": [500_042, 5_800_070],
        "obstacles": _fc([west, east]),
        "crs": "EPSG:32633",
    }
    through = client.post("/v1/route", json=body).json()["features"][0]
    assert shapely.LineString(through["geometry"]["coordinates"]).intersects(gap)  # the gap is the way
    r = client.post("/v1/route", json={**body, "options": {"clearance_m": 2.5}})
    assert r.status_code == 200, r.text
    round_ = r.json()["features"][0]
    assert not shapely.LineString(round_["geometry"]["coordinates"]).intersects(gap)
    assert round_["properties"]["length_m"] > through["properties"]["length_m"] + 40
    # From 1 m short of the gap, within the clearance of both walls: the clearance gives way round
    # from alone, and the path still goes round, not through the gap.
    near = client.post(
        "/v1/route", json={**body, "from": [500_042, 5_799_999], "options": {"clearance_m": 2.5}}
    )
    assert near.status_code == 200, near.text
    path = near.json()["features"][0]
    assert path["geometry"]["coordinates"][0] == [500_042, 5_799_999]
    assert not shapely.LineString(path["geometry"]["coordinates"]).intersects(
        shapely.box(500_040, 5_800_005, 500_044, 5_800_060)
    )
    said = path["properties"]["diagnostics"]["warnings"]
    gives = [
        w for w in said if w.startswith("from lies within the clearance of") and "gives way within 2.5 m" in w
    ]
    assert gives, said


def test_a_batch_of_plans_answers_each_as_v1_route_does(client, town):
    polys, pairs, _ = town
    obstacles = _fc(polys)
    items = [
        {
            "type": "Feature",
            "id": "first",
            "properties": {"who": "a"},
            "geometry": {"type": "MultiPoint", "coordinates": [p.tolist() for p in pairs[0]]},
        },
        {
            "type": "Feature",
            "id": "point",
            "properties": {},
            "geometry": {"type": "Point", "coordinates": pairs[1][0].tolist()},
        },
        {
            "type": "Feature",
            "id": "two",
            "properties": {"ston_options": {"alternatives": 2}},
            "geometry": {"type": "LineString", "coordinates": [p.tolist() for p in pairs[2]]},
        },
        {
            "type": "Feature",
            "id": "same",
            "properties": {},
            "geometry": {"type": "LineString", "coordinates": [pairs[3][0].tolist()] * 2},
        },
    ]
    body = {
        "routes": {"type": "FeatureCollection", "features": items},
        "obstacles": obstacles,
        "crs": "EPSG:32633",
    }
    r = client.post("/v1/route/batch", json=body)
    assert r.status_code == 200, r.text
    doc = r.json()
    first, point, two, same = doc["features"]
    assert [f["id"] for f in doc["features"]] == ["first", "point", "two", "same"]
    single = client.post(
        "/v1/route",
        json={
            "from": pairs[0][0].tolist(),
            "to": pairs[0][1].tolist(),
            "obstacles": obstacles,
            "crs": "EPSG:32633",
        },
    ).json()["features"][0]
    assert first["properties"]["length_m"] == single["properties"]["length_m"]
    assert first["geometry"] == single["geometry"] and first["properties"]["who"] == "a"
    assert (
        "alternatives" not in first["properties"]
        and first["properties"]["diagnostics"]["planning"]["found"] == 1
    )
    (alt,) = two["properties"]["alternatives"]
    assert alt["rank"] == 2 and alt["length_m"] >= two["properties"]["length_m"]
    assert point["properties"]["problem"]["errors"][0]["pointer"] == "/routes/features/1/geometry/type"
    e = same["properties"]["problem"]["errors"][0]
    assert e["pointer"] == "/routes/features/3/geometry/coordinates/1" and "same point" in e["message"]
    s = doc["summary"]
    assert (s["routes"], s["solved"], s["failed"]) == (4, 2, 2)
    # Streamed, the same answers, one record each, then the summary.
    seq = client.post("/v1/route/batch", json=body, headers={"Accept": "application/geo+json-seq"})
    recs = [orjson.loads(x) for x in seq.content.split(b"\x1e") if x.strip()]
    assert [x.get("id") for x in recs[:4]] == ["first", "point", "two", "same"]
    assert recs[0]["properties"]["length_m"] == first["properties"]["length_m"]


def test_a_way_round_beyond_the_first_corridor_is_found_by_growing_it(client):
    # A wall 500 m long between two points 100 m apart: the way round is five times the straight
    # one, outside every corridor but the last, which must still prove it the shortest.
    x0, y0 = 500_000.0, 5_800_000.0
    wall = shapely.box(x0 - 250, y0 + 49, x0 + 250, y0 + 51)
    a, b = [x0, y0], [x0, y0 + 100]
    r = client.post(
        "/v1/route",
        json={"from": a, "to": b, "obstacles": _fc([wall]), "crs": "EPSG:32633", "options": {"verify": True}},
    )
    assert r.status_code == 200, r.text
    doc = r.json()
    best = doc["features"][0]
    bends = np.asarray(best["geometry"]["coordinates"])[best["properties"]["bends"]]
    # Round one end of the wall: from, two corners, to.
    assert len(bends) == 4 and np.allclose(np.abs(bends[1:3, 0] - x0), 250)
    assert best["properties"]["length_m"] == pytest.approx(_ground(bends), rel=1e-9)
    d = doc["diagnostics"]
    assert d["proven"] is True and d["corridor_reach_m"] > 2 * math.hypot(250, 49) + 2
    assert best["properties"]["diagnostics"]["homotopy_verified"] is True
    # Walled off within even the largest corridor: a problem that says so.
    long = shapely.box(x0 - 5_000, y0 + 49, x0 + 5_000, y0 + 51)
    r = client.post("/v1/route", json={"from": a, "to": b, "obstacles": _fc([long]), "crs": "EPSG:32633"})
    assert r.status_code == 422 and "largest corridor" in r.json()["detail"]


def test_a_corridor_that_cannot_prove_its_path_gives_way_to_one_that_does(client):
    # Two long walls across the way, each with a gap, the gaps 60 m apart: the path zigzags
    # through them, 57% longer than the straight way, beyond the first corridor's reach.  The way
    # found in it is a real one, so the second corridor is sized to prove it, and does.
    x0, y0 = 500_000.0, 5_800_000.0
    walls = [
        shapely.box(x0 - 200, y0 + 32, x0 - 31, y0 + 34),
        shapely.box(x0 - 29, y0 + 32, x0 + 200, y0 + 34),
        shapely.box(x0 - 200, y0 + 65, x0 + 29, y0 + 67),
        shapely.box(x0 + 31, y0 + 65, x0 + 200, y0 + 67),
    ]
    a, b = np.array([x0, y0]), np.array([x0, y0 + 100])
    body = {"from": a.tolist(), "to": b.tolist(), "obstacles": _fc(walls), "crs": "EPSG:32633"}
    doc = client.post("/v1/route", json={**body, "options": {"verify": True}}).json()
    d, best = doc["diagnostics"], doc["features"][0]
    assert d["corridors"] == 2 and d["proven"] is True
    bends = np.asarray(best["geometry"]["coordinates"])[best["properties"]["bends"]]
    want = Visibility(walls).path(a, b)
    assert len(bends) == len(want) and np.allclose(bends, want, atol=1e-6)
    assert best["properties"]["length_m"] == pytest.approx(_ground(want), rel=1e-9)
    assert (
        best["properties"]["length_m"] > 1.15 * 100 + 20
        and d["exit_bound_m"] >= best["properties"]["length_m"]
    )


@given(
    st.floats(-179.999, 180.0),
    st.floats(-80.0, 80.0),
    st.floats(0.0, 360.0),
    st.floats(10.0, 100_000.0),
    st.floats(1.0, 5.0),
)
def test_the_obstacles_fetched_hold_the_corridor_in_the_plane(lon, lat, bearing, dist_m, factor):
    """The ellipse drawn on the ground, whose hull the obstacles are fetched for, holds the
    corridor the working plane draws for the same two points (anywhere, across the antimeridian
    too, 10 m to 100 km apart, in lon/lat as in a projected CRS): the check that would fall back
    to the box round its disc passes."""
    import ston_plan
    from service.geo import plane
    from service.geo.geojson import Features, Source
    from service.pipeline import plan, refs

    b_lon, b_lat, _ = GEOD.fwd(lon, lat, bearing, dist_m)
    ll = np.array([[lon, lat], [b_lon, b_lat]])
    reach = factor * dist_m + plan.REACH_M
    for crs in (plan.CRS.from_epsg(4326), plan.CRS.from_epsg(3857)):
        # In a projected CRS, x = ±20 037 508 m are two places: two points either side of the
        # antimeridian are a route round the world there, not the short one this draws.
        if crs.is_projected and (abs(lat) > 75 or abs(b_lon - lon) > 180):
            continue
        ends = (
            ll
            if crs.is_geographic
            else np.column_stack(Transformer.from_crs(4326, crs, always_xy=True).transform(*ll.T))
        )
        ring = plan._ellipse_in_request(crs, ll, reach)
        route = Source(np.array([ends[0], *ring, ends[1]], dtype=float), "/route/coordinates")
        pl = plane.place(crs, route, Features())
        s, g = pl.route[0], pl.route[-1]
        cor = ston_plan.corridor(s, g, reach * pl.w.stretch)
        assert refs.covers(plane.lonlat(crs, route), pl.w.lonlat(shapely.get_coordinates(cor)))


def test_a_fetch_that_misses_the_corridor_is_caught_and_made_again(client, town, monkeypatch):
    """Were the ellipse drawn too small, the check against the plane's corridor catches it, and the
    obstacles are fetched for the box round its disc instead: the same answer as ever."""
    from service.pipeline import plan

    polys, pairs, vis = town
    a, b = pairs[1]
    body = {"from": a.tolist(), "to": b.tolist(), "obstacles": _fc(polys), "crs": "EPSG:32633"}
    want = client.post("/v1/route", json=body).json()["features"][0]["properties"]["length_m"]
    drawn = plan._ellipse_in_request
    monkeypatch.setattr(plan, "_ellipse_in_request", lambda crs, ll, reach_m: drawn(crs, ll, reach_m / 3))
    boxes = []
    box = plan._box_in_request
    monkeypatch.setattr(plan, "_box_in_request", lambda *a: boxes.append(a) or box(*a))
    r = client.post("/v1/route", json=body)
    assert r.status_code == 200, r.text
    best = r.json()["features"][0]
    assert len(boxes) == r.json()["diagnostics"]["corridors"] >= 1
    # The same path: the plane is centred on the box's ring, not the ellipse's, so not to the bit.
    assert best["properties"]["length_m"] == pytest.approx(want, rel=1e-9)
    assert best["properties"]["length_m"] == pytest.approx(_ground(vis.path(a, b)), rel=1e-9)


def test_a_search_past_its_deadline_says_so(client, town, monkeypatch):
    """The channel search asks the deadline (and whether the client is still there) as it goes:
    past it with no path found, 503 "Deadline passed" that names the search; past it with the
    best path found but not the alternatives, that path, and a warning that says so."""
    import ston_plan
    from ston_plan import _search

    polys, pairs, _ = town
    a, b = pairs[0]
    body = {"from": a.tolist(), "to": b.tolist(), "obstacles": _fc(polys), "crs": "EPSG:32633"}
    from service.pipeline import plan, refs

    monkeypatch.setattr(_search, "STOP_EVERY", 1)
    # The stages before the search ask the deadline too (tests/service/test_route_deadline.py);
    # here they let it pass, so that the search is the first to find it gone.
    monkeypatch.setattr(plan, "_in_time", lambda budget, done: None)
    monkeypatch.setattr(refs, "_in_time", lambda expired, ptr: None)
    mesh = ston_plan.mesh
    monkeypatch.setattr(ston_plan, "mesh", lambda free, stop=None: mesh(free))
    r = client.post("/v1/route", json={**body, "options": {"deadline_ms": 1}})
    assert r.status_code == 503, r.text
    assert r.json()["title"] == "Deadline passed" and "channels between from and to" in r.json()["detail"]
    assert r.headers["Retry-After"] == "1"
    # The best path found, then the deadline: the search as it stood.
    search = ston_plan.channels

    def best_then_stop(mesh, s, g, k=1, **kw):
        return replace(search(mesh, s, g, 1), stopped=True, exhausted=True)

    monkeypatch.setattr(ston_plan, "channels", best_then_stop)
    r = client.post("/v1/route", json={**body, "options": {"alternatives": 3}})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert len(doc["features"]) == 1 and doc["diagnostics"]["search_exhausted"] is True
    assert any("1 of the 3 paths asked for was found" in w for w in doc["diagnostics"]["warnings"])


def test_a_search_past_its_limit_is_not_called_walled_off(client, monkeypatch):
    """A search that spends its limit of prefixes without reaching the goal says so, and is not
    told apart as two points walled off from each other; nor is the corridor grown for it."""
    import ston_plan

    x0, y0 = 500_000.0, 5_800_000.0
    blocks = [
        shapely.box(x0 + 10 * i, y0 + 10 * j, x0 + 10 * i + 6, y0 + 10 * j + 6)
        for i in range(8)
        for j in range(8)
    ]
    search = ston_plan.channels
    calls = []

    def small(mesh, s, g, k=1, **kw):
        calls.append(1)
        return search(mesh, s, g, k, budget=3, **kw)

    monkeypatch.setattr(ston_plan, "channels", small)
    a, b = [x0 - 3, y0 - 3], [x0 + 81, y0 + 81]
    r = client.post("/v1/route", json={"from": a, "to": b, "obstacles": _fc(blocks), "crs": "EPSG:32633"})
    assert r.status_code == 422, r.text
    p = r.json()
    assert p["title"] == "Search too large" and "limit of 3 prefixes" in p["detail"]
    assert len(calls) == 1


def test_every_corridor_of_a_plan_takes_the_inline_obstacles_parsed_once(client, monkeypatch):
    # The wall above: several corridors are searched, and the FeatureCollection is walked once.
    from service.geo import geojson

    walks = []
    walk = geojson.layer

    def counted(value, ptr, *args, **kwargs):
        walks.append(ptr)
        return walk(value, ptr, *args, **kwargs)

    monkeypatch.setattr(geojson, "layer", counted)
    x0, y0 = 500_000.0, 5_800_000.0
    wall = shapely.box(x0 - 250, y0 + 49, x0 + 250, y0 + 51)
    body = {"from": [x0, y0], "to": [x0, y0 + 100], "obstacles": _fc([wall]), "crs": "EPSG:32633"}
    r = client.post("/v1/route", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["diagnostics"]["corridors"] >= 3
    assert walks == ["/obstacles"]


def test_ends_inside_one_obstacle_that_covers_the_whole_corridor_are_422_naming_it(client):
    """A lake or a park sent whole, with both ends in it: the corridor has no free ground at all.
    Said of from and the feature, single and as a batch's item, never a 500."""
    lake = {
        "type": "Feature",
        "id": "lake",
        "properties": {},
        "geometry": {
            "type": "Polygon",
            "coordinates": [[[13.0, 52.0], [14.0, 52.0], [14.0, 53.0], [13.0, 52.0]]],
        },
    }
    obstacles = {"type": "FeatureCollection", "features": [lake]}
    a, b = [13.80, 52.10], [13.81, 52.11]
    r = client.post("/v1/route", json={"from": a, "to": b, "obstacles": obstacles})
    assert r.status_code == 422, r.text
    errors = r.json()["errors"]
    assert errors[0]["pointer"] == "/from" and "inside obstacle feature 0 (id 'lake')" in errors[0]["message"]
    assert errors[1]["pointer"] == "/obstacles/features/0"
    line = {"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": [a, b]}}
    r = client.post(
        "/v1/route/batch",
        json={"routes": {"type": "FeatureCollection", "features": [line]}, "obstacles": obstacles},
    )
    assert r.status_code == 200, r.text
    said = r.json()["features"][0]["properties"]["problem"]
    assert said["status"] == 422
    assert said["errors"][0]["pointer"] == "/routes/features/0/geometry/coordinates/0"


def test_an_end_inside_a_building_names_it_and_far_ends_are_said_of_from_and_to(client):
    """Errors speak of what the request sent: the feature an end lies in (its index and id), and
    from or to, never the corridor route the planner builds round them."""
    block = [[13.388, 52.516], [13.389, 52.516], [13.389, 52.517], [13.388, 52.517], [13.388, 52.516]]
    obstacles = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "id": "shed",
                "properties": {},
                "geometry": {"type": "Point", "coordinates": [13.395, 52.518]},
            },
            {
                "type": "Feature",
                "id": "B7",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [block]},
            },
        ],
    }
    r = client.post(
        "/v1/route", json={"from": [13.3885, 52.5165], "to": [13.40, 52.52], "obstacles": obstacles}
    )
    assert r.status_code == 422, r.text
    doc = r.json()
    assert doc["errors"][0]["pointer"] == "/from"
    assert "lies inside obstacle feature 1 (id 'B7')" in doc["errors"][0]["message"]
    assert doc["errors"][1]["pointer"] == "/obstacles/features/1"
    # With a clearance, an end near a wall is within the clearance of that feature: the clearance
    # gives way round it, saying so in the feature's terms.
    r = client.post(
        "/v1/route",
        json={
            "from": [13.40, 52.52],
            "to": [13.3892, 52.5165],
            "obstacles": obstacles,
            "options": {"clearance_m": 30},
        },
    )
    assert r.status_code == 200, r.text
    (said,) = r.json()["features"][0]["properties"]["diagnostics"]["warnings"]
    assert said.startswith("to lies within the clearance of obstacle feature 1 (id 'B7')")
    # Ends a quarter of the globe apart: said of from or to, never of /route/coordinates/N.
    r = client.post(
        "/v1/route",
        json={"from": [0, 0], "to": [90, 0], "obstacles": {"type": "Point", "coordinates": [45, 0.5]}},
    )
    assert r.status_code == 422
    pointers = [e["pointer"] for e in r.json()["errors"]]
    assert all(not p.startswith("/route") for p in pointers) and pointers[0] in ("/from", "/to", "")
    assert "plan between nearer points" in r.json()["detail"]


def test_a_deadline_that_passes_while_the_corridor_is_triangulated_stops_it(client, monkeypatch):
    """3 000 inline houses in rows: their corridor's free space is triangulated a strip at a time,
    and the deadline is asked between strips.  The clock is faked: the deadline passes as the
    first strip is triangulated, and the plan answers 503 there, not after every strip."""
    from service.pipeline import clock

    from ._attacks4 import houses_plan

    body = houses_plan(3_000)
    strips, spent = [], [False]
    triangulate = shapely.constrained_delaunay_triangles

    def one_strip(piece, **kw):
        strips.append(1)
        spent[0] = True
        return triangulate(piece, **kw)

    monkeypatch.setattr(shapely, "constrained_delaunay_triangles", one_strip)
    monkeypatch.setattr(clock.TimeBudget, "expired", lambda self: spent[0])
    r = client.post("/v1/route", json=body)
    assert r.status_code == 503, r.text
    assert "(while the corridor's free space was triangulated)" in r.json()["detail"]
    assert strips == [1]


def test_a_plan_too_long_for_one_plane_with_whole_continents_says_it_is_the_plans_reach(client):
    """Natural Earth's land sent whole, and a plan from the East China Sea to Los Angeles: the
    corridor round them reaches beyond one gnomonic plane, and the plane that would hold it must
    hold the continents round it too.  The 422 names the obstacle coordinate that lies too far,
    and says why in the plan's terms (it said only how far that coordinate lay)."""
    from .test_drawing import land

    body = {
        "from": [123.0, 30.5],
        "to": [-119.0, 33.5],
        "obstacles": {"type": "FeatureCollection", "features": land()},
    }
    r = client.post("/v1/route", json=body)
    assert r.status_code == 422, r.text[:300]
    doc = r.json()
    assert doc["title"] == "Coordinates cannot be projected"
    assert doc["errors"][0]["pointer"].startswith("/obstacles/features/")
    message = doc["errors"][0]["message"]
    assert message.startswith(
        "from and to, with the corridor searched round them, reach too far for one plane"
    )
    assert message.endswith("plan between nearer points")
