"""Inline obstacles sent again as they were (a map client at every drag) are planned on a mesh of
them, built in the background when they come the second time (``Meshes.recent``)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
import shapely.geometry
from fastapi.testclient import TestClient

from .. import datasets

WAIT_S = 120.0  # for a build in the background; the machine may be busy


@pytest.fixture(scope="module")
def apps(tmp_path_factory):
    """One app that meshes inline obstacles sent again, one that never does (the reference)."""
    from service.settings import Settings
    from service.web.app import create_app

    made = []
    for mb in (64 << 20, 0):
        s = Settings(data_dir=str(tmp_path_factory.mktemp("recent")), recent_mesh_bytes=mb)
        c = TestClient(create_app(s))
        c.__enter__()
        made.append(c)
    yield made
    for c in made:
        c.__exit__(None, None, None)


@pytest.fixture(scope="module")
def bubenec():
    polys = datasets.bubenec_lonlat()
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "id": f"b{i}", "properties": {}, "geometry": shapely.geometry.mapping(p)}
            for i, p in enumerate(polys)
        ],
    }
    tree = shapely.STRtree(polys)
    rng = np.random.default_rng(11)
    x0, y0, x1, y1 = shapely.total_bounds(polys)
    free = []
    while len(free) < 16:
        p = rng.uniform([x0, y0], [x1, y1])
        if not len(tree.query(shapely.Point(p).buffer(2e-5), "intersects")):
            free.append(p.tolist())
    return polys, _plain(fc), list(zip(free[::2], free[1::2], strict=True))


def _plain(doc):
    """The document as JSON gives it back (tuples as lists)."""
    import orjson

    return orjson.loads(orjson.dumps(doc))


def _route(c, a, b, obstacles, **options):
    body = {"from": a, "to": b, "obstacles": obstacles, **({"options": options} if options else {})}
    return c.post("/v1/route", json=body)


def _meshed(c, a, b, obstacles, **options):
    """Sent twice (or more), the build waited for: the next answer plans on the mesh."""
    for _ in range(2):
        _route(c, a, b, obstacles, **options)
    assert c.app.state.layers.recent.settle(WAIT_S)
    return _route(c, a, b, obstacles, **options)


def test_the_same_footprints_sent_again_are_planned_on_their_mesh_to_the_same_paths(apps, bubenec):
    meshing, plain = apps
    _, fc, pairs = bubenec
    first = _route(meshing, *pairs[0], fc).json()["diagnostics"]["planner"]
    assert first == {
        "by": "corridors",
        "mesh": "not built: these obstacles were sent once; built when they are sent again",
    }
    r = _meshed(meshing, *pairs[0], fc)
    assert r.status_code == 200, r.text
    assert r.json()["diagnostics"]["planner"] == {
        "by": "mesh",
        "mesh": "ready: of the same inline obstacles as a recent request",
    }
    for a, b in pairs:
        got, want = _route(meshing, a, b, fc), _route(plain, a, b, fc)
        assert got.status_code == want.status_code, (got.text, want.text)
        if want.status_code != 200:
            assert got.json()["title"] == want.json()["title"]
            continue
        assert got.json()["diagnostics"]["planner"]["by"] == "mesh"
        assert want.json()["diagnostics"]["planner"]["by"] == "corridors"
        g, w = got.json()["features"][0]["properties"], want.json()["features"][0]["properties"]
        assert g["length_m"] == pytest.approx(w["length_m"], rel=1e-9)
    # Alternatives keep their rule on the mesh.
    a, b = pairs[1]
    got, want = _route(meshing, a, b, fc, alternatives=3), _route(plain, a, b, fc, alternatives=3)
    assert [f["properties"]["length_m"] for f in got.json()["features"]] == pytest.approx(
        [f["properties"]["length_m"] for f in want.json()["features"]], rel=1e-9
    )


def test_other_obstacles_or_another_crs_are_not_taken_for_the_same(apps, bubenec):
    meshing, _ = apps
    _, fc, pairs = bubenec
    a, b = pairs[2]
    assert _meshed(meshing, a, b, fc).json()["diagnostics"]["planner"]["by"] == "mesh"
    moved = _plain(fc)
    ring = moved["features"][5]["geometry"]["coordinates"][0]
    ring[1] = [ring[1][0] + 1e-9, ring[1][1]]  # one vertex moved by a tenth of a millimetre
    r = _route(meshing, a, b, moved).json()
    assert r["diagnostics"]["planner"]["by"] == "corridors"
    assert "sent once" in r["diagnostics"]["planner"]["mesh"]
    # The same numbers, read in another CRS, are other obstacles.
    body = {"from": a, "to": b, "obstacles": fc, "crs": "urn:ogc:def:crs:OGC:1.3:CRS84"}
    r = meshing.post("/v1/route", json=body).json()
    assert r["diagnostics"]["planner"]["by"] == "corridors"


def test_mistakes_on_the_mesh_are_said_of_the_request_as_ever(apps, bubenec):
    """An end inside a footprint is refused with the footprint's index and id, on the mesh as by
    corridors; obstacles with a bow-tie polygon are never meshed and still answered."""
    meshing, plain = apps
    polys, fc, pairs = bubenec
    a, b = pairs[0]
    assert _meshed(meshing, a, b, fc).json()["diagnostics"]["planner"]["by"] == "mesh"
    inside = list(shapely.get_coordinates(polys[7].representative_point())[0])
    got, want = _route(meshing, inside, b, fc), _route(plain, inside, b, fc)
    assert got.status_code == want.status_code == 422
    assert got.json()["errors"] == want.json()["errors"]
    assert "b7" in got.json()["detail"]
    bow = _plain(fc)
    x, y = np.array(bow["features"][0]["geometry"]["coordinates"][0][0]) - 4e-4
    bow["features"].append(
        {
            "type": "Feature",
            "properties": {},
            "geometry": {
                "type": "Polygon",
                "coordinates": [[[x, y], [x + 1e-4, y + 1e-4], [x + 1e-4, y], [x, y + 1e-4], [x, y]]],
            },
        }
    )
    for _ in range(2):
        _route(meshing, a, b, bow)
    assert meshing.app.state.layers.recent.settle(WAIT_S)
    r = _route(meshing, a, b, bow)
    assert r.status_code == 200, r.text
    planner = r.json()["diagnostics"]["planner"]
    assert planner["by"] == "corridors" and "is not a valid polygon" in planner["mesh"], planner


def test_no_mesh_is_kept_above_its_bound(tmp_path, bubenec):
    from service.settings import Settings
    from service.web.app import create_app

    _, fc, pairs = bubenec
    with TestClient(create_app(Settings(data_dir=str(tmp_path), recent_mesh_bytes=1024))) as c:
        for _ in range(2):
            _route(c, *pairs[0], fc)
        assert c.app.state.layers.recent.settle(WAIT_S)
        r = _route(c, *pairs[0], fc)
        assert r.status_code == 200, r.text
        planner = r.json()["diagnostics"]["planner"]
        assert planner["by"] == "corridors" and "above the cache's 1024" in planner["mesh"], planner
        assert c.app.state.layers.recent.stats()["bytes"] == 0


def test_a_batch_plans_on_the_mesh_of_obstacles_sent_before(apps, bubenec):
    """A route batch among inline obstacles a plan sent before plans its pairs on their mesh, to the
    lengths the corridors give."""
    meshing, _ = apps
    _, fc, pairs = bubenec
    assert _meshed(meshing, *pairs[0], fc).json()["diagnostics"]["planner"]["by"] == "mesh"
    routes = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": {"type": "MultiPoint", "coordinates": [a, b]}}
            for a, b in pairs
        ],
    }
    got, want = (c.post("/v1/route/batch", json={"routes": routes, "obstacles": fc}) for c in apps)
    assert got.status_code == want.status_code == 200, (got.text, want.text)
    answered = 0
    for g, w in zip(got.json()["features"], want.json()["features"], strict=True):
        assert ("problem" in g["properties"]) == ("problem" in w["properties"])
        if "problem" in w["properties"]:
            continue
        answered += 1
        assert g["properties"]["diagnostics"]["planning"]["planner"]["by"] == "mesh"
        assert w["properties"]["diagnostics"]["planning"]["planner"]["by"] == "corridors"
        assert g["properties"]["length_m"] == pytest.approx(w["properties"]["length_m"], rel=1e-9)
    assert answered >= 4


def test_a_real_server_plans_on_the_mesh_of_obstacles_sent_again(tmp_path, bubenec):
    """Through uvicorn on loopback, as a map client would: the same footprints at every drag, the
    answer on their mesh once it is ready, to the corridors' length."""
    import time

    import httpx

    from ._server import start

    _, fc, pairs = bubenec
    a, b = pairs[1]
    body = {"from": a, "to": b, "obstacles": fc}
    srv = start({"STON_DATA_DIR": str(tmp_path), "STON_RECENT_MESH_BYTES": str(64 << 20)})
    try:
        with httpx.Client(base_url=srv.base, timeout=120) as c:
            first = c.post("/v1/route", json=body).json()
            assert first["diagnostics"]["planner"]["by"] == "corridors"
            got, deadline = first, time.monotonic() + WAIT_S
            while got["diagnostics"]["planner"]["by"] != "mesh" and time.monotonic() < deadline:
                time.sleep(0.05)
                got = c.post("/v1/route", json=body).json()
    finally:
        srv.stop()
    assert got["diagnostics"]["planner"]["mesh"] == "ready: of the same inline obstacles as a recent request"
    want = first["features"][0]["properties"]["length_m"]
    assert got["features"][0]["properties"]["length_m"] == pytest.approx(want, rel=1e-9)


