"""Planning against the exact visibility-graph planners: extremitypathfinder and pyvisgraph.

``python bench/bench_route.py [--sizes 1000,10000,100000] [--queries 5] [--span 400]``
writes bench/results/route.json (``--out NAME``: ``NAME.json``) and prints
two tables (``--span``: the largest distance in metres between a pair's two
points, 400 by default).  With ``--before REV``
it runs REV's planner (from a worktree) on the same cases and pairs first,
then this one, and writes bench/results/route-before-after.json instead
(``--out NAME``: ``NAME.json``).

Cases: the osm-finland example (276 real buildings) and a synthetic city
(make_city.py) of 1e3, 1e4 and 1e5 footprints, each house shrunk by 0.5 m
so no two touch (extremitypathfinder takes no touching holes).  Everything
is in UTM (EPSG:32635 for Finland, EPSG:32633 for the city), where the
planners' plane is the request's: lengths compare as planar lengths of the
same bends.  Per case, side by side in one run:

- ours: ``POST /v1/route`` through the pipeline in process, inline obstacles
  (set-up and query are one: the corridor is triangulated per query), and
  through a stored layer for the cities; then one path against
  ``alternatives: 3``, inline, each pair's best of ``--repeat`` runs (3), the
  two interleaved;
- extremitypathfinder 2.7.2: ``store`` + ``prepare`` (set-up), then
  ``find_shortest_path`` (query);
- pyvisgraph 0.2.1: ``build`` (set-up), then ``shortest_path``.

The two run in their own virtualenv, ``.venv-planners`` (``make
planners``), through ``_planners.py``: extremitypathfinder needs numpy < 2.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import orjson
import shapely
import shapely.geometry
from pyproj import Transformer

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import make_city
from _common import RESULTS, ROOT, table, worktree

from service.layers import Layers
from service.layers.gpkg import GeoPackageStore
from service.layers.model import Prepared
from service.pipeline import plan
from service.pipeline.clock import Clock
from service.pipeline.stages import Call
from service.settings import Settings


def _finland() -> tuple[list, str]:
    fc = json.loads((ROOT / "examples" / "osm-finland" / "obstacles.geojson").read_text())
    to = Transformer.from_crs(4326, 32635, always_xy=True).transform
    polys = [
        shapely.transform(shapely.geometry.shape(f["geometry"]), to, interleaved=False)
        for f in fc["features"]
    ]
    parts = [p for g in polys for p in shapely.get_parts(shapely.make_valid(g)) if p.geom_type == "Polygon"]
    merged = [
        shapely.Polygon(p.exterior)
        for p in shapely.get_parts(shapely.union_all(parts))
        if p.geom_type == "Polygon"
    ]
    return merged, "EPSG:32635"


def _city(n: int) -> tuple[list, str]:
    ll = make_city.houses(n)
    to = Transformer.from_crs(4326, 32633, always_xy=True).transform
    utm = shapely.transform(ll, to, interleaved=False)
    return [p.buffer(-0.5, join_style="mitre") for p in utm], "EPSG:32633"


def _pairs(polys: list, k: int, rng: np.random.Generator, span: float) -> list:
    x0, y0, x1, y1 = shapely.total_bounds(polys)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half = min(span, (x1 - x0) / 2, (y1 - y0) / 2)
    tree = shapely.STRtree([p.buffer(0.3) for p in polys])
    out = []
    while len(out) < k:
        a = rng.uniform([cx - half, cy - half], [cx + half, cy + half])
        b = rng.uniform([cx - half, cy - half], [cx + half, cy + half])
        if (
            np.hypot(*(a - b)) < half
            and not len(tree.query(shapely.Point(a), "intersects"))
            and not len(tree.query(shapely.Point(b), "intersects"))
        ):
            out.append((a, b))
    return out


def _fc(polys: list) -> dict:
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": orjson.loads(shapely.to_geojson(p))}
            for p in polys
        ],
    }


def _planar(feature: dict) -> float:
    xy = np.asarray(feature["geometry"]["coordinates"])[feature["properties"]["bends"]]
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def _ours(
    polys: list, crs: str, pairs: list, layers: Layers | None, k: int = 1
) -> tuple[list[float], list[float]]:
    settings = Settings(max_obstacle_vertices=5_000_000, max_deadline_ms=600_000, default_deadline_ms=600_000)
    obstacles = {"layer": "city"} if layers is not None else _fc(polys)
    times, lengths = [], []
    for a, b in pairs:
        doc = {
            "from": a.tolist(),
            "to": b.tolist(),
            "obstacles": obstacles,
            "crs": crs,
            "options": {"alternatives": k},
        }
        t = time.perf_counter()
        out = plan.route(doc, Call(settings, Clock(), layers=layers))
        times.append(time.perf_counter() - t)
        lengths.append(_planar(out["features"][0]))
    return times, lengths


def _alternatives(polys: list, crs: str, pairs: list, repeat: int) -> dict:
    """One path against three, inline, per pair best of ``repeat`` runs, the two interleaved so
    that the machine's drift falls on both alike."""
    one, three = [], []
    for pair in pairs:
        t1, t3 = [], []
        for _ in range(repeat):
            t1 += _ours(polys, crs, [pair], None)[0]
            t3 += _ours(polys, crs, [pair], None, k=3)[0]
        one.append(min(t1))
        three.append(min(t3))
    return {
        "best_ms": 1e3 * statistics.median(one),
        "three_ms": 1e3 * statistics.median(three),
        "ratio": statistics.median(three) / statistics.median(one),
        "pair_ratio_median": statistics.median(b / a for a, b in zip(one, three, strict=True)),
        "pair_ratio_max": max(b / a for a, b in zip(one, three, strict=True)),
        "repeat": repeat,
    }


