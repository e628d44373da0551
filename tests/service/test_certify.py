"""The certificate tests the answer's geodesics, never the plane's straight lines.

In an azimuthal equidistant plane a straight line strays kilometres from the
geodesic between its ends; in the gnomonic plane it does not.  A small
island on the geodesic, clear of the straight line, shows the difference.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import shapely
from pyproj import CRS, Geod

from service.geo import certify, obstacles
from service.geo.projection import _plane as plane_of
from service.geo.projection import choose

GEOD = Geod(ellps="WGS84")
A, B = (-30.0, 10.0), (30.0, 60.0)  # 6 900 km apart


def _plane(route: list[tuple[float, float]], aeqd: bool):
    ll = np.asarray(route, dtype=float)
    w = choose(CRS.from_epsg(4326), ll, centre_rows=len(ll))
    if aeqd:  # the plane a route beyond one gnomonic plane's reach is solved in, centred off it
        label = "+proj=aeqd +lat_0=0 +lon_0=-60 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        w = replace(w, label=label, plane=plane_of(label))
    return w


def _island_on_the_geodesic(w) -> obstacles.Outlines:
    """A 20 km triangle around the geodesic's midpoint, in the plane."""
    mid = GEOD.npts(*A, *B, 1)[0]
    lon, lat, _ = GEOD.fwd([mid[0]] * 3, [mid[1]] * 3, [0, 120, 240], [10_000] * 3)
    tri = w.forward(np.column_stack([lon, lat]))
    return obstacles.Outlines.of([(0, shapely.Polygon(tri))])


def test_a_geodesic_through_an_island_fails_even_where_the_planes_line_clears_it():
    w = _plane([A, B], aeqd=True)
    path = w.forward(np.asarray([A, B]))
    island = _island_on_the_geodesic(w)
    # The plane's straight line misses the island by kilometres: the old check passed it.
    assert obstacles.violation(path, island, ends=False) is None
    assert shapely.distance(shapely.linestrings(path), island.geoms[0]) > 1_000
    bad, note = certify.check(w, path, island)
    assert bad is not None and bad.fid == 0 and bad.how == "enters the interior of"
    assert note is None


def test_in_the_gnomonic_plane_the_line_and_the_geodesic_agree():
    w = _plane([A, B], aeqd=False)
    path = w.forward(np.asarray([A, B]))
    island = _island_on_the_geodesic(w)
    assert obstacles.violation(path, island, ends=False) is not None
    bad, _ = certify.check(w, path, island)
    assert bad is not None and bad.fid == 0


def test_a_geodesic_that_clears_the_island_passes_in_either_plane():
    for aeqd in (False, True):
        w = _plane([A, B], aeqd)
        island = _island_on_the_geodesic(w)
        # Moved 50 km off the geodesic, at right angles to it.
        az = GEOD.inv(*A, *B)[0]
        a = GEOD.fwd(*A, az + 90, 50_000)[:2]
        b = GEOD.fwd(*B, GEOD.inv(*B, *A)[0] - 90, 50_000)[:2]
        path = w.forward(np.asarray([a, b]))
        bad, note = certify.check(w, path, island)
        assert bad is None and note is None, aeqd


def test_samples_keep_the_bends_bit_for_bit_and_add_none_at_city_scale():
    w = _plane([(14.40, 50.10), (14.41, 50.11)], aeqd=False)
    path = w.forward(np.asarray([(14.40, 50.10), (14.405, 50.103), (14.41, 50.11)]))
    line, ok = certify.sampled(w, path, certify.GNOMONIC_TOLERANCE_M, 1000)
    assert ok and line is path
    w = _plane([A, B], aeqd=True)
    path = w.forward(np.asarray([A, B]))
    line, ok = certify.sampled(w, path, certify.AEQD_TOLERANCE_M, 100_000)
    assert ok and len(line) > 100 and np.array_equal(line[[0, -1]], path)