def test_one_set_of_inline_obstacles_is_meshed_at_a_time(tmp_path, bubenec):
    """Many sets of obstacles each sent twice are meshed one after another, not all at once: a set
    sent again while another's build is under way waits for its next request, and says so."""
    import threading

    from service.layers.gpkg import GeoPackageStore
    from service.layers.meshes import INLINE, Meshes

    polys, _, _ = bubenec
    meshes = Meshes(GeoPackageStore(str(tmp_path)), 64 << 20, 1_000_000)
    hold, begun = threading.Event(), []

    def shapes(name, geoms):
        def make():
            begun.append(name)
            if name == "first":
                assert hold.wait(WAIT_S)
            return np.asarray(geoms, dtype=object), None

        return make

    first, second = shapes("first", polys[:40]), shapes("second", polys[40:80])
    for _ in range(2):
        assert meshes.recent("first", first) is None
    for _ in range(3):  # sent again and again while the first is built
        assert meshes.recent("second", second) is None
    assert "one set at a time" in meshes.state_of((INLINE, "second"))
    assert meshes.state_of((INLINE, "first")) == "building"
    hold.set()
    assert meshes.settle(WAIT_S)
    assert begun == ["first"]
    assert meshes.recent("first", first) is not None
    assert meshes.recent("second", second) is None  # sent again: its build begins now
    assert meshes.settle(WAIT_S)
    assert begun == ["first", "second"]
    assert meshes.recent("second", second) is not None
