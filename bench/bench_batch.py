"""Batch throughput against single requests, and Dask with 1 and 2 workers.

A district of 1e4 row houses (``make_city.py``) and 50-vertex street routes
of about 1 km.

1. HTTP, one uvicorn worker: the routes sent one request each over
   keep-alive, against ``POST /v1/tighten/batch`` with the same routes, with
   the district inline and as a stored layer.  Singles with 1e4 inline
   houses (1.4 MB a request) are slow, so they run over the first
   ``--singles`` routes; routes per second are compared.
2. ``fleet``: the same routes in this process, and on a Dask LocalCluster of
   1 and 2 worker processes; routes per second, and Dask's cost per route
   over in-process.

Run ``python bench/bench_batch.py``; writes ``bench/results/batch.json``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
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

from service.pipeline import fleet  # noqa: E402
from tests.service import _server  # noqa: E402

TOKEN = "bench"


def _fc(geoms: np.ndarray) -> dict:
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "id": f"h{k}", "properties": {}, "geometry": orjson.loads(g)}
            for k, g in enumerate(shapely.to_geojson(geoms))
        ],
    }


def _route_features(routes: list[np.ndarray]) -> list[dict]:
    return [
        {
            "type": "Feature",
            "id": f"r{k}",
            "properties": {},
            "geometry": {"type": "LineString", "coordinates": r.tolist()},
        }
        for k, r in enumerate(routes)
    ]


def _singles(base: str, routes: list[dict], obstacles: dict) -> float:
    with httpx.Client(base_url=base, timeout=120) as c:
        t = time.perf_counter()
        for f in routes:
            body = orjson.dumps({"route": f, "obstacles": obstacles})
            r = c.post("/v1/tighten", content=body, headers={"Content-Type": "application/json"})
            assert r.status_code == 200, r.text[:300]
        return len(routes) / (time.perf_counter() - t)


def _batch(base: str, routes: list[dict], obstacles: dict) -> float:
    body = orjson.dumps({"routes": {"type": "FeatureCollection", "features": routes}, "obstacles": obstacles})
    t = time.perf_counter()
    r = httpx.post(
        base + "/v1/tighten/batch", content=body, headers={"Content-Type": "application/json"}, timeout=3600
    )
    dt = time.perf_counter() - t
    s = r.json()["summary"]
    assert s["solved"] == len(routes), s
    return len(routes) / dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--routes", type=int, default=1000)
    ap.add_argument("--singles", type=int, default=100)
    ap.add_argument("--houses", type=int, default=10_000)
    args = ap.parse_args()
    rng = np.random.default_rng(11)
    bx, by = make_city.layout(args.houses)
    geoms = make_city.houses(args.houses)
    routes = [
        make_city.route(
            rng, 1 + int(rng.integers(0, max(1, bx - 10))), 2 + int(rng.integers(0, max(1, by - 4)))
        )
        for _ in range(args.routes)
    ]
    feats = _route_features(routes)
    district = _fc(geoms)
    tmp = Path(tempfile.mkdtemp(prefix="ston-bench-batch-"))
    data = str(tmp / "data")
    rows = []
    srv = _server.start(
        {"STON_DATA_DIR": data, "STON_ADMIN_TOKEN": TOKEN, "STON_MAX_BODY_BYTES": str(200 * 2**20)}
    )
    try:
        r = httpx.put(
            srv.base + "/v1/layers/district",
            json=district,
            headers={"Authorization": f"Bearer {TOKEN}"},
            timeout=600,
        )
        assert r.status_code in (200, 201), r.text
        for name, obstacles in (("inline", district), ("layer", {"layer": "district"})):
            single = _singles(srv.base, feats[: args.singles], obstacles)
            batch = _batch(srv.base, feats, obstacles)
            rows.append(
                {
                    "obstacles": name,
                    "single_routes_per_s": single,
                    "batch_routes_per_s": batch,
                    "batch/single": batch / single,
                }
            )
            print(rows[-1], flush=True)
    finally:
        srv.stop()

    src = tmp / "district.gpkg"
    pyogrio.raw.write(
        src,
        np.array(shapely.to_wkb(geoms), dtype=object),
        [np.array([f"h{k}" for k in range(len(geoms))], dtype=object)],
        ["id"],
        driver="GPKG",
        crs="EPSG:4326",
        geometry_type="Polygon",
    )
    spec = fleet.Spec("tighten", {}, str(src))
    items = list(enumerate(feats))
    fleet.solve(spec, items[:2])  # build the obstacles once, as a worker keeps them
    t = time.perf_counter()
    here = dict(fleet.run_local(spec, items))
    local_rate = len(items) / (time.perf_counter() - t)
    dask_rows = [{"run": "in process", "workers": 1, "routes_per_s": local_rate}]
    from distributed import Client, LocalCluster

    for n in (1, 2):
        with (
            LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=":0"
            ) as c,
            Client(c) as client,
        ):
            client.run(fleet.solve, spec, items[:2])  # each worker builds the obstacles once
            t = time.perf_counter()
            there = dict(fleet.run_dask(spec, items, client))
            rate = len(items) / (time.perf_counter() - t)
        assert all(there[k]["geometry"] == here[k]["geometry"] for k in here)
        dask_rows.append({"run": "dask", "workers": n, "routes_per_s": rate})
    one = dask_rows[1]["routes_per_s"]
    for row in dask_rows:
        row["vs dask 1"] = row["routes_per_s"] / one
    overhead_ms = 1e3 * (1 / one - 1 / local_rate)
    print()
    print(table(rows, ["obstacles", "single_routes_per_s", "batch_routes_per_s", "batch/single"]))
    print()
    print(table(dask_rows, ["run", "workers", "routes_per_s", "vs dask 1"]))
    print(f"\nDask's cost per route over in-process, 1 worker: {overhead_ms:.2f} ms")
    write(
        "batch",
        rows + dask_rows,
        routes=args.routes,
        singles=args.singles,
        houses=args.houses,
        dask_overhead_ms=overhead_ms,
    )


if __name__ == "__main__":
    main()
