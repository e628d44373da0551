"""End-to-end cost of a lon/lat request with 10k point obstacles, against its floor.

The floor is what any implementation must pay: an orjson parse, the pyproj
transform, the core solve and an orjson dump.  The service adds GeoJSON
checks, obstacle bookkeeping, shapely checks and HTTP handling on top.
Run ``python bench/bench_service.py``; writes ``bench/results/service.json``.
"""

from __future__ import annotations

import argparse

import numpy as np
import orjson
from _common import table, timed, write
from fastapi.testclient import TestClient
from pyproj import Transformer

import ston_core
from service.main import app


def body(n: int) -> bytes:
    rng = np.random.default_rng(0)
    lon, lat = 13.40, 52.52
    x = np.linspace(-0.02, 0.02, 200)
    route = np.c_[lon + x, lat + 0.01 * np.sin(x * 600)]
    obs = np.c_[lon + (rng.random(n) - 0.5) * 0.04, lat + (rng.random(n) - 0.5) * 0.02]
    feats = [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": p}}
        for p in obs.tolist()
    ]
    return orjson.dumps(
        {
            "route": {"type": "LineString", "coordinates": route.tolist()},
            "obstacles": {"type": "FeatureCollection", "features": feats},
        }
    )


def floor(raw: bytes) -> float:
    _, t = timed(_floor, raw)
    return t


def _floor(raw: bytes) -> bytes:
    doc = orjson.loads(raw)
    route = np.array(doc["route"]["coordinates"])
    obs = np.array([f["geometry"]["coordinates"] for f in doc["obstacles"]["features"]])
    tr = Transformer.from_crs("EPSG:4326", "+proj=aeqd +lat_0=52.52 +lon_0=13.4 +units=m", always_xy=True)
    rx, ry = tr.transform(route[:, 0], route[:, 1])
    ox, oy = tr.transform(obs[:, 0], obs[:, 1])
    res = ston_core.tighten(np.c_[rx, ry], np.c_[ox, oy])
    bx, by = tr.transform(res.path[:, 0], res.path[:, 1], direction="INVERSE")
    return orjson.dumps(
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": np.c_[bx, by].tolist()}}
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = []
    with TestClient(app) as client:
        for n in (100, 10_000):
            raw = body(n)
            headers = {"content-type": "application/json"}
            client.post("/v1/tighten", content=raw, headers=headers)
            svc = min(
                timed(client.post, "/v1/tighten", content=raw, headers=headers)[1] for _ in range(args.repeat)
            )
            flo = min(floor(raw) for _ in range(args.repeat))
            parse = min(timed(orjson.loads, raw)[1] for _ in range(args.repeat))
            rows.append(
                {
                    "obstacles": n,
                    "body_MB": len(raw) / 1e6,
                    "service_s": svc,
                    "floor_s": flo,
                    "overhead": svc / flo - 1,
                    "orjson_parse_s": parse,
                }
            )
    print(table(rows, list(rows[0])))
    print(f"wrote {write('service', rows, repeat=args.repeat)}")


if __name__ == "__main__":
    main()
