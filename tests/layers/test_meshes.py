"""A layer's navigation mesh: plans on it are the corridors' plans, it is built once per version
and never used for another, and the meshes a worker keeps are bounded."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import shapely

from service.layers import Layers
from service.layers.model import Prepared
from service.pipeline import plan
from service.pipeline.clock import Clock
from service.pipeline.stages import Call
from service.settings import Settings

from .. import datasets

SETTINGS = Settings(max_deadline_ms=600_000, default_deadline_ms=600_000)


def _put(store, name: str, geoms: np.ndarray):
    meta, _ = store.put(name, Prepared(geoms, list(range(len(geoms))), [b"{}"] * len(geoms)))
    return meta


def _pairs(geoms: np.ndarray, n: int, seed: int) -> list[tuple[list[float], list[float]]]:
    """Points between the buildings (a metre from every one, and in no courtyard), in lon/lat, far
    enough apart that a path must wind among them."""
    rng = np.random.default_rng(seed)
    blocks = shapely.get_parts(shapely.union_all(geoms))  # a yard walled in by touching houses too
    tree = shapely.STRtree(shapely.polygons(shapely.get_exterior_ring(blocks)))
    x0, y0, x1, y1 = shapely.total_bounds(geoms)
    out = []
    while len(out) < n:
        a, b = rng.uniform([x0, y0], [x1, y1], (2, 2))
        if np.hypot(*(a - b)) < 0.3 * (x1 - x0):
            continue
        if any(len(tree.query(shapely.Point(p).buffer(1.5e-5), "intersects")) for p in (a, b)):
            continue
        out.append((a.tolist(), b.tolist()))
    return out


def _route(layers: Layers, a, b, name: str = "town", **options):
    doc = {"from": a, "to": b, "obstacles": {"layer": name}, "options": options}
    return plan.route(doc, Call(SETTINGS, Clock(), layers=layers))


def test_plans_on_a_layers_mesh_are_its_corridors_plans(store):
    """On Bubeneč's 144 real footprints, stored: once the mesh is built, each plan is made on it
    (no corridor), and its paths are the corridors' to 1e-9 of their length, alternatives too."""
    geoms = datasets.bubenec_lonlat()
    meta = _put(store, "town", geoms)
    meshed = Layers(store, 64 << 20)
    cornered = Layers(store, 64 << 20, mesh_bytes=0)  # a mesh too large for its cache: corridors
    assert meshed.meshes.get(meta, wait=120) is not None
    assert cornered.meshes.get(meta, wait=120) is None
    for a, b in _pairs(geoms, 6, 1):
        for k in (1, 3):
            got = _route(meshed, a, b, alternatives=k)
            want = _route(cornered, a, b, alternatives=k)
            assert got["diagnostics"]["planner"]["by"] == "mesh"
            assert got["diagnostics"]["corridors"] == 0 and got["diagnostics"]["proven"] is True
            assert want["diagnostics"]["planner"]["by"] == "corridors"
            assert want["diagnostics"]["planner"]["mesh"].startswith("not meshed: its mesh of")
            lengths = [f["properties"]["length_m"] for f in got["features"]]
            assert lengths[0] == pytest.approx(want["features"][0]["properties"]["length_m"], rel=1e-9)
            if k == 1:
                assert len(lengths) == 1
            assert lengths == sorted(lengths)


