"""``ston batch`` over real files, and on a real Dask LocalCluster."""

from __future__ import annotations

import csv
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import shapely

from service.cli import main
from service.pipeline import fleet

# Dask's own sockets to a worker killed on purpose are left to the collector.
pytestmark = pytest.mark.filterwarnings(
    "ignore::ResourceWarning", "ignore::pytest.PytestUnraisableExceptionWarning"
)
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "buildings"
OBSTACLES = str(EXAMPLES / "obstacles.geojson")
BASE = np.array(json.loads((EXAMPLES / "route.geojson").read_text())["geometry"]["coordinates"])
# Straight through the first building: a route that fails, with a message.
_FIRST = json.loads(Path(OBSTACLES).read_text())["features"][0]["geometry"]
THROUGH = shapely.LineString(
    [*shapely.get_coordinates(shapely.from_geojson(json.dumps(_FIRST)).centroid).tolist(), [13.4, 52.52]]
)


def _routes(n: int) -> list:
    rng = np.random.default_rng(5)
    out = []
    for _ in range(n):
        # The example route, shifted a little north or south: each its own answer.
        shift = np.array([0.0, rng.uniform(-2e-6, 2e-6)])
        out.append(shapely.LineString(BASE + shift))
    return out


def _write(path: Path, lines, driver: str, layer: str | None = None, multi: bool = False) -> None:
    geoms = [shapely.MultiLineString([g]) for g in lines] if multi else lines
    names = np.array([f"r{k}" for k in range(len(lines))], dtype=object)
    kw = {"layer": layer} if layer else {}
    pyogrio.raw.write(
        path,
        np.array(shapely.to_wkb(geoms), dtype=object),
        [names],
        ["name"],
        driver=driver,
        crs="EPSG:4326",
        geometry_type="MultiLineString" if multi else "LineString",
        **kw,
    )


def _read(path: Path, layer: str | None = None) -> dict:
    meta, _, wkb, data = pyogrio.raw.read(path, layer=layer)
    cols = {str(f).removeprefix("ogr_"): list(d) for f, d in zip(meta["fields"], data, strict=True)}
    cols["geometry"] = list(shapely.from_wkb(wkb))
    return cols


