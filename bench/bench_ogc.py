"""The OGC APIs under load: Features paging over 1e6 footprints, Processes against /v1, and an
asynchronous batch job on a Dask LocalCluster with a worker killed mid-job.

``python bench/bench_ogc.py [--houses 1000000] [--routes 10000]`` writes
bench/results/ogc.json and prints three tables:

1. Items pages of the 1e6-house city (make_city.py) in a GeoPackage store:
   the first pages, pages deep in the layer (as a next link reaches them),
   and a district's bbox walked page by page; time per page and the
   server's peak RSS.
2. ``POST /ogc/processes/tighten/execution`` against ``POST /v1/tighten``,
   interleaved, on the buildings example and a district route: the overhead.
3. ``tighten-batch`` asynchronously, ``--routes`` district routes against the
   district layer, on a 2-worker LocalCluster (``STON_DASK_SCHEDULER``):
   routes per second, once as it is and once with a worker killed mid-job.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
import pyogrio.raw
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import make_city
from _common import RESULTS, ROOT, serve, table

from service.layers.gpkg import GeoPackageStore
from service.pipeline.imports import file_importer


def _district(n: int) -> np.ndarray:
    bx, _ = make_city.layout(n)
    block = np.arange(n) // (2 * make_city.PER_ROW)
    col, row = block % bx, block // bx
    return np.nonzero((col < 10) & (row >= 2) & (row < 7))[0]


def _store(tmp: Path, n: int) -> str:
    geoms = make_city.houses(n)
    ids = np.array([f"h{k}" for k in range(n)], dtype=object)
    near = _district(n)
    data = str(tmp / "data")
    store = GeoPackageStore(data)
    for name, sel in (("city", slice(None)), ("district", near)):
        src = tmp / f"{name}.gpkg"
        pyogrio.raw.write(
            src,
            np.array(shapely.to_wkb(geoms[sel]), dtype=object),
            [ids[sel]],
            ["id"],
            driver="GPKG",
            crs="EPSG:4326",
            geometry_type="Polygon",
        )
        t = time.perf_counter()
        store.put(name, file_importer(str(src), None, 10**7))
        print(f"stored {name}: {time.perf_counter() - t:.1f} s", flush=True)
    store.close()
    return data


def _rss_peak(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def _pages(base: str, n: int, pid: int) -> list[dict]:
    url = f"{base}/ogc/collections/city/items"
    rows = []
    with httpx.Client(timeout=120) as c:

        def walk(label: str, first: str, params: dict, pages: int) -> None:
            times, sizes, got = [], [], 0
            nxt: str | None = first
            q: dict | None = params
            for _ in range(pages):
                if nxt is None:
                    break
                t = time.perf_counter()
                r = c.get(nxt, params=q)
                times.append(time.perf_counter() - t)
                r.raise_for_status()
                doc = r.json()
                sizes.append(len(r.content))
                got += doc["numberReturned"]
                links = [lk["href"] for lk in doc["links"] if lk["rel"] == "next"]
                nxt, q = (links[0] if links else None), None
            rows.append(
                {
                    "walk": label,
                    "pages": len(times),
                    "features": got,
                    "ms_per_page_p50": 1e3 * statistics.median(times),
                    "ms_per_page_max": 1e3 * max(times),
                    "kib_per_page": statistics.mean(sizes) / 1024,
                    "server_peak_rss_mib": _rss_peak(pid) / 2**20,
                }
            )
            print(rows[-1], flush=True)

        walk("first pages, limit 1000", url, {"limit": 1000}, 20)
        walk("deep: after row 900 000", url, {"limit": 1000, "after": 900_000}, 20)
        walk("first pages, limit 10 000", url, {"limit": 10_000}, 5)
        lon = [13.3995, 13.4145]
        walk(
            "district bbox, limit 100", url, {"limit": 100, "bbox": f"{lon[0]},52.5005,{lon[1]},52.5015"}, 200
        )
    return rows


def _overhead(base: str, district_route: list) -> list[dict]:
    ex = ROOT / "examples" / "buildings"
    bodies = {
        "buildings": {
            "route": json.loads((ex / "route.geojson").read_text()),
            "obstacles": json.loads((ex / "obstacles.geojson").read_text()),
        },
        "district layer": {
            "route": {"type": "LineString", "coordinates": district_route},
            "obstacles": {"layer": "district"},
        },
    }
    rows = []
    with httpx.Client(base_url=base, timeout=60) as c:
        for name, body in bodies.items():
            v1, ogc = [], []
            for k in range(45):
                for path, payload, out in (
                    ("/v1/tighten", body, v1),
                    ("/ogc/processes/tighten/execution", {"inputs": body}, ogc),
                ):
                    t = time.perf_counter()
                    r = c.post(path, json=payload)
                    dt = time.perf_counter() - t
                    r.raise_for_status()
                    if k >= 5:  # the first are warm-up
                        out.append(dt)
            a, b = statistics.median(v1), statistics.median(ogc)
            rows.append(
                {
                    "case": name,
                    "v1_ms": 1e3 * a,
                    "processes_ms": 1e3 * b,
                    "overhead_ms": 1e3 * (b - a),
                    "ratio": b / a,
                }
            )
            print(rows[-1], flush=True)
    return rows


def _batch(data: str, routes: list[list], kill: bool) -> dict:
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", host="127.0.0.1"
        ) as cluster,
        Client(cluster) as client,
    ):
        client.run(lambda: None)
        srv = serve({"STON_DATA_DIR": data, "STON_DASK_SCHEDULER": cluster.scheduler_address})
        try:
            inputs = {
                "routes": {
                    "type": "FeatureCollection",
                    "features": [
                        {
                            "type": "Feature",
                            "properties": {},
                            "geometry": {"type": "LineString", "coordinates": r},
                        }
                        for r in routes
                    ],
                },
                "obstacles": {"layer": "district"},
            }
            t0 = time.perf_counter()
            r = httpx.post(
                f"{srv.base}/ogc/processes/tighten-batch/execution",
                json={"inputs": inputs},
                headers={"Prefer": "respond-async"},
                timeout=120,
            )
            r.raise_for_status()
            url = r.headers["location"]
            pids = list(client.run(os.getpid).values())
            killed_at = None
            while True:
                s = httpx.get(url, timeout=30).json()
                if kill and killed_at is None and s["progress"] >= 30:
                    os.kill(pids[0], signal.SIGKILL)
                    killed_at = s["progress"]
                if s["status"] in ("successful", "failed"):
                    break
                time.sleep(0.2)
            wall = time.perf_counter() - t0
            answer = httpx.get(url + "/results", timeout=120).json()
        finally:
            srv.stop()
    solved = answer["summary"]["solved"]
    return {
        "routes": len(routes),
        "worker_killed_at_pct": killed_at,
        "status": s["status"],
        "solved": solved,
        "wall_s": wall,
        "routes_per_s": len(routes) / wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--houses", type=int, default=1_000_000)
    ap.add_argument("--routes", type=int, default=10_000)
    ap.add_argument(
        "--no-batch", action="store_true", help="pages and overhead only; keep the batch rows of the last run"
    )
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="ston-bench-ogc-"))
    print(f"making a city of {args.houses} houses ...", flush=True)
    data = _store(tmp, args.houses)
    # The 1e6 shapes are gone with _store; what is left is frozen, so that the collector's full
    # passes over it do not land inside this client's timings (they cost 0.4 s a page before).
    gc.collect()
    gc.freeze()
    rng = np.random.default_rng(3)
    routes = [
        make_city.route(rng, 1 + int(rng.integers(0, 2)), 3 + int(rng.integers(0, 3))).tolist()
        for _ in range(args.routes)
    ]
    srv = serve({"STON_DATA_DIR": data})
    try:
        pages = _pages(srv.base, args.houses, srv.proc.pid)
        overhead = _overhead(srv.base, routes[0])
    finally:
        srv.stop()
    if args.no_batch:
        batches = json.loads((RESULTS / "ogc.json").read_text())["async_batch"]
    else:
        batches = [_batch(data, routes, kill=False), _batch(data, routes, kill=True)]
    for b in batches:
        print(b, flush=True)
    out = {"houses": args.houses, "pages": pages, "processes_vs_v1": overhead, "async_batch": batches}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "ogc.json").write_text(json.dumps(out, indent=2))
    print(
        table(
            pages,
            [
                "walk",
                "pages",
                "features",
                "ms_per_page_p50",
                "ms_per_page_max",
                "kib_per_page",
                "server_peak_rss_mib",
            ],
        )
    )
    print(table(overhead, ["case", "v1_ms", "processes_ms", "overhead_ms", "ratio"]))
    print(table(batches, ["routes", "worker_killed_at_pct", "status", "solved", "wall_s", "routes_per_s"]))


if __name__ == "__main__":
    main()
