"""Ocean routes among Natural Earth's land: the service before and after, against a visibility graph.

Each route is drawn by hand at sea, with a few vertices, and sent with all
177 of Natural Earth's 1:110m countries (geopandas' copy, the suite's
dataset) as the obstacles, as a map client would send a coastline layer.
For each, measured side by side in one run against a real uvicorn on
loopback of this tree and (``--before REV``) of REV:

- the status, the working plane, ``length_m`` and the best time of
  ``--repeat`` requests;
- how deep the answer's drawing, straight in lon/lat between its
  positions as RFC 7946 reads it, goes into land (metres, 0 when it stays
  at sea);
- for routes that stay within one hemisphere of longitudes, the shortest
  path of an independent visibility graph among the land's vertices in the
  answer's gnomonic plane (``tests/service/test_drawing.py``), its geodesic
  length against ``length_m``.

Writes ``bench/results/ocean.json``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import orjson
import shapely
from pyproj import Geod

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from tests.service import test_drawing as td  # noqa: E402

GEOD = Geod(ellps="WGS84")

ROUTES: dict[str, list[list[float]]] = {
    "Lisbon-New York": td.ATLANTIC,
    "Tokyo-Seattle": td.PACIFIC,
    "Brest-Mumbai (Cape)": td.CAPE,
    "Reykjavik-Nuuk": [
        [-23.5, 63.4],
        [-25.0, 62.5],
        [-35.0, 60.5],
        [-44.0, 58.8],
        [-50.0, 60.5],
        [-53.0, 63.5],
        [-52.2, 64.1],
    ],
    "Honolulu-Tokyo": [[-158.3, 20.9], [-175.0, 28.0], [165.0, 33.0], [145.0, 34.0], [141.0, 34.5]],
    "Singapore-Hong Kong": [[104.2, 1.2], [106.0, 4.0], [110.0, 10.0], [113.0, 18.0], [114.2, 22.1]],
    # 17 500 km, reaching 85 degrees from its centre: beyond one gnomonic plane, in pieces.
    "Panama-Celebes Sea": td.PANAMA_CELEBES,
}
REFERENCE = {"Lisbon-New York", "Reykjavik-Nuuk", "Singapore-Hong Kong"}


def _depth_on_land(doc: dict[str, Any], land: list[Any]) -> float:
    """Metres the drawing, straight in lon/lat, reaches into land at most (sampled every ~1 km)."""
    parts = td._parts(doc["geometry"])
    worst = 0.0
    for p in parts:
        line = shapely.LineString(p)
        n = max(2, int(line.length * 111))
        pts = shapely.points(shapely.get_coordinates(shapely.segmentize(line, line.length / n)))
        for g in land:
            inside = pts[shapely.contains(g, pts)]
            if len(inside):
                d = shapely.distance(g.boundary, inside) * 111_000
                worst = max(worst, float(d.max()))
    return worst


def _measure(tree: Path | None, bodies: dict[str, bytes], repeat: int) -> dict[str, Any]:
    import httpx
    from _common import best_answers, serve

    s = serve({"STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-bench-ocean-"), "STON_WORKERS": "1"}, tree)
    try:
        with httpx.Client(base_url=s.base, timeout=300) as c:
            out = best_answers(c, bodies, repeat)
    finally:
        s.stop()
    return out


def main() -> None:
    from _common import table, worktree, write

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--before", help="a git revision to measure side by side")
    args = ap.parse_args()
    feats = td.land()
    land = [shapely.geometry.shape(f["geometry"]) for f in feats]
    obstacles = {"type": "FeatureCollection", "features": feats}
    bodies = {
        n: orjson.dumps({"route": {"type": "LineString", "coordinates": r}, "obstacles": obstacles})
        for n, r in ROUTES.items()
    }
    runs: dict[str, dict[str, Any]] = {}
    with worktree(args.before) as tree:
        if tree is not None:
            runs["before"] = _measure(tree, bodies, args.repeat)
        runs["after"] = _measure(None, bodies, args.repeat)
    rows = []
    for n in ROUTES:
        row: dict[str, Any] = {"route": n}
        for which, run in runs.items():
            got = run[n]
            doc = got["answer"]
            if "status" in doc:
                row[f"{which}_status"] = doc["status"]
                row[f"{which}_problem"] = doc["problem"].get("title")
                continue
            d = doc["properties"]["diagnostics"]
            row[f"{which}_status"] = 200
            row[f"{which}_ms"] = got["seconds"] * 1e3
            row[f"{which}_plane"] = d["working_crs"].split()[0]
            row[f"{which}_length_km"] = doc["properties"]["length_m"] / 1e3
            row[f"{which}_land_depth_m"] = _depth_on_land(doc, land)
            if which == "after" and n in REFERENCE:
                t = time.perf_counter()
                ref = td._visibility_length(d["working_crs"], ROUTES[n])
                row["visibility_graph_s"] = time.perf_counter() - t
                row["after_minus_reference_m"] = doc["properties"]["length_m"] - ref
        if "before_length_km" in row and "after_length_km" in row:
            row["after_minus_before_m"] = (row["after_length_km"] - row["before_length_km"]) * 1e3
        rows.append(row)
    cols = sorted({k for r in rows for k in r}, key=lambda k: (k != "route", k))
    print(table(rows, cols))
    print(write("ocean", rows, before=args.before, repeat=args.repeat))


if __name__ == "__main__":
    main()