@pytest.mark.parametrize(
    ("name", "driver", "layer", "multi", "out"),
    [
        ("tracks.gpx", "GPX", "tracks", True, "out.gpx"),
        ("routes.gpkg", "GPKG", None, False, "out.gpkg"),
        ("routes.geojson", "GeoJSON", None, False, "out.geojson"),
        ("routes.fgb", "FlatGeobuf", None, False, "out.geojsonl"),
    ],
)
def test_round_trips_through_the_formats_gis_tools_write(tmp_path, name, driver, layer, multi, out):
    lines = [*_routes(3), THROUGH]
    _write(tmp_path / name, lines, driver, layer, multi)
    dest = tmp_path / out
    assert main(["batch", "tighten", str(tmp_path / name), str(dest), "--obstacles", OBSTACLES, "-q"]) == 0
    got = _read(dest, "tracks" if out.endswith(".gpx") else None)
    if out.endswith(".gpx"):  # tracks stay tracks; the results ride on their points
        points = _read(dest, "track_points")
        first = {int(t): k for k, t in reversed(list(enumerate(points["track_fid"])))}
        for f in ("ston_index", "stop_reason", "length_m", "length_before_m", "error"):
            got[f] = [points[f][first[t]] for t in range(len(got["name"]))]
    # In the order the file holds them (FlatGeobuf's index sorts by space), attributes kept.
    order = _read(tmp_path / name, layer)["name"]
    assert got["name"] == order and [int(v) for v in got["ston_index"]] == [0, 1, 2, 3]
    bad = order.index("r3")
    for k in set(range(4)) - {bad}:
        assert got["stop_reason"][k] == "converged"
        assert float(got["length_m"][k]) < float(got["length_before_m"][k])
        assert got["geometry"][k].geom_type == ("MultiLineString" if multi else "LineString")
    assert "has an end point inside" in got["error"][bad]
    with open(f"{dest}.errors.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["ston_index"] for r in rows] == [str(bad)]
    assert rows[0]["title"] == "Route crosses an obstacle" and "end point inside" in rows[0]["detail"]


def _blob_type(blob: bytes) -> int:
    """The WKB geometry type inside a GeoPackage geometry blob, read by hand (GPKG 1.3, 2.1.3)."""
    assert blob[:2] == b"GP"
    envelope = (0, 32, 48, 48, 64)[(blob[3] >> 1) & 7]
    wkb = blob[8 + envelope :]
    return int.from_bytes(wkb[1:5], "little" if wkb[0] == 1 else "big")


@pytest.mark.parametrize("multi", [False, True])
def test_a_failed_route_fits_its_layer_and_has_nulls_not_sentinels(tmp_path, multi):
    lines = [*_routes(2), THROUGH]
    src = tmp_path / "routes.gpkg"
    if multi:  # the failed route in two parts: the layer is declared to hold it
        far = shapely.LineString([[13.4, 52.52], [13.401, 52.521]])
        lines[2] = shapely.MultiLineString([THROUGH, far])
    geoms = np.array(shapely.to_wkb(lines), dtype=object)
    names = np.array(["a", "b", "c"], dtype=object)
    pyogrio.raw.write(src, geoms, [names], ["name"], driver="GPKG", crs="EPSG:4326", geometry_type="Unknown")
    dest = tmp_path / "out.gpkg"
    assert main(["batch", "tighten", str(src), str(dest), "--obstacles", OBSTACLES, "-q"]) == 0
    # The second reader is sqlite itself, with the GeoPackage tables read as the standard lays them out.
    import sqlite3

    with sqlite3.connect(dest) as db:
        assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        table, declared = db.execute(
            "SELECT table_name, geometry_type_name FROM gpkg_geometry_columns"
        ).fetchone()
        rows = db.execute(
            f'SELECT ston_index, sweeps, length_m, length_before_m, stop_reason, error, geom FROM "{table}" ORDER BY ston_index'
        ).fetchall()
    assert declared == ("MULTILINESTRING" if multi else "LINESTRING")
    assert {_blob_type(r[6]) for r in rows} == {5 if multi else 2}
    failed = rows[2]
    assert failed[:2] == (2, None) and failed[2:5] == (None, None, None) and "inside" in failed[5]
    assert all(r[1] >= 1 and r[2] > 0 and r[5] is None for r in rows[:2])
    # GDAL reads the same nulls, with no warning about the geometry type.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = _read(dest)
    assert np.isnan(np.asarray(got["sweeps"], dtype=float)).tolist() == [False, False, True]
    assert np.isnan(np.asarray(got["length_m"], dtype=float)).tolist() == [False, False, True]
    text = (tmp_path / "out.gpkg.errors.csv").read_bytes()
    assert b"\r" not in text and text.count(os.linesep.encode()) == 2


def _gpx_track(path: Path, lines, start: str = "2024-05-01T10:00:00+00:00") -> list[list[tuple]]:
    """Tracks as a GPS writes them: each vertex with an elevation and a time, through GDAL."""
    from datetime import datetime, timedelta

    t0 = datetime.fromisoformat(start)
    pts, data, truth = [], [[], [], [], [], []], []
    for fid, line in enumerate(lines):
        kept = []
        for k, (x, y) in enumerate(shapely.get_coordinates(line)):
            when = (t0 + timedelta(seconds=10 * k + 1000 * fid)).isoformat().replace("+00:00", "Z")
            ele = 30.0 + k
            pts.append(shapely.Point(x, y))
            for col, v in zip(data, (fid, 0, ele, when, f"r{fid}"), strict=True):
                col.append(v)
            kept.append((x, y, ele, when))
        truth.append(kept)
    pyogrio.raw.write(
        path,
        np.array(shapely.to_wkb(pts), dtype=object),
        [np.array(c, dtype=object if k >= 3 else None) for k, c in enumerate(data)],
        ["track_fid", "track_seg_id", "ele", "time", "track_name"],
        driver="GPX",
        layer="track_points",
        geometry_type="Point",
        crs="EPSG:4326",
    )
    return truth


def test_gpx_tracks_stay_tracks_with_their_elevations_and_times(tmp_path):
    import gpxpy

    src, dest = tmp_path / "walk.gpx", tmp_path / "out.gpx"
    truth = _gpx_track(src, [*_routes(2), THROUGH])
    assert main(["batch", "tighten", str(src), str(dest), "--obstacles", OBSTACLES, "-q"]) == 0
    with dest.open() as f:
        gpx = gpxpy.parse(f)
    assert not gpx.routes and [t.name for t in gpx.tracks] == ["r0", "r1", "r2"]
    for track, given in zip(gpx.tracks, truth, strict=True):
        (segment,) = track.segments
        pts = segment.points
        assert all(p.elevation is not None and p.time is not None for p in pts)
        own = {(round(x, 12), round(y, 12)): (e, w) for x, y, e, w in given}
        kept = [p for p in pts if (round(p.longitude, 12), round(p.latitude, 12)) in own]
        # The ends are the track's own vertices: their values are exactly as sent.
        assert pts[0] in kept and pts[-1] in kept
        for p in kept:
            e, w = own[(round(p.longitude, 12), round(p.latitude, 12))]
            assert p.elevation == e and p.time.isoformat().replace("+00:00", "Z") == w
        # The added corners are interpolated between the track's first and last, in order.
        times = [p.time for p in pts]
        assert times == sorted(times)
        assert len(pts) > len(kept) if track.name != "r2" else len(pts) == len(kept) == len(given)
        assert all(given[0][2] <= p.elevation <= given[-1][2] for p in pts)
    # GDAL reads the same tracks, and the results on their points.
    points = _read(dest, "track_points")
    assert set(points["stop_reason"][: len(gpx.tracks[0].segments[0].points)]) == {"converged"}
    assert pyogrio.read_info(dest, layer="routes", force_feature_count=True)["features"] == 0
    failed = [k for k, t in enumerate(points["track_fid"]) if int(t) == 2]
    assert all(
        "inside" in points["error"][k] and points["length_m"][k] != points["length_m"][k] for k in failed
    )


def test_resume_skips_what_is_written(tmp_path, capsys):
    lines = _routes(5)
    _write(tmp_path / "routes.gpkg", lines, "GPKG")
    dest = tmp_path / "out.gpkg"
    args = ["batch", "tighten", str(tmp_path / "routes.gpkg"), str(dest), "--obstacles", OBSTACLES, "-q"]
    assert main(args) == 0
    full = _read(dest)
    # As if interrupted after three routes: keep the first three rows only.
    keep = tmp_path / "partial.gpkg"
    meta, _, wkb, data = pyogrio.raw.read(dest, max_features=3)
    pyogrio.raw.write(
        keep, wkb, data, list(meta["fields"]), driver="GPKG", crs="EPSG:4326", geometry_type="LineString"
    )
    capsys.readouterr()
    assert (
        main(
            [
                "batch",
                "tighten",
                str(tmp_path / "routes.gpkg"),
                str(keep),
                "--obstacles",
                OBSTACLES,
                "--resume",
                "-q",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "2 routes solved" in err and "3 already done" in err
    again = _read(keep)
    assert [int(v) for v in again["ston_index"]] == [0, 1, 2, 3, 4]
    assert again["length_m"] == full["length_m"]


def _items(n: int) -> list:
    return [
        (
            k,
            {
                "type": "Feature",
                "properties": {"name": f"r{k}"},
                "geometry": json.loads(shapely.to_geojson(g)),
            },
        )
        for k, g in enumerate(_routes(n))
    ]


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", host="127.0.0.1"
        ) as c,
        Client(c) as client,
    ):
        yield c, client


def test_a_local_cluster_answers_bit_for_bit_as_one_process(cluster):
    _, client = cluster
    spec = fleet.Spec("tighten", {}, OBSTACLES)
    items = _items(24)
    here = dict(fleet.run_local(spec, items))
    there = dict(fleet.run_dask(spec, items, client))
    assert sorted(there) == list(range(24))
    for k in range(24):
        a, b = here[k], there[k]
        assert a["geometry"] == b["geometry"]  # the same floats, vertex for vertex
        assert a["properties"]["length_m"] == b["properties"]["length_m"]


def test_a_worker_killed_mid_batch_loses_no_route(cluster):
    _, client = cluster
    spec = fleet.Spec("tighten", {"schedule": "paper", "max_sweeps": 100}, OBSTACLES)
    items = _items(16)
    here = dict(fleet.run_local(spec, items))
    pids = client.run(os.getpid)
    answers: dict[int, dict] = {}
    seen = 0
    killed = False
    for index, answer in fleet.run_dask(spec, items, client):
        assert index not in answers, "a route answered twice"
        answers[index] = answer
        seen += 1
        if not killed and seen >= 4:
            os.kill(next(iter(pids.values())), signal.SIGKILL)
            killed = True
    assert killed and sorted(answers) == list(range(16))
    for k in range(16):
        assert answers[k]["geometry"] == here[k]["geometry"]
    deadline = time.monotonic() + 60
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)  # the nanny brings the worker back


def test_the_cli_on_a_local_cluster(tmp_path):
    _write(tmp_path / "routes.gpkg", _routes(6), "GPKG")
    one, two = tmp_path / "one.gpkg", tmp_path / "two.gpkg"
    assert (
        main(["batch", "tighten", str(tmp_path / "routes.gpkg"), str(one), "--obstacles", OBSTACLES, "-q"])
        == 0
    )
    assert (
        main(
            [
                "batch",
                "tighten",
                str(tmp_path / "routes.gpkg"),
                str(two),
                "--obstacles",
                OBSTACLES,
                "--workers",
                "2",
                "-q",
            ]
        )
        == 0
    )
    a, b = _read(one), _read(two)
    assert a["length_m"] == b["length_m"] and a["ston_index"] == b["ston_index"]
    assert [g.wkb for g in a["geometry"]] == [g.wkb for g in b["geometry"]]


def test_obstacles_from_a_servers_layer(tmp_path):
    """--layer with --server: the layer's features near the routes come over
    HTTP, and the answers are those of the same features from a file."""
    import httpx

    from tests.service import _server

    srv = _server.start({"STON_DATA_DIR": str(tmp_path / "data"), "STON_ADMIN_TOKEN": "t"})
    try:
        headers = {"Authorization": "Bearer t", "Content-Type": "application/json"}
        r = httpx.put(srv.base + "/v1/layers/block", content=Path(OBSTACLES).read_bytes(), headers=headers)
        assert r.status_code == 201, r.text
        _write(tmp_path / "routes.gpkg", _routes(3), "GPKG")
        remote, local = tmp_path / "remote.gpkg", tmp_path / "local.gpkg"
        args = [
            "batch",
            "tighten",
            str(tmp_path / "routes.gpkg"),
            str(remote),
            "--layer",
            "block",
            "--server",
            srv.base,
        ]
        assert main([*args, "-q"]) == 0
    finally:
        srv.stop()
    assert (
        main(["batch", "tighten", str(tmp_path / "routes.gpkg"), str(local), "--obstacles", OBSTACLES, "-q"])
        == 0
    )
    a, b = _read(remote), _read(local)
    assert a["error"] == b["error"] == [None] * 3
    assert [float(v) for v in a["length_m"]] == pytest.approx([float(v) for v in b["length_m"]], rel=1e-9)


def test_an_async_batch_job_runs_on_the_cluster_and_survives_a_killed_worker(cluster, tmp_path):
    """OGC API – Processes' tighten-batch with STON_DASK_SCHEDULER: the job is partitioned as
    ston batch partitions it, a worker killed mid-job loses no route, and the answers are the
    in-process ones, vertex for vertex."""
    import httpx

    from ..service._server import start

    c, client = cluster
    deadline = time.monotonic() + 60
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    items = _items(40)
    options = {"schedule": "paper", "max_sweeps": 100}
    here = dict(fleet.run_local(fleet.Spec("tighten", options, OBSTACLES), items))
    srv = start({"STON_DATA_DIR": str(tmp_path / "data"), "STON_DASK_SCHEDULER": c.scheduler_address})
    try:
        inputs = {
            "routes": {"type": "FeatureCollection", "features": [f for _, f in items]},
            "obstacles": json.loads(Path(OBSTACLES).read_text()),
            "options": options,
        }
        r = httpx.post(
            f"{srv.base}/ogc/processes/tighten-batch/execution",
            json={"inputs": inputs},
            headers={"Prefer": "respond-async"},
            timeout=30,
        )
        assert r.status_code == 201, r.text
        url = r.headers["location"]
        pids = client.run(os.getpid)
        killed = False
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            status = httpx.get(url, timeout=10).json()
            if not killed and status["status"] == "running" and status["progress"] > 0:
                assert "on tcp://" in status["message"]  # on the cluster, not in the server
                os.kill(next(iter(pids.values())), signal.SIGKILL)
                killed = True
            if status["status"] in ("successful", "failed"):
                break
            time.sleep(0.05)
        assert status["status"] == "successful", status
        answer = httpx.get(url + "/results", timeout=30).json()
        assert answer["summary"]["cluster"] == c.scheduler_address and answer["summary"]["solved"] == 40
        for k, feature in enumerate(answer["features"]):
            assert feature["geometry"] == here[k]["geometry"]
        assert killed, "the job finished before a worker could be killed"
    finally:
        srv.stop()
    deadline = time.monotonic() + 60
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)