def test_a_mesh_is_built_once_in_the_background_and_never_used_for_another_version(store):
    """The first plan through a new version is answered by corridors while its mesh is built, in
    the background, once however many ask at the same time; a layer replaced by one with a wall
    across the way is planned round the wall, never on the old version's mesh."""
    geoms = datasets.bubenec_lonlat()
    meta = _put(store, "town", geoms)
    layers = Layers(store, 64 << 20)
    (a, b), *_ = _pairs(geoms, 1, 2)
    first = _route(layers, a, b)
    assert first["diagnostics"]["planner"]["by"] == "corridors"
    assert first["diagnostics"]["planner"]["mesh"] in ("building", "ready")
    threads = [
        threading.Thread(target=layers.meshes.get, args=(meta,), kwargs={"wait": 120}) for _ in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert layers.meshes.get(meta, wait=120) is not None
    assert layers.meshes.stats()["built"] == 1
    old = _route(layers, a, b)
    assert old["diagnostics"]["planner"]["by"] == "mesh"
    # A wall across the whole town between the two points' middle: the way round it is longer.
    mid = (np.array(a) + np.array(b)) / 2
    d = np.array(b) - np.array(a)
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    wall = shapely.LineString([mid - 0.006 * n, mid + 0.006 * n]).buffer(2e-6)
    wall = shapely.difference(wall, shapely.union_all([shapely.Point(p).buffer(3e-5) for p in (a, b)]))
    new = _put(store, "town", np.array([*geoms, wall], dtype=object))
    assert new.version != meta.version
    during = _route(layers, a, b)  # the new version's mesh is not built yet: corridors
    assert during["diagnostics"]["planner"]["by"] == "corridors"
    assert layers.meshes.get(new, wait=120) is not None
    after = _route(layers, a, b)
    assert after["diagnostics"]["planner"]["by"] == "mesh"
    longer = after["features"][0]["properties"]["length_m"]
    assert longer == pytest.approx(during["features"][0]["properties"]["length_m"], rel=1e-9)
    assert longer > old["features"][0]["properties"]["length_m"] + 1.0


def test_the_meshes_a_worker_keeps_are_bounded_by_their_bytes(store):
    """Filled past its limit, the cache drops the least recently used meshes and never holds more
    bytes than it may; a mesh larger than the whole cache is refused, and says why."""
    geoms = datasets.bubenec_lonlat()
    metas = [_put(store, f"town-{i}", geoms[i * 30 : (i + 1) * 30]) for i in range(4)]
    probe = Layers(store, 64 << 20)
    sizes = [probe.meshes.get(m, wait=120).nbytes for m in metas]
    limit = sizes[0] + sizes[1] + sizes[2] // 2
    layers = Layers(store, 64 << 20, mesh_bytes=limit)
    for m in metas:
        assert layers.meshes.get(m, wait=120) is not None
        assert layers.meshes.stats()["bytes"] <= limit
    stats = layers.meshes.stats()
    assert stats["meshes"] < len(metas) and stats["built"] + stats["loaded"] == len(metas)
    assert layers.meshes.state(metas[-1]) == "ready" and layers.meshes.state(metas[0]) == "not built"
    tiny = Layers(store, 64 << 20, mesh_bytes=min(sizes) - 1)
    assert tiny.meshes.get(metas[0], wait=120) is None
    assert tiny.meshes.state(metas[0]).startswith("not meshed: its mesh of")
    assert tiny.meshes.stats()["bytes"] == 0


def test_a_layer_one_gnomonic_plane_cannot_hold_is_planned_by_corridors(store):
    """The world's countries reach beyond one plane: not meshed, and said so; plans through them
    keep their corridors."""
    import pyogrio.raw

    _, _, wkb, _ = pyogrio.raw.read(datasets.path("naturalearth"))
    world = np.asarray(shapely.from_wkb(wkb), dtype=object)
    meta = _put(store, "world", world)
    layers = Layers(store, 64 << 20)
    assert layers.meshes.get(meta, wait=120) is None
    assert "gnomonic plane" in layers.meshes.state(meta)
    out = _route(layers, [4.5, 42.8], [6.0, 41.5], name="world")  # across the Gulf of Lion
    assert out["diagnostics"]["planner"]["by"] == "corridors"
    assert "gnomonic plane" in out["diagnostics"]["planner"]["mesh"]


def test_a_mesh_search_the_deadline_stops_answers_what_it_found_and_says_so(store, monkeypatch):
    """Stopped after its best path but before the alternatives asked for, a plan on the mesh answers
    that path with a warning that says how many of the paths were found."""
    from dataclasses import replace

    import ston_plan

    geoms = datasets.bubenec_lonlat()
    meta = _put(store, "town", geoms)
    layers = Layers(store, 64 << 20)
    assert layers.meshes.get(meta, wait=120) is not None
    search = ston_plan.channels

    def best_then_stop(mesh, s, g, k=1, **kw):
        return replace(search(mesh, s, g, 1), stopped=True, exhausted=True)

    monkeypatch.setattr(ston_plan, "channels", best_then_stop)
    (a, b), *_ = _pairs(geoms, 1, 3)
    out = _route(layers, a, b, alternatives=3)
    assert out["diagnostics"]["planner"]["by"] == "mesh"
    assert len(out["features"]) == 1 and out["diagnostics"]["search_exhausted"] is True
    assert any(
        "1 of the 3 paths asked for was found on the layer's mesh" in w
        for w in out["diagnostics"]["warnings"]
    )


def test_the_versions_a_worker_refused_to_mesh_are_bounded(store, monkeypatch):
    """Each refused version is remembered (so it is not built again at every plan), but only the
    latest REMEMBER of them: the oldest are forgotten, and a use of one tries again."""
    from service.layers import meshes

    monkeypatch.setattr(meshes, "REMEMBER", 2)
    geoms = datasets.bubenec_lonlat()
    metas = [_put(store, f"town-{i}", geoms[i * 10 : (i + 1) * 10]) for i in range(3)]
    layers = Layers(store, 64 << 20, mesh_bytes=1)  # every mesh is larger than the cache
    for m in metas:
        assert layers.meshes.get(m, wait=120) is None
    assert layers.meshes.state(metas[0]) == "not built"  # forgotten
    assert all(layers.meshes.state(m).startswith("not meshed") for m in metas[1:])
    assert layers.meshes.get(metas[0], wait=120) is None  # asked again: loaded or built, and refused
    assert layers.meshes.stats()["built"] + layers.meshes.stats()["loaded"] == 4
    assert layers.meshes.state(metas[0]).startswith("not meshed")


def test_a_second_worker_plans_on_the_mesh_another_built_without_building_it(make_app):
    """Two apps on one store, as two workers or two replicas: once the first has built the layer's
    mesh (begun by the PUT, in the background) and stored it beside the version, the second's very
    first plan is made on it, loaded, not built; the two answer the same path."""
    import orjson

    from .conftest import TOKEN

    geoms = datasets.bubenec_lonlat()
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": orjson.loads(shapely.to_geojson(g))}
            for g in geoms
        ],
    }
    one, two = make_app(), make_app()
    r = one.put(
        "/v1/layers/town",
        content=orjson.dumps(fc),
        headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
    )
    assert r.status_code == 201, r.text
    meta = one.app.state.layers.store.meta("town")
    # The PUT began the version's mesh, before any plan asked for it.
    assert one.app.state.layers.meshes.state(meta) in ("building", "ready")
    (a, b), *_ = _pairs(geoms, 1, 4)
    body = {"from": a, "to": b, "obstacles": {"layer": "town"}}
    assert one.app.state.layers.meshes.get(meta, wait=120) is not None
    assert one.app.state.layers.meshes.stats()["built"] == 1
    assert two.app.state.layers.store.mesh(meta) is not None  # stored beside the version
    got = two.post("/v1/route", json=body).json()
    assert got["diagnostics"]["planner"]["by"] == "mesh"
    stats = two.app.state.layers.meshes.stats()
    assert (stats["built"], stats["loaded"]) == (0, 1)
    want = one.post("/v1/route", json=body).json()
    assert want["diagnostics"]["planner"]["by"] == "mesh"
    assert got["features"][0]["geometry"] == want["features"][0]["geometry"]


