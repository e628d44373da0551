"""Polygons solved on their vertices: no answer enters a polygon, and each is the exact one.

The service hands the solver the polygons' vertices and nothing between
them (``service/geo/obstacles.py`` proves that is enough).  These tests check
the claim from outside, with shapely in the request's own CRS, on random
little cities of convex, L- and U-shaped buildings, courtyards, shared
walls, T-junctions and corners that touch, and on real footprints.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from . import _polygons as P

UTM_K = 0.9996  # UTM's scale on its central meridian: a ground metre is 0.9996 grid metres here


def _post(client, route, polygons, path="/v1/tighten", **options):
    body = {
        "route": {"type": "LineString", "coordinates": np.asarray(route).tolist()},
        "obstacles": {
            "type": "FeatureCollection",
            "features": [
                {"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(p)}
                for p in polygons
            ],
        },
        "crs": P.CRS,
        "options": options,
    }
    return client.post(path, json=body)


def _ok(r):
    assert r.status_code == 200, r.text
    return r.json()


def _coords(doc) -> np.ndarray:
    return np.asarray(doc["geometry"]["coordinates"], dtype=float)


def _vertex_count(polygons) -> int:
    if not len(polygons):
        return 0
    rings = shapely.get_rings(np.asarray(polygons, dtype=object))
    return len(np.unique(np.vstack([shapely.get_coordinates(r)[:-1] for r in rings]), axis=0))


@settings(max_examples=60)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_cities_never_entered_and_exact(client, seed):
    rng = np.random.default_rng(seed)
    c = P.city(rng)
    route = P.route(rng, c)
    doc = _ok(_post(client, route, c.polygons, verify=True))
    d = doc["properties"]["diagnostics"]
    assert P.deepest(c.polygons, _coords(doc)) < 1e-6
    assert d["homotopy_verified"] is True
    assert abs(d["optimality_gap"]) <= 1e-9, d["optimality_gap"]
    # The vertices of the polygons near the route, and nothing between them:
    # at least those of every polygon meeting the route's hull, at most all.
    needed = [p for p in c.polygons if p.intersects(shapely.MultiPoint(route).convex_hull)]
    assert _vertex_count(needed) <= d["obstacle_points"] <= _vertex_count(c.polygons)
    assert d["sample_spacing_m"] is None


@settings(max_examples=25)
@given(seed=st.integers(0, 2**32 - 1))
def test_clearance_keeps_out_of_the_same_shapes(client, seed):
    rng = np.random.default_rng(seed)
    c = P.city(rng)
    route = P.route(rng, c, notch=False)
    clearance = 1.5
    doc = _ok(_post(client, route, c.polygons, path="/v1/smooth", clearance_m=clearance))
    line = shapely.LineString(_coords(doc))
    for p in c.polygons:
        # On the ground: UTM grid metres are 0.9996 of them here.
        assert shapely.distance(line, p) >= clearance * UTM_K * (1 - 1e-6)
    assert doc["properties"]["length_m"] <= doc["properties"]["input_length_m"] + 1e-9


SQUARE = shapely.box(P.X0, P.Y0, P.X0 + 10, P.Y0 + 10)
NEIGHBOUR = shapely.box(P.X0 + 10, P.Y0, P.X0 + 20, P.Y0 + 6)  # shares part of the square's east wall


def _xy(dx, dy):
    return [P.X0 + dx, P.Y0 + dy]


@pytest.mark.parametrize(
    ("name", "route"),
    [
        ("corner at the start", [_xy(0, 0), _xy(-3, -3), _xy(25, -3), _xy(25, 12)]),
        ("mid-wall at the start", [_xy(5, 0), _xy(5, -3), _xy(25, -3), _xy(25, 12)]),
        ("corner at the end", [_xy(25, 12), _xy(25, -3), _xy(-3, -3), _xy(0, 0)]),
        ("mid-wall at the end", [_xy(-3, 12), _xy(-3, -3), _xy(4, -3), _xy(4, 0)]),
        ("doors at both ends", [_xy(5, 0), _xy(5, -3), _xy(25, -3), _xy(25, 12), _xy(15, 12), _xy(15, 6)]),
        (
            "a shared wall's corner",
            [_xy(10, 10), _xy(12, 13), _xy(25, 13), _xy(25, -3), _xy(20, -3), _xy(20, 0)],
        ),
    ],
)
def test_doors_at_corners_and_mid_wall(client, name, route):
    doc = _ok(_post(client, route, [SQUARE, NEIGHBOUR], verify=True))
    c = _coords(doc)
    assert c[0].tolist() == route[0] and c[-1].tolist() == route[-1], name
    assert P.deepest([SQUARE, NEIGHBOUR], c) < 1e-6, name
    d = doc["properties"]["diagnostics"]
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9, name
    assert doc["properties"]["length_m"] < doc["properties"]["input_length_m"]


def test_the_path_runs_along_a_wall_from_a_door_to_the_corner(client):
    # From a door in the south wall to a point north-east of the square: the
    # taut path runs along the wall to the south-east corner, then leaves it.
    route = [_xy(5, 0), _xy(5, -3), _xy(14, -3), _xy(15, 8)]
    doc = _ok(_post(client, route, [SQUARE], verify=True))
    c = _coords(doc)
    assert len(c) == 3
    assert np.hypot(*(c[1] - _xy(10, 0))) < 1e-6  # the corner, held at the solver's standoff
    assert abs(c[1][1] - P.Y0) < 1e-6  # the first segment lies along the wall
    exact = np.hypot(5, 0) + np.hypot(5, 8)
    assert doc["properties"]["length_m"] == pytest.approx(exact / UTM_K, rel=1e-6)


def test_routes_close_along_walls_and_touching_one_mid_wall(client):
    # A centimetre off the south wall all the way, then bouncing off the east
    # wall's middle, where the route touches it without entering.
    route = [_xy(-2, -0.01), _xy(12, -0.01), _xy(10, 3), _xy(14, 12)]
    doc = _ok(_post(client, route, [SQUARE], verify=True))
    assert P.deepest([SQUARE], _coords(doc)) < 1e-6
    assert doc["properties"]["diagnostics"]["homotopy_verified"] is True


def test_a_route_through_a_wall_names_the_feature_and_the_point(client):
    route = [_xy(-5, 5), _xy(15, 5)]
    r = _post(client, route, [NEIGHBOUR, SQUARE])
    assert r.status_code == 422
    doc = r.json()
    assert doc["errors"][0]["pointer"] == "/obstacles/features/1"
    # It first enters the square at its west wall: (X0, Y0 + 5) in the request's CRS.
    assert (
        "enters the interior of obstacle feature 1 at [500000.000, 5800005.000] (EPSG:32633)" in doc["detail"]
    )


def test_an_end_inside_a_polygon_is_named_with_the_point(client):
    route = [_xy(-5, -5), _xy(5, 5)]
    doc = client.post(
        "/v1/tighten",
        json={
            "route": {"type": "LineString", "coordinates": route},
            "obstacles": shapely.geometry.mapping(SQUARE),
            "crs": P.CRS,
        },
    )
    assert doc.status_code == 422
    body = doc.json()
    assert "enters the interior" in body["detail"] and "at [500000.000, 5800000.000]" in body["detail"]


def test_a_certificate_that_fires_is_a_problem_naming_the_feature(client, monkeypatch):
    """By the theorem it cannot fire; if a solver bug made it, the answer is
    withheld and the feature named, never a path through a building."""
    import ston_core
    from service.pipeline import stages

    real = ston_core.tighten

    def through(route, index, **kw):
        res = real(route, index, **kw)
        # A path straight through the square, as a broken solver might give.
        return type(res)(**{**res.__dict__, "path": np.vstack([route[0], route[-1]])})

    monkeypatch.setattr(stages.ston_core, "tighten", through)
    r = _post(client, [_xy(-3, 5), _xy(-3, 13), _xy(13, 13), _xy(13, 5)], [SQUARE])
    assert r.status_code == 500
    doc = r.json()
    assert doc["title"] == "Path failed its check"
    assert doc["errors"][0]["pointer"] == "/obstacles/features/0"
    assert "obstacle feature 0" in doc["detail"]


def test_real_footprints_of_bubenec(client):
    """144 buildings of Bubeneč, Prague (momepy's data), and a route along its streets."""
    from tests import datasets

    buildings, _ = datasets.bubenec()
    route = datasets.bubenec_route()
    body = {
        "route": {"type": "LineString", "coordinates": route.tolist()},
        "obstacles": P.collection(buildings),
        "crs": "EPSG:3857",
        "options": {"verify": True},
    }
    doc = _ok(client.post("/v1/tighten", json=body))
    d = doc["properties"]["diagnostics"]
    # The distinct vertices of the footprints near the route (1406 in all), and nothing else.
    hull = shapely.MultiPoint(route).convex_hull
    assert _vertex_count([b for b in buildings if b.intersects(hull)]) <= d["obstacle_points"] < 1406
    assert d["homotopy_verified"] is True and abs(d["optimality_gap"]) <= 1e-9
    # Checked in a plane of true metres: Web Mercator's straight lines are not the path's.
    from pyproj import Transformer

    to = Transformer.from_crs(3857, d["working_crs"], always_xy=True)

    def fwd(xy):
        return np.column_stack(to.transform(xy[:, 0], xy[:, 1]))

    plane = [shapely.transform(b, fwd) for b in buildings]
    assert P.deepest(plane, fwd(_coords(doc))) < 1e-6
    # A door: the route ending exactly on a building's corner.
    corners = shapely.get_coordinates(buildings)
    door = corners[np.argmin(np.hypot(*(corners - route[-1]).T))]
    body["route"]["coordinates"] = [*route[:-1].tolist(), door.tolist()]
    doc = _ok(client.post("/v1/tighten", json=body))
    assert doc["geometry"]["coordinates"][-1] == door.tolist()
    assert P.deepest(plane, fwd(_coords(doc))) < 1e-6