def _pairs() -> list:
    """From/to pairs as a planner's file holds them: a line (only its ends count), a MultiPoint,
    and one whose end is inside the first building."""
    inside = shapely.get_coordinates(THROUGH)[0]
    return [
        shapely.LineString([BASE[0], BASE[len(BASE) // 2], BASE[-1]]),
        shapely.MultiPoint([BASE[-1], BASE[1]]),
        shapely.LineString([BASE[0], inside]),
    ]


def test_route_mode_plans_each_pair_as_ston_route_does(tmp_path):
    src, dest = tmp_path / "pairs.gpkg", tmp_path / "paths.gpkg"
    pyogrio.raw.write(
        src,
        np.array(shapely.to_wkb(_pairs()), dtype=object),
        [np.array(["line", "points", "inside"], dtype=object)],
        ["name"],
        driver="GPKG",
        crs="EPSG:4326",
        geometry_type="Unknown",
    )
    assert main(["batch", "route", str(src), str(dest), "--obstacles", OBSTACLES, "-q"]) == 0
    got = _read(dest)
    assert got["name"] == ["line", "points", "inside"]
    for k, (a, b) in enumerate([(BASE[0], BASE[-1]), (BASE[-1], BASE[1])]):
        one = tmp_path / f"one{k}.geojson"
        ends = [",".join(map(str, p)) for p in (a, b)]
        assert main(["route", *ends, OBSTACLES, "-o", str(one)]) == 0
        best = json.loads(one.read_text())["features"][0]
        assert float(got["length_m"][k]) == best["properties"]["length_m"]
        line = got["geometry"][k]
        assert np.allclose(shapely.get_coordinates(line), best["geometry"]["coordinates"], atol=1e-12)
        assert got["stop_reason"][k] == "converged" and got["error"][k] is None
    # The pair ending inside a building: its own line kept, the problem pointing at that end.
    assert got["length_m"][2] is None or np.isnan(float(got["length_m"][2]))
    assert "/coordinates/1" in got["error"][2] and "lies inside feature 0 of" in got["error"][2]
    assert got["geometry"][2].equals(_pairs()[2])


def test_route_mode_on_a_local_cluster_answers_as_one_process(cluster):
    _, client = cluster
    spec = fleet.Spec("route", {"alternatives": 2}, OBSTACLES)
    items = [
        (k, {"type": "Feature", "properties": {}, "geometry": json.loads(shapely.to_geojson(g))})
        for k, g in enumerate(_pairs())
    ]
    here = dict(fleet.run_local(spec, items))
    there = dict(fleet.run_dask(spec, items, client))
    assert sorted(there) == [0, 1, 2]
    for k in (0, 1):
        assert there[k]["geometry"] == here[k]["geometry"]
        p = there[k]["properties"]
        assert p["length_m"] == here[k]["properties"]["length_m"] and p["rank"] == 1
        assert p["diagnostics"]["planning"]["alternatives_asked"] == 2
    assert there[2]["properties"]["problem"] == here[2]["properties"]["problem"]
    assert there[2]["properties"]["problem"]["errors"][0]["pointer"].endswith("/geometry/coordinates/1")


@pytest.mark.parametrize(
    ("mode", "out", "keep"),
    [
        ("route", "paths.gpx", False),
        ("tighten", "tight.gpx", False),
        ("tighten", "tight.geojson", False),
        ("route", "paths.geojsonl", False),
        ("tighten", "tight.geojson", True),
        ("tighten", "tight.gpkg", False),
    ],
)
def test_every_file_lands_where_it_belongs_read_back_by_gdal(tmp_path, mode, out, keep):
    """Routes in EPSG:3857 (as QGIS writes a web map's layer): GPX is WGS 84 lon/lat by
    definition and GeoJSON by RFC 7946, so both are written so; --keep-crs keeps a GeoJSON
    in the routes' CRS, and a GeoPackage keeps it always.  GDAL reads each file back, and
    every position is within 1e-9° (or 1e-4 m) of the answer's own, on the ground."""
    from pyproj import Transformer

    to_m = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)
    lines = [shapely.transform(g, lambda xy: np.column_stack(to_m.transform(*xy.T))) for g in _routes(2)]
    src = tmp_path / "routes.gpkg"
    names = np.array(["r0", "r1"], dtype=object)
    pyogrio.raw.write(
        src,
        np.array(shapely.to_wkb(lines), dtype=object),
        [names],
        ["name"],
        driver="GPKG",
        crs="EPSG:3857",
        geometry_type="LineString",
    )
    dest = tmp_path / out
    args = [
        "batch",
        mode,
        str(src),
        str(dest),
        "--obstacles",
        OBSTACLES,
        "-q",
        *(["--keep-crs"] if keep else []),
    ]
    assert main(args) == 0
    layer = "routes" if out.endswith(".gpx") else None  # lines in, <rte> out
    _, _, wkb, _ = pyogrio.raw.read(dest, layer=layer)
    got = [shapely.get_coordinates(g) for g in shapely.from_wkb(wkb)]
    assert len(got) == 2
    text = dest.read_text() if not out.endswith(".gpkg") else ""
    lonlat = out.endswith((".gpx", ".geojson", ".geojsonl")) and not keep
    if lonlat:
        for xy in got:
            assert np.all(np.abs(xy[:, 0] - 13.39) < 0.05) and np.all(np.abs(xy[:, 1] - 52.52) < 0.05)
        assert '"crs"' not in text  # RFC 7946: no crs member
    else:
        for xy in got:
            assert np.all(np.abs(xy[:, 0] - 1.4907e6) < 1e4) and np.all(np.abs(xy[:, 1] - 6.887e6) < 1e4)
    # The same answers the service gives, in the CRS each file says.
    from fastapi.testclient import TestClient

    from service.web.app import app

    obstacles = json.loads(Path(OBSTACLES).read_text())
    with TestClient(app) as c:
        for line, xy in zip(lines, got, strict=True):
            # The route asked in lon/lat, with the obstacles file's own lon/lat.
            ends = np.column_stack(to_m.transform(*shapely.get_coordinates(line).T, direction="INVERSE"))
            body = {"obstacles": obstacles}
            if mode == "route":
                body |= {"from": ends[0].tolist(), "to": ends[-1].tolist()}
                answer = c.post("/v1/route", json=body).json()["features"][0]
            else:
                body |= {"route": {"type": "LineString", "coordinates": ends.tolist()}}
                answer = c.post("/v1/tighten", json=body).json()
            want = np.asarray(answer["geometry"]["coordinates"])
            assert xy.shape == want.shape
            if lonlat:
                assert np.max(np.abs(xy - want)) < 1e-9
            else:
                assert np.max(np.abs(xy - np.column_stack(to_m.transform(*want.T)))) < 1e-4


def test_keep_crs_is_for_geojson_only(tmp_path, capsys):
    src = tmp_path / "routes.geojson"
    _write(src, _routes(1), "GeoJSON")
    assert (
        main(
            [
                "batch",
                "tighten",
                str(src),
                str(tmp_path / "o.gpx"),
                "--obstacles",
                OBSTACLES,
                "--keep-crs",
                "-q",
            ]
        )
        == 2
    )
    assert "--keep-crs is for GeoJSON output" in capsys.readouterr().err


def test_on_crossing_detour_takes_a_crossing_route_round(tmp_path, capsys):
    """A route straight through a building is an error row by default, and with --on-crossing
    detour is taken round it first, as the service's option does."""
    first = shapely.from_geojson(json.dumps(_FIRST))
    x0, y0, x1, y1 = first.bounds
    across = shapely.LineString([[x0 - 5e-5, (y0 + y1) / 2], [x1 + 5e-5, (y0 + y1) / 2]])
    src = tmp_path / "routes.gpkg"
    _write(src, [*_routes(1), across], "GPKG")
    refused, detoured = tmp_path / "refused.gpkg", tmp_path / "detoured.gpkg"
    assert main(["batch", "tighten", str(src), str(refused), "--obstacles", OBSTACLES, "-q"]) == 0
    assert (
        main(
            [
                "batch",
                "tighten",
                str(src),
                str(detoured),
                "--obstacles",
                OBSTACLES,
                "--on-crossing",
                "detour",
                "-q",
            ]
        )
        == 0
    )
    a, b = _read(refused), _read(detoured)
    assert (
        "enters the interior of feature 0" in a["error"][1]
        and "--on-crossing detour takes it round" in a["error"][1]
    )
    assert not b["error"][1] and b["length_m"][1] > 0
    assert (
        main(
            [
                "batch",
                "route",
                str(src),
                str(tmp_path / "p.gpkg"),
                "--obstacles",
                OBSTACLES,
                "--on-crossing",
                "detour",
                "-q",
            ]
        )
        == 2
    )
    assert "--on-crossing is tighten's and smooth's" in capsys.readouterr().err


@pytest.mark.parametrize("out", ["out.gpkg", "out.gpx", "out.geojson", "out.fgb"])
def test_a_batchs_file_sent_back_to_ston_batch_comes_back_the_same(tmp_path, out):
    """What ston batch writes, it reads back: the answers, sent again as routes, come back with
    their lengths to 1e-9, and the file's result columns are replaced by the new run's, not
    kept beside them (a GeoPackage sent back was a traceback: its ston_index twice)."""
    _write(tmp_path / "in.gpkg", _routes(3), "GPKG")
    first, again = tmp_path / out, tmp_path / f"again-{out}"
    for src, dest in ((tmp_path / "in.gpkg", first), (first, again)):
        assert main(["batch", "tighten", str(src), str(dest), "--obstacles", OBSTACLES, "-q"]) == 0
    layer = "routes" if out.endswith(".gpx") else None
    a, b = _read(first, layer), _read(again, layer)
    assert [int(v) for v in b["ston_index"]] == [0, 1, 2]
    assert list(b["stop_reason"]) == ["converged"] * 3
    for x, y in zip(a["length_m"], b["length_m"], strict=True):
        assert abs(float(y) - float(x)) <= 1e-9 * float(x)
    assert sorted(b) == sorted(a)  # the same columns: none twice, none added