def test_a_stored_mesh_goes_with_its_version_and_is_never_used_for_another(store):
    """A mesh is stored for the version it was built for; replaced twice, that version's mesh is gone
    from the store; and a stored mesh offered for another version is refused."""
    from service.layers import meshes

    geoms = datasets.bubenec_lonlat()
    v1 = _put(store, "town", geoms)
    lm = Layers(store, 64 << 20).meshes.get(v1, wait=120)
    assert lm is not None and store.mesh(v1) is not None
    v2 = _put(store, "town", geoms[:-1])
    with pytest.raises(ValueError, match="not " + v2.version):
        meshes.load(meshes.dump(lm), v2)
    with pytest.raises(ValueError, match="unreadable"):
        meshes.load(b"not a mesh", v2)
    store.put_mesh(v1, meshes.dump(lm))  # a late build of a version no longer in force is not kept as v2's
    assert store.mesh(v2) is None
    _put(store, "town", geoms[:-2])
    assert store.mesh(v1) is None
    again = meshes.load(meshes.dump(lm), v1)
    assert np.array_equal(again.mesh.tris, lm.mesh.tris) and again.plane.label == lm.plane.label


def test_no_path_on_a_mesh_names_the_end_a_courtyard_walls_in(store):
    """One end in one of Bubeneč's courtyards (a hole of a block, off every building), the other in
    the street: no path, and the answer says which end the buildings wall in."""
    from service.problems import Problem

    geoms = datasets.bubenec_lonlat()
    meta = _put(store, "town", geoms)
    layers = Layers(store, 64 << 20)
    assert layers.meshes.get(meta, wait=120) is not None
    blocks = shapely.get_parts(shapely.union_all(geoms))
    yards = [shapely.Polygon(r) for b in blocks for r in b.interiors if shapely.Polygon(r).area > 1e-9]
    yard = next(
        y
        for y in yards
        if not shapely.intersects(shapely.union_all(geoms), y.buffer(-1e-6).representative_point())
    )
    inside = list(yard.buffer(-1e-6).representative_point().coords[0])
    (street, _), *_ = _pairs(geoms, 1, 5)
    for a, b, end in ((inside, street, "from"), (street, inside, "to")):
        with pytest.raises(Problem) as e:
            _route(layers, a, b)
        assert e.value.title == "No path" and f"wall {end} in" in e.value.detail


