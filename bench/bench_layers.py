"""Obstacle layers: import speed, latency against inline obstacles, and the
service's p50/p99 with 1 and 2 workers, for both stores.

A synthetic city of 1e6 houses with shared walls (``make_city.py``) is
imported into a GeoPackage store and into a throwaway PostGIS cluster.
Routes are 50 vertices over about 1 km of streets.

1. Import: ``imports.from_file`` (read with pyogrio, repair) then the store's
   ``put``, as ``ston layer import`` does; rows per second.
2. Latency, one worker, one request at a time over keep-alive, for the same
   40 routes: with ``{"layer": ...}`` against a layer of 1e3 houses and one
   of 1e6 (the 1e3 are the 1e6's houses around the routes), and with
   exactly the houses that meet each route's hull sent inline.  Medians of
   five passes after a warm-up pass, all in one run.
3. Load: 400 requests (200 routes spread over the city, twice) from two
   client threads, new connection each, against 1 and 2 uvicorn workers:
   p50, p99, throughput and the tile cache's hit rate.

Run ``python bench/bench_layers.py`` (``--houses 100000`` for a quicker run);
writes ``bench/results/layers.json``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import orjson
import pyogrio.raw
import shapely
from _common import table, write

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import make_city  # noqa: E402

from service.layers.gpkg import GeoPackageStore  # noqa: E402
from service.layers.postgis import PostGISStore  # noqa: E402
from service.pipeline.imports import file_importer  # noqa: E402
from tests.layers._postgres import Cluster  # noqa: E402
from tests.service import _server  # noqa: E402

TOKEN = "bench"


def _collection(geoms: np.ndarray, ids: list[str]) -> bytes:
    feats = b",".join(
        b'{"type":"Feature","id":"' + i.encode() + b'","properties":{},"geometry":' + g.encode() + b"}"
        for i, g in zip(ids, shapely.to_geojson(geoms), strict=True)
    )
    return b'{"type":"FeatureCollection","features":[' + feats + b"]}"


def _body(route: np.ndarray, obstacles: bytes) -> bytes:
    return (
        b'{"route":'
        + orjson.dumps({"type": "LineString", "coordinates": route.tolist()})
        + b',"obstacles":'
        + obstacles
        + b"}"
    )


def _neighbourhood(n: int) -> np.ndarray:
    """Indices of the 1e3 houses (50 blocks) around the latency routes."""
    bx, _ = make_city.layout(n)
    block = np.arange(n) // (2 * make_city.PER_ROW)
    col, row = block % bx, block // bx
    return np.nonzero((col < 10) & (row >= 2) & (row < 7))[0]


def _import(kind: str, where: str, src: Path, name: str) -> dict:
    t0 = time.perf_counter()
    prepared = file_importer(str(src), None, 10**7)
    t1 = time.perf_counter()
    store = GeoPackageStore(where) if kind == "geopackage" else PostGISStore(where)
    meta, _ = store.put(name, prepared)
    t2 = time.perf_counter()
    store.close()
    return {
        "store": kind,
        "layer": name,
        "features": meta.features,
        "read_repair_s": t1 - t0,
        "write_s": t2 - t1,
        "total_s": t2 - t0,
        "rows_per_s": meta.features / (t2 - t0),
    }


def _timed(client: httpx.Client, body: bytes) -> tuple[float, dict]:
    t = time.perf_counter()
    r = client.post("/v1/tighten", content=body, headers={"Content-Type": "application/json"})
    dt = time.perf_counter() - t
    if r.status_code != 200:
        raise RuntimeError(r.text[:300])
    return dt, r.json()["properties"]


def _latency(base: str, bodies: dict[str, list[bytes]], passes: int = 5) -> dict[str, float]:
    """Medians; each route's variants are sent one after another, so the
    machine's noise falls on all of them alike."""
    out: dict[str, list[float]] = {k: [] for k in bodies}
    n = len(next(iter(bodies.values())))
    with httpx.Client(base_url=base, timeout=60) as c:
        for bs in bodies.values():  # warm-up: the cache, the CRS, the code
            for b in bs:
                _timed(c, b)
        for _ in range(passes):
            for i in range(n):
                for k, bs in bodies.items():
                    out[k].append(_timed(c, bs[i])[0])
    return {k: statistics.median(v) for k, v in out.items()}