def test_obstacles_are_sampled_along_their_geodesic_edges_and_keep_their_vertices():
    w = _plane([A, B], aeqd=True)
    ring = w.forward(np.asarray([(-20.0, 20.0), (20.0, 20.0), (20.0, 50.0), (-20.0, 50.0), (-20.0, 20.0)]))
    hole = w.forward(np.asarray([(-5.0, 30.0), (5.0, 30.0), (5.0, 40.0), (-5.0, 30.0)]))
    other = w.forward(np.asarray([(40.0, 0.0), (45.0, 0.0), (45.0, 5.0), (40.0, 0.0)]))
    line = w.forward(np.asarray([(-40.0, 0.0), (-35.0, 10.0)]))
    geoms = np.array(
        [
            shapely.MultiPolygon([shapely.Polygon(ring, [hole]), shapely.Polygon(other)]),
            shapely.LineString(line),
        ],
        dtype=object,
    )
    # Edges sampled where they come near the line: here it runs across them all.
    across = shapely.LineString(w.forward(np.asarray([(-60.0, 35.0), (60.0, 35.0)])))
    out, ok = certify._sampled_near(w, geoms, certify.AEQD_TOLERANCE_M, 400_000, across, 1e7)
    assert ok and shapely.get_type_id(out[0]) == 6 and shapely.get_type_id(out[1]) == 1
    for before, after in zip(geoms, out, strict=True):
        b, a = shapely.get_coordinates(before), shapely.get_coordinates(after)
        assert len(a) > 10 * len(b)
        assert {tuple(r) for r in b} <= {tuple(r) for r in a}  # every vertex, bit for bit
    assert all(shapely.is_valid(out))
    # The samples lie on the geodesics: the hole's edge from (-5, 30) to (5, 30) bows north.
    hole_after = np.asarray(out[0].geoms[0].interiors[0].coords)
    mid = w.lonlat(hole_after[len(hole_after) // 6 : len(hole_after) // 6 + 1])[0]
    assert mid[1] > 30.01


def test_segments_named_in_skip_are_not_sampled():
    w = _plane([A, B], aeqd=True)
    pts = w.forward(np.asarray([A, B, (40.0, 10.0)]))
    (_, rows), ok = certify.sampled_rows(w, pts, certify.AEQD_TOLERANCE_M, 100_000, skip=np.array([0]))
    assert ok and rows is not None
    assert rows[0] == 0 and rows[1] == 1  # A to B left as it is
    assert rows[2] > 100  # B to (40, 10) sampled
    (_, rows2), _ = certify.sampled_rows(w, pts, certify.AEQD_TOLERANCE_M, 100_000)
    assert rows2 is not None and rows2[1] > 100


def test_off_the_centre_a_long_geodesic_bows_metres_in_the_gnomonic_plane_and_the_check_sees_it():
    # Tokyo to Washington in the plane of the hand-drawn North Pacific route: one geodesic
    # of 7 500 km, away from the plane's centre, bows about 13 m from its chord there.
    pacific = [(141.0, 34.5), (165.0, 42.0), (-170.0, 47.0), (-145.0, 48.0), (-125.5, 47.5)]
    w = _plane(pacific, aeqd=False)
    a, b = pacific[0], pacific[-1]
    mid = GEOD.npts(*a, *b, 1)[0]
    path = w.forward(np.asarray([a, b]))
    chord_mid = (path[0] + path[1]) / 2
    bow = float(np.hypot(*(w.forward(np.asarray([mid]))[0] - chord_mid)))
    assert bow > 5.0
    # A rock 2 m across on the geodesic, which the plane's straight line misses by metres.
    lon, lat, _ = GEOD.fwd([mid[0]] * 3, [mid[1]] * 3, [0, 120, 240], [1.0] * 3)
    rock = obstacles.Outlines.of([(0, shapely.Polygon(w.forward(np.column_stack([lon, lat]))))])
    assert obstacles.violation(path, rock, ends=False) is None
    bad, note = certify.check(w, path, rock)
    assert bad is not None and bad.fid == 0 and note is None