def test_an_import_builds_and_stores_the_mesh_so_a_server_plans_on_it_at_once(tmp_path, capsys):
    """``ston layer import`` into a local store builds the version's mesh and stores it beside the
    version; a server on that store then makes its very first plan on it, loaded, not built."""
    import json
    from pathlib import Path

    from fastapi.testclient import TestClient

    from service.cli import main
    from service.web.app import create_app

    pbf = Path(__file__).resolve().parents[2] / "examples" / "osm-finland" / "town.osm.pbf"
    data = tmp_path / "data"
    assert (
        main(
            [
                "layer",
                "import",
                "town",
                str(pbf),
                "--where",
                "building IS NOT NULL",
                "-q",
                "--data-dir",
                str(data),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "navigation mesh: built in" in captured.err and "and stored" in captured.err
    meta = json.loads(captured.out)
    with TestClient(create_app(Settings(data_dir=str(data), max_deadline_ms=600_000))) as c:
        body = {"from": [26.9410, 60.5318], "to": [26.9515, 60.5352], "obstacles": {"layer": "town"}}
        got = c.post("/v1/route", json=body).json()
        assert got["diagnostics"]["planner"] == {"by": "mesh", "mesh": "ready"}, got["diagnostics"]
        stats = c.app.state.layers.meshes.stats()
        assert (stats["built"], stats["loaded"]) == (0, 1)
        assert got["features"][0]["properties"]["diagnostics"]["layers"][0]["version"] == meta["version"]


def test_a_put_begins_the_mesh_unless_told_not_to(make_app):
    """STON_MESH_ON_WRITE=false: a PUT writes the version and nothing more; its mesh waits for
    the version's first plan."""
    import orjson

    from .conftest import TOKEN

    geoms = datasets.bubenec_lonlat()[:20]
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": orjson.loads(shapely.to_geojson(g))}
            for g in geoms
        ],
    }
    for on, name in ((False, "lazy"), (True, "eager")):
        c = make_app(mesh_on_write=on)
        r = c.put(
            f"/v1/layers/{name}",
            content=orjson.dumps(fc),
            headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
        )
        assert r.status_code == 201, r.text
        meta = c.app.state.layers.store.meta(name)
        state = c.app.state.layers.meshes.state(meta)
        assert (state in ("building", "ready")) if on else state == "not built", (on, state)


def test_a_plan_from_a_door_through_a_layer_is_the_same_plan_with_the_obstacles_inline(store):
    """From and to on the walls of stored footprints (a door mid-wall, a corner): through the
    layer's mesh the plan is answered, as long as the one given the same footprints inline."""
    squares = [shapely.box(13.400, 52.500, 13.401, 52.501), shapely.box(13.402, 52.500, 13.403, 52.501)]
    meta = _put(store, "doors", np.array(squares, dtype=object))
    layers = Layers(store, 64 << 20)
    assert layers.meshes.get(meta, wait=120) is not None
    inline = [
        {
            "type": "Feature",
            "geometry": {"type": "Polygon", "coordinates": [np.asarray(p.exterior.coords).tolist()]},
        }
        for p in squares
    ]
    ends = [
        ([13.4005, 52.500], [13.4025, 52.5012]),  # mid-wall to the open
        ([13.401, 52.5005], [13.4035, 52.5005]),  # an east wall, past the second square
        ([13.400, 52.500], [13.4035, 52.5012]),  # a corner
    ]
    for a, b in ends:
        through = _route(layers, a, b, "doors")
        given = plan.route({"from": a, "to": b, "obstacles": inline}, Call(SETTINGS, Clock(), layers=layers))
        assert through["diagnostics"]["planner"]["by"] == "mesh" and through["diagnostics"]["proven"] is True
        length = through["features"][0]["properties"]["length_m"]
        assert length == pytest.approx(given["features"][0]["properties"]["length_m"], rel=1e-9)


def test_a_meshed_layer_is_read_into_the_tile_cache_so_its_first_plans_read_no_store(store):
    """Once a version's mesh is ready, its tiles are in the worker's cache (when the layer takes at
    most half of it): plans anywhere on the layer find every obstacle tile there, none missed.  A
    cache too small to hold it well is left to fill as plans go."""
    geoms = datasets.bubenec_lonlat()
    meta = _put(store, "town", geoms)
    layers = Layers(store, 64 << 20)
    assert layers.meshes.get(meta, wait=120) is not None
    assert layers.cache.stats()["tiles"] > 0 and layers.cache.stats()["misses"] == 0
    for a, b in _pairs(geoms, 3, 2):
        assert _route(layers, a, b)["diagnostics"]["planner"]["by"] == "mesh"
    stats = layers.cache.stats()
    assert stats["hits"] > 0 and stats["misses"] == 0
    small = Layers(store, int(len(geoms) * 440 / 2))  # the layer would take twice its cache
    assert small.meshes.get(meta, wait=120) is not None
    assert small.cache.stats()["tiles"] == 0
