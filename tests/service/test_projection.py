"""GeoJSON round trips through real pyproj transforms in several CRSs."""

import numpy as np
import pytest
from pyproj import Transformer
from shapely import LineString


def _tighten(client, coords, obstacles, crs):
    body = {
        "route": {"type": "LineString", "coordinates": coords},
        "obstacles": {"type": "MultiPoint", "coordinates": obstacles},
        "crs": crs,
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def _case_lonlat(lon, lat, d=0.01):
    route = [[lon - d, lat], [lon, lat + d], [lon + d, lat]]
    obs = [[lon, lat + d / 4]]
    return route, obs


@pytest.mark.parametrize(
    ("crs", "lonlat"),
    [
        ("EPSG:4326", (13.4, 52.5)),
        ("EPSG:3857", (13.4, 52.5)),
        ("EPSG:32633", (15.0, 52.5)),
        ("EPSG:4326", (-70.0, -33.0)),
    ],
)
def test_round_trip_keeps_end_points_and_wraps_the_obstacle(client, crs, lonlat):
    route_ll, obs_ll = _case_lonlat(*lonlat)
    tr = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    route = [list(tr.transform(*p)) for p in route_ll]
    obs = [list(tr.transform(*p)) for p in obs_ll]
    f = _tighten(client, route, obs, crs)
    c = f["geometry"]["coordinates"]
    assert c[0] == route[0] and c[-1] == route[-1]
    # The taut path bends at the obstacle: some vertex lies within a metre of it.
    to_m = Transformer.from_crs(crs, "EPSG:3857" if crs != "EPSG:4326" else "EPSG:32633", always_xy=True)
    o = np.array(to_m.transform(*obs[0]))
    assert min(np.hypot(*(np.array(to_m.transform(*p)) - o)) for p in c[1:-1]) < 1.0
    assert f["properties"]["length_m"] < f["properties"]["input_length_m"]
    d = f["properties"]["diagnostics"]
    assert d["working_crs"].startswith(f"+proj=gnom +lat_0={lonlat[1]:.0f}.") or d["working_crs"].startswith(
        f"+proj=gnom +lat_0={lonlat[1] + 1:.0f}."
    )
    assert crs in d["working_crs_reason"]


def test_feet_crs_reports_metres(client):
    # NAD83 / Texas North Central (ftUS): lengths come back in metres.
    crs = "EPSG:2276"
    tr = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    route = [list(tr.transform(-97.0, 32.8)), list(tr.transform(-96.99, 32.8))]
    f = _tighten(client, route, [], crs)
    m = Transformer.from_crs("EPSG:4326", "EPSG:32614", always_xy=True)
    true = LineString([m.transform(-97.0, 32.8), m.transform(-96.99, 32.8)]).length
    assert f["properties"]["length_m"] == pytest.approx(true, rel=2e-3)


def test_antimeridian_route_is_cut_into_a_multilinestring(client):
    route = [[179.99, -16.0], [179.995, -15.99], [-179.99, -16.0]]
    f = _tighten(client, route, [[179.999, -15.995]], "EPSG:4326")
    g = f["geometry"]
    assert g["type"] == "MultiLineString"
    assert g["coordinates"][0][0] == route[0] and g["coordinates"][-1][-1] == route[-1]
    assert g["coordinates"][0][-1][0] == 180.0 and g["coordinates"][1][0][0] == -180.0
    # Short way round: about 2 km, not 40 000 km.
    assert f["properties"]["length_m"] < 3000


def test_near_the_pole_the_working_crs_is_metric(client):
    route = [[0.0, 89.99], [90.0, 89.995], [180.0, 89.99]]
    f = _tighten(client, route, [[45.0, 89.999]], "EPSG:4326")
    d = f["properties"]["diagnostics"]
    assert d["working_crs"].startswith("+proj=gnom") and "+lat_0=89.99" in d["working_crs"]
    assert 0 < f["properties"]["length_m"] < f["properties"]["input_length_m"] < 5000


def _hull(client, pts):
    r = client.post("/v1/hull", json={"points": {"type": "MultiPoint", "coordinates": pts}})
    assert r.status_code == 200, r.text
    return r.json()


def _area_ccw(ring):
    xy = np.asarray(ring)
    return 0.5 * float(np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1]))


def test_hull_across_the_antimeridian_is_cut_into_ccw_parts(client):
    from shapely.geometry import shape

    doc = _hull(client, [[179.5, 10], [-179.5, 10], [-179.5, 11], [179.5, 11], [179.9, 10.5]])
    g = doc["geometry"]
    assert g["type"] == "MultiPolygon" and len(g["coordinates"]) == 2
    for poly in g["coordinates"]:
        ring = poly[0]
        assert ring[0] == ring[-1] and _area_ccw(ring) > 0
        lons = [p[0] for p in ring]
        assert max(lons) - min(lons) <= 0.5 + 1e-9  # each part stays on its side
    # Together the parts cover 1 degree of longitude by 1 of latitude.
    assert shape(g).area == pytest.approx(1.0, rel=1e-9)
    # The area is the planar one in the working CRS: about 109.6 km by 110.6 km at 10.5 N.
    assert doc["properties"]["area_m2"] == pytest.approx(109.5e3 * 110.6e3, rel=0.01)


@pytest.mark.parametrize("lat", [85.0, -85.0])
def test_hull_around_a_pole_is_closed_through_the_pole(client, lat):
    from shapely.geometry import shape

    pts = [[float(a), lat] for a in range(-180, 180, 30)]
    g = _hull(client, pts)["geometry"]
    assert g["type"] == "Polygon"
    ring = g["coordinates"][0]
    assert ring[0] == ring[-1] and _area_ccw(ring) > 0
    assert any(p[1] == (90.0 if lat > 0 else -90.0) for p in ring)
    poly = shape(g)
    assert poly.is_valid and poly.area == pytest.approx(360.0 * 5.0, rel=1e-9)


