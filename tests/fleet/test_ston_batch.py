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

from service import fleet
from service.cli import main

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
    got = _read(dest, "routes" if out.endswith(".gpx") else None)
    # In the order the file holds them (FlatGeobuf's index sorts by space), attributes kept.
    order = _read(tmp_path / name, layer)["name"]
    assert got["name"] == order and [int(v) for v in got["ston_index"]] == [0, 1, 2, 3]
    bad = order.index("r3")
    for k in set(range(4)) - {bad}:
        assert got["stop_reason"][k] == "converged"
        assert float(got["length_m"][k]) < float(got["length_before_m"][k])
        assert got["geometry"][k].geom_type == "LineString"
    if "error" in got:  # GPX drops a column that no route fills
        assert "has an end point inside" in got["error"][bad]
    with open(f"{dest}.errors.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["ston_index"] for r in rows] == [str(bad)]
    assert rows[0]["title"] == "Route crosses an obstacle" and "end point inside" in rows[0]["detail"]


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
