"""Plans among inline obstacles sent again as they were: on their mesh against by corridors.

``python bench/bench_recent_mesh.py [--cases bubenec,1e3] [--queries 12] [--repeat 3]``
writes bench/results/recent_mesh.json and prints a table.

A map client sends the same buildings with every drag.  Each case's
obstacles go inline, as a lon/lat FeatureCollection, in ``POST /v1/route``'s
stages in process (``plan.route``, without HTTP), side by side in one run:

- *corridors*: a worker that keeps no inline meshes (``STON_RECENT_MESH_BYTES=0``);
- *mesh*: a worker that built their mesh when they came the second time.

Cases: ``bubenec``, the 144 footprints of Prague's Bubeneč (momepy), and the
synthetic cities of ``make_city.py`` (``1e3``: 1 000 houses).  Queries are
pairs of free points drawn with a fixed seed, short and long as in
``bench_mesh.py``.  Each query's time is the best of ``--repeat`` runs; the
table gives the p50 and p95 over the queries, the mesh's build time, and
the largest relative difference of the lengths (the corridors are the
reference).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import shapely
import shapely.geometry

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]

import bench_mesh  # noqa: E402
from _common import RESULTS, table  # noqa: E402


def _case(name: str) -> np.ndarray:
    if name == "bubenec":
        from tests import datasets

        return datasets.bubenec_lonlat()
    import make_city

    return np.asarray(make_city.houses(int(float(name))), dtype=object)


def measure(name: str, queries: int, repeat: int) -> dict[str, Any]:
    import ston_core
    import ston_plan
    from service.layers import Layers
    from service.layers.gpkg import GeoPackageStore
    from service.pipeline import plan
    from service.pipeline.call import Call
    from service.pipeline.clock import Clock
    from service.settings import Settings

    ston_plan.warm()
    ston_core.warm()
    polys = _case(name)
    fc = orjson.loads(
        orjson.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(p)}
                    for p in polys
                ],
            }
        )
    )
    pairs = bench_mesh._pairs(polys, queries, 5)
    settings = Settings(max_obstacle_vertices=5_000_000, max_deadline_ms=600_000, default_deadline_ms=600_000)
    store = GeoPackageStore(tempfile.mkdtemp(prefix="ston-recent-"))
    workers = {"corridors": Layers(store, 64 << 20, recent_bytes=0), "mesh": Layers(store, 64 << 20)}

    def q(a: list[float], b: list[float], layers: Layers) -> dict[str, Any]:
        body = {"from": a, "to": b, "obstacles": fc}
        return plan.route(body, Call(settings, Clock(), layers=layers))

    first = pairs["short"][0]
    t = time.perf_counter()
    for _ in range(2):
        q(*first, workers["mesh"])
    workers["mesh"].recent.settle(3600)
    built = workers["mesh"].recent.stats()
    build_s = time.perf_counter() - t
    out: dict[str, Any] = {
        "obstacles": len(polys),
        "vertices": int(shapely.get_num_coordinates(polys).sum()),
        "mesh_ready_s": round(build_s, 3),
        "mesh_bytes": built["bytes"],
        "kinds": {},
    }
    for kind, ps in pairs.items():
        rows: dict[str, list[tuple[float, float | None, str]]] = {"corridors": [], "mesh": []}
        for a, b in ps:
            for how, layers in workers.items():
                best, length, by = float("inf"), None, ""
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    try:
                        r = q(a, b, layers)
                        length, by = (
                            r["features"][0]["properties"]["length_m"],
                            r["diagnostics"]["planner"]["by"],
                        )
                    except Exception as e:  # a pair walled off: both say so
                        length, by = None, type(e).__name__
                    best = min(best, (time.perf_counter() - t0) * 1e3)
                rows[how].append((best, length, by))
        diffs = [
            abs(m[1] - c[1]) / c[1]
            for c, m in zip(rows["corridors"], rows["mesh"], strict=True)
            if c[1] is not None and m[1] is not None
        ]
        out["kinds"][kind] = {
            how: {
                "p50_ms": round(float(np.percentile([r[0] for r in rs], 50)), 3),
                "p95_ms": round(float(np.percentile([r[0] for r in rs], 95)), 3),
                "by": sorted({r[2] for r in rs}),
            }
            for how, rs in rows.items()
        }
        out["kinds"][kind]["max_rel_diff"] = max(diffs) if diffs else None
        out["kinds"][kind]["answered"] = len(diffs)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default="bubenec,1e3")
    ap.add_argument("--queries", type=int, default=12)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="recent_mesh")
    args = ap.parse_args()
    results: dict[str, Any] = {"args": vars(args), "cases": {}}
    rows = []
    for name in args.cases.split(","):
        res = measure(name, args.queries, args.repeat)
        results["cases"][name] = res
        for kind, k in res["kinds"].items():
            c, m = k["corridors"], k["mesh"]
            rows.append(
                {
                    "case": name,
                    "vertices": res["vertices"],
                    "kind": kind,
                    "corridors p50": c["p50_ms"],
                    "corridors p95": c["p95_ms"],
                    "mesh p50": m["p50_ms"],
                    "mesh p95": m["p95_ms"],
                    "x p50": round(c["p50_ms"] / m["p50_ms"], 2),
                    "mesh by": ",".join(m["by"]),
                    "ready s": res["mesh_ready_s"],
                    "max rel diff": "-" if k["max_rel_diff"] is None else f"{k['max_rel_diff']:.1e}",
                }
            )
    print(table(rows, list(rows[0])))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.out}.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
