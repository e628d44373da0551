"""Routes that cross obstacles, repaired with ``options.on_crossing: "detour"``.

Three sets, as routes from another tool on other data come:

- ``ocean``: each route of ``bench_ocean.py`` cut down to its two ends and
  every other vertex (a coarse sea route, as a routing network with other
  coasts gives), sent with Natural Earth's 177 countries (the suite's
  dataset);
- ``street``: the suite's route along Bubeneč's streets (momepy's
  footprints and streets) kept at every k-th vertex, k = 2 to 12, so that
  it cuts the corners of the blocks it turns round;
- ``chord``: straight chords between pairs of Bubeneč's street ends, the
  shortest lines there are, each crossing buildings.

Only routes the service refuses as they are (422, crossing) are kept.  For
each: the status, how many runs were detoured, ``input_length_m`` (the
route as sent) against ``length_m`` (the repaired, tightened answer), and
the time of the in-process pipeline (best of ``--repeat``).  Reports, per
set, how many of the repaired routes come out shorter than the route sent.
Writes ``bench/results/detour.json``.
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

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from _common import table, write  # noqa: E402
from bench_ocean import ROUTES  # noqa: E402

from service.pipeline import stages  # noqa: E402
from service.problems import Problem  # noqa: E402
from service.settings import Settings  # noqa: E402
from tests import datasets  # noqa: E402
from tests.service import test_drawing as td  # noqa: E402

SETTINGS = Settings(max_obstacle_vertices=2_000_000)


def _features(geoms: Any) -> dict[str, Any]:
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(b)} for b in geoms
        ],
    }
    return orjson.loads(orjson.dumps(fc))


def ocean_cases() -> list[tuple[str, dict[str, Any]]]:
    fc = {"type": "FeatureCollection", "features": td.land()}
    out = []
    for name, coords in ROUTES.items():
        coarse = [coords[0], *coords[1:-1:2], coords[-1]]
        out.append((name, {"route": {"type": "LineString", "coordinates": coarse}, "obstacles": fc}))
    return out


def street_cases() -> list[tuple[str, dict[str, Any]]]:
    buildings, _ = datasets.bubenec()
    route = datasets.bubenec_route()
    fc = _features(buildings)
    out = []
    for k in range(2, 13):
        coarse = route[::k] if (len(route) - 1) % k == 0 else np.vstack([route[::k], route[-1:]])
        body = {
            "route": {"type": "LineString", "coordinates": coarse.tolist()},
            "obstacles": fc,
            "crs": "EPSG:3857",
        }
        out.append((f"every {k}th vertex", body))
    return out


def chord_cases(n: int, seed: int = 0) -> list[tuple[str, dict[str, Any]]]:
    buildings, streets = datasets.bubenec()
    ends = np.vstack([shapely.get_coordinates(s)[[0, -1]] for s in streets])
    rng = np.random.default_rng(seed)
    fc = _features(buildings)
    out: list[tuple[str, dict[str, Any]]] = []
    while len(out) < n:
        i, j = rng.choice(len(ends), 2, replace=False)
        if not shapely.intersects(buildings, shapely.LineString([ends[i], ends[j]])).any():
            continue
        body = {"route": {"type": "LineString", "coordinates": [ends[i].tolist(), ends[j].tolist()]}}
        out.append((f"chord {len(out)}", {**body, "obstacles": fc, "crs": "EPSG:3857"}))
    return out


def crosses(body: dict[str, Any]) -> bool:
    """Whether the service refuses the route as it is, for crossing an obstacle."""
    try:
        stages.tighten({**body, "options": {"max_sweeps": 0}}, stages.Call(SETTINGS))
    except Problem as p:
        return p.title == "Route crosses an obstacle"
    return False


def run(name: str, body: dict[str, Any], repeat: int) -> dict[str, Any]:
    doc = {**body, "options": {"on_crossing": "detour"}}
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        try:
            out = stages.tighten(doc, stages.Call(SETTINGS))
        except Problem as p:
            return {"case": name, "status": p.status, "detail": p.detail[:120]}
        best = min(best, time.perf_counter() - t)
    assert out is not None
    p = out["properties"]
    return {
        "case": name,
        "status": 200,
        "runs": len(p["diagnostics"].get("detours") or []),
        "input_length_m": p["input_length_m"],
        "length_m": p["length_m"],
        "shorter": p["length_m"] < p["input_length_m"],
        "ms": round(best * 1e3, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chords", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    summary = {}
    for kind, cases in (
        ("ocean", ocean_cases()),
        ("street", street_cases()),
        ("chord", chord_cases(args.chords)),
    ):
        mine = [{"set": kind, **run(n, b, args.repeat)} for n, b in cases if crosses(b)]
        solved = [r for r in mine if r["status"] == 200]
        summary[kind] = {
            "crossing": len(mine),
            "repaired": len(solved),
            "shorter": sum(r["shorter"] for r in solved),
        }
        rows += mine
    print(table(rows, ["set", "case", "status", "runs", "input_length_m", "length_m", "shorter", "ms"]))
    for kind, s in summary.items():
        print(
            f"{kind}: {s['repaired']} of {s['crossing']} crossing routes repaired, "
            f"{s['shorter']} of those shorter than the route sent"
        )
    write("detour", rows, summary=summary)


if __name__ == "__main__":
    main()
