"""Sea routes from another tool, tightened among Natural Earth's land: searoute's routes as sent.

``make searoute && python bench/bench_searoute.py [--repeat 3]``

The searoute package (1.6.0, from PyPI) draws ship routes along its own
maritime network, whose coasts are not Natural Earth's.  For nine voyages of
1 500 to 17 000 km (Rotterdam-Gdansk, Marseille-Istanbul, Singapore-Hong Kong,
Lisbon-New York, Tokyo-San Francisco, Tokyo-Seattle, Reykjavik-Nuuk, New
York-Rotterdam, Honolulu-Tokyo), its route is sent to ``/v1/tighten`` of a real
uvicorn on loopback with all 177 of Natural Earth's 1:110m countries (the
suite's dataset) inline and ``on_crossing: "detour"``, as a route planner
would send another tool's route.  Where searoute's route starts or ends on
Natural Earth's land (a port up a river, a coast drawn coarser), its end
vertices on land are dropped first, and the row says how many.

Per voyage: the status, the plane, ``length_m`` against the route sent,
how many runs were detoured, how deep the drawing (straight in lon/lat
between positions) goes into land, the best time of ``--repeat``, and for
voyages within one hemisphere of longitudes, the shortest path of an
independent visibility graph among the land's vertices in the answer's
gnomonic plane (``tests/service/test_drawing.py``): the answer is the
shortest path of its class, so it is the reference where the class is the
reference's, and longer where the detour chose another side of an island.

Writes ``bench/results/searoute.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import shapely
from pyproj import Geod

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

import bench_ocean  # noqa: E402

from tests.service import test_drawing as td  # noqa: E402

GEOD = Geod(ellps="WGS84")

# (origin, destination), lon/lat, off each port.
VOYAGES: dict[str, tuple[list[float], list[float]]] = {
    "Rotterdam-Gdansk": ([4.0, 52.0], [18.8, 54.6]),
    "Marseille-Istanbul": ([5.3, 43.2], [29.0, 41.0]),
    "Singapore-Hong Kong": ([103.85, 1.25], [114.2, 22.3]),
    "Lisbon-New York": ([-9.3, 38.6], [-74.0, 40.6]),
    "Tokyo-San Francisco": ([139.8, 35.5], [-122.5, 37.7]),
    "Tokyo-Seattle": ([139.8, 35.5], [-122.4, 47.6]),
    "Reykjavik-Nuuk": ([-22.0, 64.15], [-51.7, 64.2]),
    "New York-Rotterdam": ([-74.0, 40.6], [4.0, 52.0]),
    "Honolulu-Tokyo": ([-157.9, 21.3], [139.8, 35.5]),
}


def searoute_route(origin: list[float], destination: list[float], land: Any) -> tuple[list[list[float]], int]:
    """searoute's route, longitudes in [-180, 180), its end vertices on ``land`` dropped: the
    route and how many were dropped."""
    import searoute

    xy = np.asarray(searoute.searoute(origin, destination)["geometry"]["coordinates"], dtype=float)
    xy[:, 0] = (xy[:, 0] + 180.0) % 360.0 - 180.0
    keep = np.r_[True, np.any(np.diff(xy, axis=0) != 0, axis=1)]
    xy = xy[keep]
    wet = ~shapely.contains_xy(land, xy[:, 0], xy[:, 1])
    first, last = int(np.argmax(wet)), len(xy) - int(np.argmax(wet[::-1]))
    return xy[first:last].tolist(), first + (len(xy) - last)


def _within_hemisphere(route: list[list[float]]) -> bool:
    lon = np.asarray(route)[:, 0]
    return bool(lon.max() - lon.min() < 180.0)


def main() -> None:
    from _common import table, write

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-reference", action="store_true", help="skip the visibility graphs (minutes)")
    args = ap.parse_args()
    feats = td.land()
    shapes = [shapely.geometry.shape(f["geometry"]) for f in feats]
    land = shapely.union_all(shapes)
    shapely.prepare(land)
    obstacles = {"type": "FeatureCollection", "features": feats}
    routes, dropped = {}, {}
    for name, (a, b) in VOYAGES.items():
        routes[name], dropped[name] = searoute_route(a, b, land)
    bodies = {
        n: orjson.dumps(
            {
                "route": {"type": "LineString", "coordinates": r},
                "obstacles": obstacles,
                "options": {"on_crossing": "detour"},
            }
        )
        for n, r in routes.items()
    }
    run = bench_ocean._measure(None, bodies, args.repeat)
    rows = []
    for name, route in routes.items():
        ll = np.asarray(route)
        row: dict[str, Any] = {
            "voyage": name,
            "vertices": len(route),
            "ends_dropped": dropped[name],
            "sent_km": float(GEOD.line_length(ll[:, 0], ll[:, 1])) / 1e3,
        }
        doc = run[name]["answer"]
        if "status" in doc:
            row |= {"status": doc["status"], "problem": doc["problem"].get("title")}
            rows.append(row)
            continue
        p = doc["properties"]
        d = p["diagnostics"]
        row |= {
            "status": 200,
            "plane": d["working_crs"].split()[0],
            "length_km": p["length_m"] / 1e3,
            "shorter_than_sent": p["length_m"] < p["input_length_m"],
            "detours": len(d.get("detours") or []),
            "land_depth_m": bench_ocean._depth_on_land(doc, shapes),
            "ms": run[name]["seconds"] * 1e3,
        }
        if not args.no_reference and _within_hemisphere(route) and d["working_crs"].startswith("+proj=gnom"):
            t = time.perf_counter()
            try:
                ref = td._visibility_length(d["working_crs"], route)
            except IndexError:  # no way at sea within the route's hull and 100 km
                row["minus_reference_m"] = "no reference path in the route's hull"
            else:
                row["minus_reference_m"] = p["length_m"] - ref
            row["reference_s"] = time.perf_counter() - t
        rows.append(row)
    cols = sorted({k for r in rows for k in r}, key=lambda k: (k != "voyage", k))
    print(table(rows, cols))
    solved = [r for r in rows if r["status"] == 200]
    shorter = sum(bool(r["shorter_than_sent"]) for r in solved)
    print(f"{len(solved)} of {len(rows)} answered; {shorter} of them shorter than searoute's route as sent")
    print(write("searoute", rows, repeat=args.repeat))


if __name__ == "__main__":
    main()