PLANNERS = ROOT / ".venv-planners" / "bin" / "python"


def _theirs(which: str, polys: list, pairs: list) -> dict:
    """extremitypathfinder or pyvisgraph, in their own virtualenv (``make planners``): clockwise
    rings without their closing point, as both take them."""
    if not PLANNERS.exists():
        raise SystemExit("the third-party planners live in .venv-planners: run `make planners` first")
    rings = [list(shapely.geometry.polygon.orient(p, -1.0).exterior.coords)[:-1] for p in polys]
    with tempfile.TemporaryDirectory() as d:
        src, dst = Path(d) / "in.json", Path(d) / "out.json"
        src.write_text(json.dumps({"polygons": rings, "pairs": [[a.tolist(), b.tolist()] for a, b in pairs]}))
        subprocess.run(
            [str(PLANNERS), str(Path(__file__).parent / "_planners.py"), which, str(src), str(dst)],
            check=True,
        )
        return json.loads(dst.read_text())


def _layer(polys: list, tmp: Path) -> Layers:
    to = Transformer.from_crs(32633, 4326, always_xy=True).transform
    ll = np.array([shapely.transform(p, to, interleaved=False) for p in polys], dtype=object)
    store = GeoPackageStore(str(tmp / "data"))
    store.put("city", Prepared(ll, [None] * len(ll), [b"{}"] * len(ll)))
    return Layers(store, 256 * 1024 * 1024)


def _before(args: argparse.Namespace) -> dict:
    """This script's numbers for revision ``args.before``: run from a worktree of it, on the same
    cases and pairs (the same seed), its own planner only."""
    with worktree(args.before) as tree:
        assert tree is not None
        subprocess.run(
            [
                sys.executable,
                str(tree / "bench" / "bench_route.py"),
                "--sizes",
                args.sizes,
                "--queries",
                str(args.queries),
                "--epf-max",
                "0",
                "--pyvisgraph-max",
                "0",
            ],
            check=True,
        )
        return json.loads((tree / "bench" / "results" / "route.json").read_text())