def test_geographic_crs_in_grads_from_paris_is_centred_on_the_data(client):
    # NTF (Paris): grads from the Paris meridian.  The working AEQD must sit
    # at the data (45 N, 2.34 E of Greenwich) and lengths must be geodesic.
    from pyproj import CRS, Geod

    route = {"type": "LineString", "coordinates": [[0.0, 50.0], [0.02, 50.0]]}
    body = {"crs": "EPSG:4807", "route": route, "obstacles": {"type": "MultiPoint", "coordinates": []}}
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    props = r.json()["properties"]
    # Centred at the data in WGS 84 degrees: NTF's datum sits a few metres off.
    wc = props["diagnostics"]["working_crs"]
    lat0 = float(wc.split("+lat_0=")[1].split()[0])
    lon0 = float(wc.split("+lon_0=")[1].split()[0])
    assert lat0 == pytest.approx(45.0, abs=1e-4) and lon0 == pytest.approx(2.3462, abs=1e-3)
    # Ground metres on WGS 84, from pyproj's own datum shift and geodesic.
    assert CRS("EPSG:4807").ellipsoid.name.startswith("Clarke 1880")
    to84 = Transformer.from_crs("EPSG:4807", "EPSG:4326", always_xy=True)
    (x0, y0), (x1, y1) = (to84.transform(*p) for p in route["coordinates"])
    _, _, d = Geod(ellps="WGS84").inv(x0, y0, x1, y1)
    assert props["length_m"] == pytest.approx(d, rel=1e-9)


def test_a_point_on_the_far_side_of_the_globe_is_cut_away_and_the_plane_stays_the_routes(client):
    # The path cannot reach the far side: the point there is dropped, not projected.
    near = [0.0005, -0.0001]
    body = {
        "route": {"type": "LineString", "coordinates": [[0.0, 0.0], [0.0005, -0.0005], [0.001, 0.0]]},
        "obstacles": {"type": "MultiPoint", "coordinates": [near, [180.0, 0.0]]},
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 200, r.text
    d = r.json()["properties"]["diagnostics"]
    assert d["working_crs"].startswith("+proj=gnom") and d["obstacle_points"] == 1
    assert "1 obstacle feature reaching beyond the route's cap" in d["working_crs_reason"]
    coords = r.json()["geometry"]["coordinates"]
    assert coords[1] == pytest.approx(near, abs=1e-12)  # the path bends at the near point


def test_a_polygon_round_the_whole_cap_is_the_cap_and_a_route_in_it_is_refused(client):
    # Every vertex of the polygon lies beyond the route's cap, yet the route is inside it.
    big = [[-60.0, -60.0], [60.0, -60.0], [60.0, 60.0], [-60.0, 60.0], [-60.0, -60.0]]
    far = [[150.0, 10.0], [151.0, 10.0], [151.0, 11.0], [150.0, 11.0], [150.0, 10.0]]  # dropped
    body = {
        "route": {"type": "LineString", "coordinates": [[0.0, 0.0], [0.5, 0.2], [1.0, 0.0]]},
        "obstacles": {
            "type": "FeatureCollection",
            "features": [
                {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [far]}},
                {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [big]}},
            ],
        },
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["pointer"] == "/obstacles/features/1"
    body["obstacles"]["features"].pop()
    assert client.post("/v1/tighten", json=body).status_code == 200  # the far square alone is dropped


def test_a_projected_coordinate_outside_the_area_of_use_is_422_naming_it(client):
    body = {
        "crs": "EPSG:32633",
        "route": {"type": "LineString", "coordinates": [[500000.0, 5800000.0], [1e30, 5800000.0]]},
        "obstacles": {"type": "MultiPoint", "coordinates": [[500050.0, 5800001.0]]},
    }
    r = client.post("/v1/tighten", json=body)
    assert r.status_code == 422
    err = r.json()["errors"][0]
    assert err["pointer"] == "/route/coordinates/1" and "area of use of EPSG:32633" in err["message"]
    # Just beyond the zone's edge is still fine: UTM is often used a little outside it.
    body["route"]["coordinates"][1] = [900000.0, 5800000.0]
    assert client.post("/v1/tighten", json=body).status_code == 200


def test_a_hull_of_points_spanning_the_globe_is_422(client):
    pts = [[0, 0], [120, 0], [-120, 0], [0, 60]]
    r = client.post("/v1/hull", json={"points": {"type": "MultiPoint", "coordinates": pts}})
    assert r.status_code == 422 and "degrees from the centre" in r.json()["detail"]


def test_a_crs_without_a_code_is_named_once_not_once_a_request(client, monkeypatch):
    """A site grid's CRS has no authority code, and pyproj searches PROJ's database for one each time
    it is named (12 ms and more): the service names each CRS once, however many requests use it."""
    from pyproj import CRS

    grid = "+proj=tmerc +lat_0=50.08 +lon_0=14.4 +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
    named = []
    to_string = CRS.to_string

    def counted(self):
        named.append(1)
        return to_string(self)

    monkeypatch.setattr(CRS, "to_string", counted)
    body = {
        "route": {"type": "LineString", "coordinates": [[-300.0, 0.0], [0.0, 40.0], [300.0, 0.0]]},
        "crs": grid,
        "obstacles": {"type": "MultiPoint", "coordinates": [[0.0, 20.0], [100.0, 5.0]]},
    }
    for _ in range(3):
        r = client.post("/v1/tighten", json=body)
        assert r.status_code == 200, r.text
    assert len(named) <= 1
