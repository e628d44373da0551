"""Tighten over building footprints: the service end to end, its stages, and the core on the same vertices.

Cases, all from data no one here drew except the synthetic city:

- ``bubenec``: 144 footprints of Bubeneč, Prague (momepy's dataset), a
  50-vertex route along its streets, sent in lon/lat;
- ``bubenec-door``: the same route ending exactly on a building's corner;
- ``osm-finland``: the example's 276 OpenStreetMap footprints and street;
- ``city-1e4``: 1e4 synthetic houses with shared walls, sent inline;
- ``city-1e5``: 1e5 houses stored as a layer (GeoPackage), by reference.

For each: the best (and the median) of ``--repeat`` end-to-end requests to a real uvicorn
on loopback (one worker, one keep-alive connection), the service's own
stage times, ``obstacle_points``, ``length_m``
against the exact reference (``ston_core.reference`` on the polygons'
vertices), the core's own solve on those vertices (index included), and
whether the answer enters a polygon.

``--before REV`` measures the service at git revision REV too, in the same
run: ``python -m service`` from a worktree of REV answers the same requests,
interleaved with this tree's.  Writes
``bench/results/footprints.json`` (``--out NAME``: ``NAME.json``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import shapely

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
TOKEN = "bench"


def _load(name: str, path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


datasets = _load("_ston_datasets", ROOT / "tests" / "datasets.py")
make_city = _load("_ston_make_city", HERE / "make_city.py")


def _fc(geoms: np.ndarray, ids: list[str]) -> dict[str, Any]:
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "id": i, "properties": {}, "geometry": orjson.loads(g)}
            for i, g in zip(ids, shapely.to_geojson(geoms), strict=True)
        ],
    }


def _to_lonlat(xy: np.ndarray) -> np.ndarray:
    from pyproj import Transformer

    t = Transformer.from_crs(3857, 4326, always_xy=True)
    return np.column_stack(t.transform(xy[:, 0], xy[:, 1]))


def cases() -> dict[str, dict[str, Any]]:
    """Each case: the request body, the lon/lat polygons, and a layer to store first (or None)."""
    out: dict[str, dict[str, Any]] = {}
    b, _ = datasets.bubenec()
    ll = shapely.transform(b, _to_lonlat)
    route = _to_lonlat(datasets.bubenec_route())
    fc = _fc(ll, [f"b{k}" for k in range(len(ll))])
    out["bubenec"] = {"body": {"route": _line(route), "obstacles": fc}, "polygons": ll, "layer": None}
    # A door: the route's last vertex moved onto the nearest corner of a footprint.
    corners = shapely.get_coordinates(ll)
    near = corners[np.argmin(np.hypot(*(corners - route[-1]).T))]
    door = np.vstack([route[:-1], near])
    out["bubenec-door"] = {"body": {"route": _line(door), "obstacles": fc}, "polygons": ll, "layer": None}
    fin = ROOT / "examples" / "osm-finland"
    obs = json.loads((fin / "obstacles.geojson").read_text())
    polys = np.array([shapely.from_geojson(json.dumps(f["geometry"])) for f in obs["features"]], dtype=object)
    out["osm-finland"] = {
        "body": {"route": json.loads((fin / "route.geojson").read_text()), "obstacles": obs},
        "polygons": polys,
        "layer": None,
    }
    rng = np.random.default_rng(7)
    h4 = make_city.houses(10_000)
    r4 = make_city.route(rng, 1, 20)
    out["city-1e4"] = {
        "body": {"route": _line(r4), "obstacles": _fc(h4, [f"h{k}" for k in range(len(h4))])},
        "polygons": h4,
        "layer": None,
    }
    h5 = make_city.houses(100_000)
    r5 = make_city.route(rng, 4, 60)
    out["city-1e5"] = {
        "body": {"route": _line(r5), "obstacles": {"layer": "city"}},
        "polygons": h5,
        "layer": ("city", _fc(h5, [f"h{k}" for k in range(len(h5))])),
    }
    return out


def _line(xy: np.ndarray) -> dict[str, Any]:
    return {"type": "LineString", "coordinates": xy.tolist()}


# --- the measuring side: a real uvicorn on loopback, of this tree or another ---


def _server(tree: Path | None) -> Any:
    """``python -m service`` of ``tree`` (this one when None), one worker, its own data directory."""
    from _common import serve

    env = {
        "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-bench-fp-"),
        "STON_ADMIN_TOKEN": TOKEN,
        "STON_MAX_BODY_BYTES": str(200 * 2**20),
        "STON_WORKERS": "1",
    }
    return serve(env, tree)


def serve_and_measure(
    tree: Path | None, bodies: dict[str, bytes], layers: dict[str, bytes], repeat: int
) -> dict[str, Any]:
    """Answer every body ``repeat`` times over one keep-alive connection to a fresh server of ``tree``."""
    import httpx
    from _common import best_answers

    s = _server(tree)
    try:
        with httpx.Client(base_url=s.base, timeout=120) as c:
            for name, raw in layers.items():
                r = c.put(
                    f"/v1/layers/{name}",
                    content=raw,
                    headers={"Authorization": f"Bearer {TOKEN}", "content-type": "application/json"},
                )
                assert r.status_code in (200, 201), r.text
            out = best_answers(c, bodies, repeat)
    finally:
        s.stop()
    return out


# --- the reference side: this tree's core ---


def _reference(case: dict[str, Any], answer: dict[str, Any]) -> dict[str, Any]:
    """The core alone on the polygons' distinct vertices, in the answer's working plane, and the exact length."""
    from pyproj import Transformer

    import ston_core
    from ston_core.reference import Reference

    polys = case["polygons"]
    route_ll = np.asarray(_route_coords(case["body"]["route"]))
    d = answer["properties"]["diagnostics"]
    working = d["working_crs"]
    to = Transformer.from_crs(4326, working, always_xy=True) if working.startswith("+proj") else None
    if to is None:
        raise SystemExit(f"unexpected working plane {working}")

    def fwd(xy: np.ndarray) -> np.ndarray:
        return np.column_stack(to.transform(xy[:, 0], xy[:, 1]))

    if case["body"]["obstacles"] == {"layer": "city"}:
        # The layer's features meeting the route's box, grown by 50 m: a superset of what it fetches.
        x0, y0, x1, y1 = shapely.bounds(shapely.LineString(route_ll))
        pad = 50 / 111_000
        polys = polys[shapely.intersects(polys, shapely.box(x0 - pad, y0 - pad, x1 + pad * 2, y1 + pad))]
    rings = shapely.get_rings(shapely.get_parts(polys))
    verts = np.unique(np.vstack([fwd(shapely.get_coordinates(r)[:-1]) for r in rings]), axis=0)
    route = fwd(route_ll)
    ends = route[[0, -1]]
    keep = (
        np.min(np.hypot(verts[:, None, 0] - ends[None, :, 0], verts[:, None, 1] - ends[None, :, 1]), axis=1)
        > 1e-6
    )
    verts = verts[keep]
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        res = ston_core.tighten(route, ston_core.ObstacleIndex(verts))
        best = min(best, time.perf_counter() - t)
    ref = Reference(verts, route)
    _, exact = ref.shortest(route)
    geod = __import__("pyproj").Geod(ellps="WGS84")
    inv = Transformer.from_crs(working, 4326, always_xy=True)
    ll = np.column_stack(inv.transform(res.path[:, 0], res.path[:, 1]))
    exact_m = None
    path_exact, _ = ref.shortest(route)
    pl = np.column_stack(inv.transform(path_exact[:, 0], path_exact[:, 1]))
    exact_m = float(geod.line_length(pl[:, 0], pl[:, 1]))
    return {
        "core_s": best,
        "vertices": len(verts),
        "core_length_m": float(geod.line_length(ll[:, 0], ll[:, 1])),
        "exact_m": exact_m,
        "plane_exact": exact,
    }


def _route_coords(route: dict[str, Any]) -> list[list[float]]:
    g = route.get("geometry", route) if route.get("type") == "Feature" else route
    if g.get("type") == "FeatureCollection":
        g = g["features"][0]["geometry"]
    return g["coordinates"]


def _enters(polys: np.ndarray, answer: dict[str, Any]) -> float:
    """How deep (m) the answer's line, drawn straight in lon/lat, runs inside any polygon; 0 when it enters none.

    Measured in a local azimuthal equidistant plane: the largest distance from
    a polygon's boundary of points every 5 cm along the pieces inside it."""
    from pyproj import Transformer

    g = shapely.from_geojson(json.dumps(answer["geometry"]))
    cand = polys[shapely.STRtree(polys).query(g, predicate="intersects")]
    if not len(cand):
        return 0.0
    lon, lat = np.asarray(g.coords).mean(axis=0)
    to = Transformer.from_crs(4326, f"+proj=aeqd +lat_0={lat} +lon_0={lon} +ellps=WGS84", always_xy=True)

    def fwd(xy: np.ndarray) -> np.ndarray:
        return np.column_stack(to.transform(xy[:, 0], xy[:, 1]))

    pts = shapely.points(shapely.get_coordinates(shapely.segmentize(shapely.transform(g, fwd), 0.05)))
    worst = 0.0
    for p in shapely.transform(cand, fwd):
        inside = pts[shapely.contains(p, pts)]
        if len(inside):
            worst = max(worst, float(shapely.distance(inside, p.boundary).max()))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--before", help="a git revision to measure side by side")
    ap.add_argument("--only", nargs="*", help="case names")
    ap.add_argument("--out", default="footprints", help="the results' name in bench/results (.json)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from _common import table, worktree, write

    all_cases = cases()
    names = args.only or list(all_cases)
    bodies = {n: orjson.dumps(all_cases[n]["body"]) for n in names}
    layers = {
        all_cases[n]["layer"][0]: orjson.dumps(all_cases[n]["layer"][1])
        for n in names
        if all_cases[n]["layer"]
    }
    with worktree(args.before) as tree:
        runs: dict[str, list[dict[str, Any]]] = {"after": []}
        if tree is not None:
            runs["before"] = []
        for _ in range(2):  # interleaved: before, after, before, after
            if tree is not None:
                runs["before"].append(serve_and_measure(tree, bodies, layers, args.repeat))
            runs["after"].append(serve_and_measure(None, bodies, layers, args.repeat))
    rows = []
    for n in names:
        case = all_cases[n]
        row: dict[str, Any] = {"case": n}
        for which, rs in runs.items():
            got = [r[n] for r in rs]
            best = min(got, key=lambda g: g["seconds"])
            ans = best["answer"]
            if "status" in ans:
                row[f"{which}_status"] = ans["status"]
                row[f"{which}_problem"] = ans["problem"].get("detail", "")[:120]
                continue
            d = ans["properties"]["diagnostics"]
            st = d["elapsed_ms"]
            row[f"{which}_ms"] = best["seconds"] * 1e3
            row[f"{which}_median_ms"] = statistics.median(t for g in got for t in g["times"]) * 1e3
            # The stages of the work itself: parse, project, solve, serialise (not the body read).
            row[f"{which}_stages_ms"] = sum(v for k, v in st.items() if k not in ("total", "read"))
            row[f"{which}_solve_ms"] = st.get("solve")
            row[f"{which}_stages"] = " ".join(f"{k}={v:.1f}" for k, v in st.items() if k != "total")
            row[f"{which}_points"] = d["obstacle_points"]
            row[f"{which}_length_m"] = ans["properties"]["length_m"]
            row[f"{which}_enters_m"] = _enters(case["polygons"], ans)
            if which == "after":
                ref = _reference(case, ans)
                row["core_ms"] = ref["core_s"] * 1e3
                row["vertices"] = ref["vertices"]
                row["exact_m"] = ref["exact_m"]
                row["after_vs_exact"] = ans["properties"]["length_m"] / ref["exact_m"] - 1
                row["stages/core"] = row["after_stages_ms"] / row["core_ms"]
        if "before_ms" in row and "after_ms" in row:
            row["speedup"] = row["before_ms"] / row["after_ms"]
            row["median_speedup"] = row["before_median_ms"] / row["after_median_ms"]
        rows.append(row)
    cols = [
        "case",
        "vertices",
        "before_points",
        "after_points",
        "before_ms",
        "after_ms",
        "speedup",
        "before_median_ms",
        "after_median_ms",
        "median_speedup",
        "before_stages_ms",
        "after_stages_ms",
        "core_ms",
        "stages/core",
        "after_vs_exact",
        "before_enters_m",
        "after_enters_m",
        "before_status",
    ]
    print(table(rows, [c for c in cols if any(c in r for r in rows)]))
    for r in rows:
        for which in ("before", "after"):
            if f"{which}_stages" in r:
                print(f"{r['case']:>13} {which:>6}: {r[f'{which}_stages']}")
            if f"{which}_problem" in r:
                print(f"{r['case']:>13} {which:>6}: {r.get(f'{which}_status')} {r[f'{which}_problem']}")
    print(f"wrote {write(args.out, rows, repeat=args.repeat, before=args.before)}")


if __name__ == "__main__":
    main()
