"""Routes beyond one gnomonic plane, tightened in pieces: Panama to the Celebes Sea across the
Pacific (17 500 km, reaching 85 degrees from its centre), against Natural Earth's whole world."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
import shapely.geometry
from pyproj import Geod

from service.geo.projection import GNOMONIC_REACH_DEG, around

from .test_drawing import PANAMA_CELEBES, _parts, land

GEOD = Geod(ellps="WGS84")
PACIFIC = PANAMA_CELEBES


@pytest.fixture(scope="module")
def answer(client):
    body = {
        "route": {"type": "LineString", "coordinates": PACIFIC},
        "obstacles": {"type": "FeatureCollection", "features": land()},
        "options": {"verify": True},
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def _bends(doc) -> np.ndarray:
    return np.vstack(_parts(doc["geometry"]))[doc["properties"]["bends"]]


def test_the_route_needs_more_than_one_plane():
    assert around(np.array(PACIFIC, float), len(PACIFIC)).own > GNOMONIC_REACH_DEG


def test_each_piece_is_the_exact_path_of_its_class_and_the_pieces_meet_straight(answer):
    d = answer["properties"]["diagnostics"]
    assert d["working_crs"].endswith("gnomonic pieces") and d["stop_reason"] == "converged"
    assert len(d["pieces"]) >= 3 and all(p["working_crs"].startswith("+proj=gnom") for p in d["pieces"])
    for p in d["pieces"]:
        assert p["homotopy_verified"] is True and abs(p["optimality_gap"]) <= 1e-9
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9
    # Where the pieces meet, the path runs straight on: every position that is not a bend turns
    # by less than 1e-7 degrees, on the ellipsoid.
    ll = np.vstack(_parts(answer["geometry"]))
    keep = np.r_[True, np.abs(np.diff(ll[:, 0])) < 180]  # the cut's two positions are one point
    ll = ll[keep]
    bends = {tuple(p) for p in _bends(answer).tolist()}
    for k in range(1, len(ll) - 1):
        if tuple(ll[k]) in bends:
            continue
        _, back, _ = GEOD.inv(ll[k - 1, 0], ll[k - 1, 1], ll[k, 0], ll[k, 1])
        on, _, _ = GEOD.inv(ll[k, 0], ll[k, 1], ll[k + 1, 0], ll[k + 1, 1])
        assert abs((on - back) % 360 - 180) < 1e-6, k  # back is the azimuth back along the way


def test_the_length_is_the_geodesic_length_of_the_bends_and_every_bend_is_a_land_vertex(answer):
    b = _bends(answer)
    assert answer["properties"]["length_m"] == pytest.approx(
        float(GEOD.line_length(b[:, 0], b[:, 1])), abs=1e-3
    )
    assert answer["properties"]["length_m"] < answer["properties"]["input_length_m"]
    # The bends come back through the pieces' planes (PROJ's gnomonic inverse), so they match the
    # land's vertices to 1e-8 degree, a millimetre.
    corners = np.vstack([shapely.get_coordinates(shapely.geometry.shape(f["geometry"])) for f in land()])
    assert len(b) > 2
    for p in b[1:-1]:
        assert float(np.min(np.hypot(*(corners - p).T))) < 1e-8, p


def test_no_geodesic_of_the_answer_touches_land(answer):
    b = _bends(answer)
    pts = []
    for p, q in itertools.pairwise(b):
        n = int(GEOD.inv(p[0], p[1], q[0], q[1])[2] // 5_000)
        pts += GEOD.npts(p[0], p[1], q[0], q[1], n)
    pts = np.asarray(pts)
    pts[:, 0] = (pts[:, 0] + 180) % 360 - 180
    world = shapely.union_all([shapely.geometry.shape(f["geometry"]) for f in land()])
    assert not shapely.contains_xy(world, pts[:, 0], pts[:, 1]).any()


def test_sent_back_as_the_route_the_answer_comes_back_to_a_metre(client, answer):
    again = client.post(
        "/v1/tighten",
        json={
            "route": {"type": "LineString", "coordinates": _bends(answer).tolist()},
            "obstacles": {"type": "FeatureCollection", "features": land()},
        },
    )
    assert again.status_code == 200, again.text
    assert again.json()["properties"]["length_m"] == pytest.approx(answer["properties"]["length_m"], abs=1.0)


def test_snapshots_of_a_route_in_pieces_are_refused_by_name(client):
    r = client.post(
        "/v1/tighten",
        json={
            "route": {"type": "LineString", "coordinates": PACIFIC},
            "obstacles": {"type": "FeatureCollection", "features": land()[:3]},
            "options": {"snapshots": [1]},
        },
    )
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/options/snapshots"


def test_on_the_globe_a_route_the_long_way_round_one_island_is_the_short_geodesic(client):
    # 200 degrees east along the equator, past one island: a sphere less one island is a disk,
    # so every route between the two ends is of one class, and the shortest is the geodesic west.
    route = [[((100 + 20 * k + 180) % 360) - 180, 0.5 * (k % 2)] for k in range(11)]
    island = [[179.0, -2.5], [179.5, -2.5], [179.5, -0.1], [179.0, -0.1], [179.0, -2.5]]
    r = client.post(
        "/v1/tighten",
        json={
            "route": {"type": "LineString", "coordinates": route},
            "obstacles": {"type": "Polygon", "coordinates": [island]},
        },
    )
    assert r.status_code == 200, r.text
    p = r.json()["properties"]
    assert p["diagnostics"]["working_crs"].endswith("gnomonic pieces")
    assert p["length_m"] == pytest.approx(GEOD.inv(100, 0, -60, 0)[2], abs=1e-3)
    assert p["input_length_m"] > 2.2e7


def test_smoothed_in_pieces_it_is_shorter_than_sent_and_no_shorter_than_taut(client, answer):
    r = client.post(
        "/v1/smooth",
        json={
            "route": {"type": "LineString", "coordinates": PACIFIC},
            "obstacles": {"type": "FeatureCollection", "features": land()},
            "options": {"clearance_m": 20_000},
        },
    )
    assert r.status_code == 200, r.text
    doc = r.json()
    p, d = doc["properties"], doc["properties"]["diagnostics"]
    assert d["working_crs"].endswith("gnomonic pieces") and d["passes"] == 2
    assert d["stop_reason"] == "converged" and "smoothed in pieces" in d["working_crs_reason"]
    assert answer["properties"]["length_m"] <= p["length_m"] < p["input_length_m"]
    # Every piece of the second pass was smoothed in its own plane and checked there.
    assert all(x["working_crs"].startswith("+proj=gnom") for x in d["pieces"])


def test_a_bend_goes_on_to_the_next_pass_moved_off_the_corner_it_turns_round():
    from types import SimpleNamespace

    from service.geo.geojson import Source
    from service.geo.projection import parse_crs
    from service.pipeline import pieces

    # Over the top corner of a square, turning right: the square is inside the turn, below.
    square = shapely.box(0.9, 0.0, 1.0, 0.1)
    ll = np.array([[0.0, 0.0], [1.0, 0.1], [2.0, 0.0]])
    req = SimpleNamespace(route=Source(ll, "/route/coordinates", ll=ll), crs=parse_crs("EPSG:4326"))
    work = pieces._Pieces(req, None, None, None)  # type: ignore[arg-type]
    assert np.array_equal(work.nudged()[0], ll)  # the route as sent is never moved
    work.solved = True
    moved, _ = work.nudged()
    assert np.array_equal(moved[[0, 2]], ll[[0, 2]])  # nor are the ends
    assert GEOD.inv(*ll[1], *moved[1])[2] == pytest.approx(pieces.NUDGE_M, rel=1e-6)
    assert moved[1, 1] > ll[1, 1] and not square.intersects(shapely.Point(moved[1]))


@pytest.mark.parametrize(("lat", "span"), [(0.5, 200), (-5, 100), (-5, 300), (-30, 200)])
def test_a_band_of_latitude_round_the_world_is_cut_to_each_cap_along_its_geodesics(client, lat, span):
    """A polygon all round the world between latitudes 1 and 89, its vertices 30 degrees apart,
    and a route south of it across ``span`` degrees: each cap holds only the band's own ground.
    Drawn with straight edges in the azimuthal plane, an edge far from its centre cut across the
    cap, and so did the band's ring up the antimeridian, through the cap's antipode: the route was
    refused as entering the band, or as ending inside it.  Pulled taut, the path may rise against
    the band's geodesic edges, and no higher."""
    south = [[x, 1] for x in range(-180, 181, 30)]
    north = [[x, 89] for x in range(180, -181, -30)]
    band = {"type": "Polygon", "coordinates": [[*south, *north, south[0]]]}
    route = {"type": "LineString", "coordinates": [[-span / 2 + span * i / 10, lat] for i in range(11)]}
    r = client.post("/v1/tighten", json={"route": route, "obstacles": band})
    assert r.status_code == 200, r.text[:400]
    path = shapely.get_coordinates(shapely.geometry.shape(r.json()["geometry"]))
    edge = np.array(Geod(ellps="WGS84").npts(0, 1, 30, 1, 999))[:, 1]
    assert path[:, 1].max() <= edge.max() + 1e-9