def _side_by_side(rev: str, before: dict, rows: list[dict], alt_rows: list[dict], name: str) -> None:
    then = {r["case"]: r for r in before["planners"]}
    then_alt = {r["case"]: r for r in before["alternatives"]}
    out = []
    for row, alt in zip(rows, alt_rows, strict=True):
        b, ba = then[row["case"]], then_alt[row["case"]]
        r = {"case": row["case"], "footprints": row["footprints"]}
        for key, old, new in (
            ("inline", b["ours_ms"], row["ours_ms"]),
            ("layer", b.get("ours_layer_ms"), row.get("ours_layer_ms")),
            ("three", ba["three_ms"], alt["three_ms"]),
        ):
            if old is not None and new is not None:
                r |= {f"{key}_before_ms": old, f"{key}_after_ms": new, f"{key}_speedup": old / new}
        r["three_over_best_after"] = alt["ratio"]
        out.append(r)
    (RESULTS / f"{name}.json").write_text(json.dumps({"before": rev, "cases": out}, indent=2))
    cols = ["case", "footprints"] + [
        f"{k}_{w}" for k in ("inline", "layer", "three") for w in ("before_ms", "after_ms", "speedup")
    ]
    print(table(out, [*cols, "three_over_best_after"]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--queries", type=int, default=5)
    ap.add_argument("--span", type=float, default=400.0, help="largest distance between a pair's points, m")
    ap.add_argument(
        "--repeat", type=int, default=3, help="one path against three: each pair's best of so many runs"
    )
    ap.add_argument("--epf-max", type=int, default=1000, help="largest case extremitypathfinder is run on")
    ap.add_argument("--pyvisgraph-max", type=int, default=300, help="largest case pyvisgraph is run on")
    ap.add_argument(
        "--before",
        help="a git revision: its planner is run on the same cases (in a worktree, without the "
        "third-party planners) beside this one, into route-before-after.json",
    )
    ap.add_argument(
        "--out", help="the results' name (.json): route-before-after with --before, else route by default"
    )
    args = ap.parse_args()
    before = _before(args) if args.before else None
    rng = np.random.default_rng(5)
    cases = [("osm-finland", *_finland())] + [
        (f"city-{n:.0e}".replace("+0", ""), *_city(n)) for n in map(int, args.sizes.split(","))
    ]
    rows, alt_rows = [], []
    for name, polys, crs in cases:
        pairs = _pairs(polys, args.queries, rng, args.span)
        row: dict = {"case": name, "footprints": len(polys)}
        t, ours = _ours(polys, crs, pairs, None)
        row["ours_ms"] = 1e3 * statistics.median(t)
        if name.startswith("city"):
            layers = _layer(polys, Path(tempfile.mkdtemp(prefix="ston-route-")))
            _ours(polys, crs, pairs[:1], layers)  # the tile cache warm, as a service's is
            tl, via = _ours(polys, crs, pairs, layers)
            row["ours_layer_ms"] = 1e3 * statistics.median(tl)
            assert np.allclose(via, ours, rtol=1e-9)
        alt_rows.append({"case": name, **_alternatives(polys, crs, pairs, args.repeat)})
        if len(polys) <= args.epf_max:
            e = _theirs("epf", polys, pairs)
            row |= {
                "epf_setup_s": e["setup_s"],
                "epf_query_ms": 1e3 * statistics.median(e["query_s"]),
                "epf_setup_plus_query_s": e["setup_s"] + statistics.median(e["query_s"]),
                "speedup_vs_epf": (e["setup_s"] + statistics.median(e["query_s"])) / statistics.median(t),
                "max_rel_diff_epf": max(abs(a - b) / b for a, b in zip(ours, e["lengths"], strict=True)),
            }
        if len(polys) <= args.pyvisgraph_max:
            v = _theirs("pyvisgraph", polys, pairs)
            row |= {
                "pyvisgraph_setup_s": v["setup_s"],
                "pyvisgraph_query_ms": 1e3 * statistics.median(v["query_s"]),
                "max_rel_diff_pyvisgraph": max(
                    abs(a - b) / b for a, b in zip(ours, v["lengths"], strict=True)
                ),
            }
        rows.append(row)
        print(row, flush=True)
    RESULTS.mkdir(exist_ok=True)
    if before is not None:
        _side_by_side(args.before, before, rows, alt_rows, args.out or "route-before-after")
        return
    out = RESULTS / f"{args.out or 'route'}.json"
    out.write_text(json.dumps({"span_m": args.span, "planners": rows, "alternatives": alt_rows}, indent=2))
    cols = [
        "case",
        "footprints",
        "ours_ms",
        "ours_layer_ms",
        "epf_setup_s",
        "epf_query_ms",
        "speedup_vs_epf",
        "max_rel_diff_epf",
        "pyvisgraph_setup_s",
        "pyvisgraph_query_ms",
        "max_rel_diff_pyvisgraph",
    ]
    print(table(rows, cols))
    print(table(alt_rows, ["case", "best_ms", "three_ms", "ratio", "pair_ratio_median", "pair_ratio_max"]))


if __name__ == "__main__":
    main()
