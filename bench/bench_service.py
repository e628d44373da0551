"""End-to-end cost of a lon/lat request with 10k point obstacles, against its floor.

The floor is what any implementation must pay: an orjson parse, the pyproj
transform (built the fastest way, from a PROJ pipeline), the core solve and
an orjson dump.  The service adds GeoJSON checks, obstacle bookkeeping,
shapely checks and HTTP handling (through the in-process ASGI client) on top.

It also times two ways of validating the obstacle layer: the service's own
walk (``service.geo.geojson.layer``) and geojson-pydantic's ``FeatureCollection``
model, each against the orjson parse of the same body.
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
from service.geo import geojson
from service.web.app import app


def body(n: int, seed: int = 0, route_vertices: int = 200) -> bytes:
    """A lon/lat tighten request near Berlin with ``n`` Point features."""
    rng = np.random.default_rng(seed)
    lon, lat = 13.40, 52.52
    x = np.linspace(-0.02, 0.02, route_vertices)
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
    tr = Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step +proj=aeqd +lat_0=52.52 +lon_0=13.4"
    )
    rx, ry = tr.transform(route[:, 0], route[:, 1])
    ox, oy = tr.transform(obs[:, 0], obs[:, 1])
    res = ston_core.tighten(np.c_[rx, ry], np.c_[ox, oy])
    bx, by = tr.transform(res.path[:, 0], res.path[:, 1], direction="INVERSE")
    return orjson.dumps(
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": np.c_[bx, by].tolist()}}
    )


def _geojson_pydantic(doc: dict) -> object:
    from geojson_pydantic import FeatureCollection

    return FeatureCollection.model_validate(doc["obstacles"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = []
    best = lambda f, *a, **k: min(timed(f, *a, **k)[1] for _ in range(args.repeat))  # noqa: E731
    with TestClient(app) as client:
        for n in (100, 10_000):
            raw = body(n)
            headers = {"content-type": "application/json"}
            r = client.post("/v1/tighten", content=raw, headers=headers)
            assert r.status_code == 200, r.text
            svc = best(client.post, "/v1/tighten", content=raw, headers=headers)
            stages = r.json()["properties"]["diagnostics"]["elapsed_ms"]
            flo = best(floor, raw)
            parse = best(orjson.loads, raw)
            doc = orjson.loads(raw)
            walk = best(geojson.layer, doc["obstacles"], "/obstacles")
            gp = best(_geojson_pydantic, doc)
            rows.append(
                {
                    "obstacles": n,
                    "body_MB": len(raw) / 1e6,
                    "service_s": svc,
                    "floor_s": flo,
                    "overhead": svc / flo - 1,
                    "stages_ms": " ".join(f"{k}={v:.1f}" for k, v in stages.items()),
                    "orjson_parse_s": parse,
                    "geo_walk_s": walk,
                    "walk/parse": walk / parse,
                    "geojson_pydantic_s": gp,
                    "pydantic/parse": gp / parse,
                }
            )
    print(table(rows, list(rows[0])))
    print(f"wrote {write('service', rows, repeat=args.repeat)}")


if __name__ == "__main__":
    main()