def _load(base: str, bodies: list[bytes]) -> dict:
    lat: list[float] = []
    tiles = cached = 0
    lock = threading.Lock()
    queue = list(enumerate(bodies))

    def client() -> None:
        nonlocal tiles, cached
        with httpx.Client(base_url=base, timeout=60, limits=httpx.Limits(max_keepalive_connections=0)) as c:
            while True:
                with lock:
                    if not queue:
                        return
                    _, b = queue.pop(0)
                dt, props = _timed(c, b)
                info = props["diagnostics"]["layers"][0]
                with lock:
                    lat.append(dt)
                    tiles += info["tiles"]
                    cached += info["tiles_cached"]

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    lat.sort()
    return {
        "requests": len(lat),
        "p50_ms": 1e3 * lat[len(lat) // 2],
        "p99_ms": 1e3 * lat[min(len(lat) - 1, int(0.99 * len(lat)))],
        "routes_per_s": len(lat) / wall,
        "cache_hit_rate": cached / tiles if tiles else 0.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--houses", type=int, default=1_000_000)
    ap.add_argument("--routes", type=int, default=40)
    args = ap.parse_args()
    n = args.houses
    tmp = Path(tempfile.mkdtemp(prefix="ston-bench-layers-"))
    rng = np.random.default_rng(7)
    print(f"making a city of {n} houses ...", flush=True)
    geoms = make_city.houses(n)
    ids = [f"h{k}" for k in range(n)]
    near = _neighbourhood(n)
    big, small = tmp / "city.gpkg", tmp / "district.gpkg"
    for path, sel in ((big, slice(None)), (small, near)):
        pyogrio.raw.write(
            path,
            np.array(shapely.to_wkb(geoms[sel]), dtype=object),
            [np.array(ids, dtype=object)[sel]],
            ["id"],
            driver="GPKG",
            crs="EPSG:4326",
            geometry_type="Polygon",
        )
    cluster = Cluster()
    data = str(tmp / "data")
    where = {"geopackage": data, "postgis": cluster.url}
    imports = []
    try:
        for kind in ("geopackage", "postgis"):
            for src, name in ((small, "district"), (big, "city")):
                row = _import(kind, where[kind], src, name)
                imports.append(row)
                print(
                    f"import {kind} {name}: {row['total_s']:.1f} s, {row['rows_per_s']:,.0f} rows/s",
                    flush=True,
                )

        # Latency: routes in the district, layer (1e3 and 1e6) against inline.
        routes = [make_city.route(rng, 1 + int(rng.integers(0, 2)), 5) for _ in range(args.routes)]
        inline = []
        for r in routes:
            hull = shapely.MultiPoint(r).convex_hull
            keep = np.nonzero(shapely.intersects(geoms[near], hull))[0]
            inline.append(_body(r, _collection(geoms[near][keep], [ids[near[k]] for k in keep])))
        bodies = {
            "inline": inline,
            "layer_1e3": [_body(r, b'{"layer":"district"}') for r in routes],
            "layer_1e6": [_body(r, b'{"layer":"city"}') for r in routes],
        }
        latency = []
        load = []
        spread = [
            _body(
                make_city.route(rng, 1 + int(rng.integers(0, 100)), 2 + int(rng.integers(0, 400))),
                b'{"layer":"city"}',
            )
            for _ in range(200)
        ]
        for kind in ("geopackage", "postgis"):
            env = {"STON_DATA_DIR": data, "STON_ADMIN_TOKEN": TOKEN}
            if kind == "postgis":
                env["STON_DATABASE_URL"] = cluster.url
            srv = _server.start(env)
            try:
                med = _latency(srv.base, bodies)
            finally:
                srv.stop()
            latency.append(
                {
                    "store": kind,
                    "inline_ms": 1e3 * med["inline"],
                    "layer_1e3_ms": 1e3 * med["layer_1e3"],
                    "layer_1e6_ms": 1e3 * med["layer_1e6"],
                    "layer/inline": med["layer_1e6"] / med["inline"],
                    "1e6/1e3": med["layer_1e6"] / med["layer_1e3"],
                }
            )
            for workers in (1, 2):
                srv = _server.start({**env, "STON_WORKERS": str(workers)})
                try:
                    row = _load(srv.base, spread * 2)
                finally:
                    srv.stop()
                load.append({"store": kind, "workers": workers, **row})
    finally:
        cluster.destroy()
    print()
    print(table(imports, ["store", "layer", "features", "read_repair_s", "write_s", "total_s", "rows_per_s"]))
    print()
    print(table(latency, ["store", "inline_ms", "layer_1e3_ms", "layer_1e6_ms", "layer/inline", "1e6/1e3"]))
    print()
    print(table(load, ["store", "workers", "requests", "p50_ms", "p99_ms", "routes_per_s", "cache_hit_rate"]))
    write("layers", imports + latency + load, houses=n, routes=args.routes)


if __name__ == "__main__":
    main()
