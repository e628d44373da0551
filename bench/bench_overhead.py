"""What the service costs around the solve: its stages beside the core, every CRS form, and wrk.

``python bench/bench_overhead.py [--before REV] [--repeat N] [--seconds S]`` starts a real
uvicorn on loopback (one worker) of this tree, and of git revision REV beside it when asked,
and answers the same requests on both, interleaved.  It prints three tables and writes
``bench/results/overhead.json``:

- **stages**: for each request type, the best of ``--repeat`` requests over one keep-alive
  connection: the client's round trip, the server's stages (``diagnostics.elapsed_ms``), and
  the core's own solve (``ston_core``, in this process, on the same problem in metres: for
  footprints on all their vertices);
- **crs**: the same 3-point route among 100 points in UTM zone 33N, its CRS given as an EPSG
  code, a PROJ string, a transverse Mercator site grid (scale 1), ESRI WKT1 (a ``.prj``),
  WKT2 and PROJJSON: the first request of each on a fresh server, the best after, and the
  best against the EPSG code's;
- **wrk**: one wrk client for ``--seconds`` on small tightens, beside ``GET /healthz`` on the
  same server.

The request types: ``small tighten`` (a 3-point route among 100 points, lon/lat), ``small
smooth`` and ``small hull`` of the same points, and ``bubenec`` (momepy's 144 footprints of
Bubeneč and a 50-vertex route along its streets, lon/lat).
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import shapely
from _common import serve, table, worktree, write
from pyproj import CRS, Transformer

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from tests import datasets  # noqa: E402

SITE = (14.42, 50.09)  # the small requests lie in Prague, in a local plane of scale 1 about here
UTM = "EPSG:32633"
STAGES = ("read", "parse", "project", "solve", "draw", "serialise")


def _local_to_lonlat() -> Transformer:
    return Transformer.from_crs(
        f"+proj=tmerc +lat_0={SITE[1]} +lon_0={SITE[0]} +k=1 +ellps=WGS84 +units=m",
        "EPSG:4326",
        always_xy=True,
    )


def small_problem() -> tuple[np.ndarray, np.ndarray]:
    """A 3-point route among 100 points, in metres on a local plane."""
    rng = np.random.default_rng(1)
    return np.array([[0.0, 0.0], [50.0, 60.0], [100.0, 100.0]]), rng.uniform(0, 100, (100, 2))


def _ll(t: Transformer, xy: np.ndarray) -> list[list[float]]:
    return np.column_stack(t.transform(xy[:, 0], xy[:, 1])).tolist()


def request_types() -> dict[str, dict[str, Any]]:
    """Each: the path, the body, and the core's solve on the same problem (a thunk), or None."""
    from ston_core import hull, smooth, tighten

    t = _local_to_lonlat()
    route, pts = small_problem()
    line = {"type": "LineString", "coordinates": _ll(t, route)}
    cloud = {"type": "MultiPoint", "coordinates": _ll(t, pts)}
    b, _ = datasets.bubenec()
    to_ll = Transformer.from_crs(3857, 4326, always_xy=True)
    ll = shapely.transform(b, lambda xy: np.column_stack(to_ll.transform(xy[:, 0], xy[:, 1])))
    broute = datasets.bubenec_route()
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": orjson.loads(g)} for g in shapely.to_geojson(ll)
        ],
    }
    vertices = shapely.get_coordinates(b)
    return {
        "small tighten": {
            "path": "/v1/tighten",
            "body": {"route": line, "obstacles": cloud},
            "core": lambda: tighten(route, pts),
        },
        "small smooth": {
            "path": "/v1/smooth",
            "body": {"route": line, "obstacles": cloud, "options": {"max_sweeps": 50}},
            "core": lambda: smooth(route, pts, max_sweeps=50),
        },
        "small hull": {"path": "/v1/hull", "body": {"points": cloud}, "core": lambda: hull(pts)},
        "bubenec": {
            "path": "/v1/tighten",
            "body": {"route": {"type": "LineString", "coordinates": _ll(to_ll, broute)}, "obstacles": fc},
            "core": lambda: tighten(broute, vertices),
        },
    }


def crs_forms() -> dict[str, str]:
    utm = CRS.from_user_input(UTM)
    return {
        "EPSG code": UTM,
        "PROJ string": "+proj=utm +zone=33 +datum=WGS84 +units=m +no_defs",
        "site grid": "+proj=tmerc +lat_0=50.09 +lon_0=14.42 +k=1 +x_0=1000 +y_0=1000 +ellps=WGS84 +units=m +no_defs",
        "WKT1_ESRI": utm.to_wkt("WKT1_ESRI"),
        "WKT2": utm.to_wkt(),
        "PROJJSON": utm.to_json(),
    }


def crs_body(text: str) -> dict[str, Any]:
    """The small problem in ``text``'s coordinates (the site grid's or UTM's)."""
    t = Transformer.from_crs(
        f"+proj=tmerc +lat_0={SITE[1]} +lon_0={SITE[0]} +k=1 +ellps=WGS84 +units=m", text, always_xy=True
    )
    route, pts = small_problem()
    return {
        "crs": text,
        "route": {"type": "LineString", "coordinates": _ll(t, route)},
        "obstacles": {"type": "MultiPoint", "coordinates": _ll(t, pts)},
    }


def core_ms(fn: Any, repeat: int) -> float:
    fn()
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best * 1e3


class Side:
    """One server and a keep-alive client to it."""

    def __init__(self, name: str, tree: Path | None) -> None:
        import httpx

        self.name = name
        self.server = serve({"STON_WORKERS": "1", "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-oh-")}, tree)
        self.client = httpx.Client(base_url=self.server.base, timeout=120)

    def post(self, path: str, raw: bytes) -> tuple[float, dict[str, Any]]:
        t = time.perf_counter()
        r = self.client.post(path, content=raw, headers={"content-type": "application/json"})
        dt = (time.perf_counter() - t) * 1e3
        if r.status_code != 200:
            raise SystemExit(f"{self.name}: {path} answered {r.status_code}: {r.text[:300]}")
        doc = r.json()
        diag = doc["properties"]["diagnostics"] if "properties" in doc else doc["diagnostics"]
        return dt, diag["elapsed_ms"]

    def close(self) -> None:
        self.client.close()
        self.server.stop()


def _stage_rows(sides: list[Side], types: dict[str, dict[str, Any]], repeat: int) -> list[dict[str, Any]]:
    rows = []
    for name, t in types.items():
        raw = orjson.dumps(t["body"])
        best: dict[str, tuple[float, dict[str, float]]] = {}
        rts: dict[str, list[float]] = {s.name: [] for s in sides}
        for s in sides:
            s.post(t["path"], raw)  # warm: first uses are the crs table's business
        for _ in range(repeat):
            for s in sides:
                dt, stages = s.post(t["path"], raw)
                rts[s.name].append(dt)
                if s.name not in best or stages["total"] < best[s.name][1]["total"]:
                    best[s.name] = (dt, stages)
        core = core_ms(t["core"], repeat)
        for s in sides:
            _, stages = best[s.name]
            rows.append(
                {
                    "request": name,
                    "tree": s.name,
                    "round trip ms (median)": statistics.median(rts[s.name]),
                    "stages ms": stages["total"],
                    **{f"{k} ms": stages.get(k, 0.0) for k in STAGES},
                    "core ms": core,
                    "stages / core": stages["total"] / core,
                }
            )
    return rows


def _crs_rows(sides: list[Side], repeat: int) -> list[dict[str, Any]]:
    forms = crs_forms()
    warm = orjson.dumps(request_types()["small tighten"]["body"])
    for s in sides:
        s.post("/v1/tighten", warm)  # the first request of all, in lon/lat
    out: dict[str, dict[str, dict[str, float]]] = {s.name: {} for s in sides}
    for form, text in forms.items():
        raw = orjson.dumps(crs_body(text))
        for s in sides:
            first, _ = s.post("/v1/tighten", raw)
            out[s.name][form] = {"first": first, "best": float("inf")}
        for _ in range(repeat):
            for s in sides:
                dt, _ = s.post("/v1/tighten", raw)
                out[s.name][form]["best"] = min(out[s.name][form]["best"], dt)
    rows = []
    for s in sides:
        epsg = out[s.name]["EPSG code"]["best"]
        for form, v in out[s.name].items():
            rows.append(
                {
                    "crs": form,
                    "tree": s.name,
                    "first ms": v["first"],
                    "best ms": v["best"],
                    "best / EPSG code": v["best"] / epsg,
                }
            )
    return rows


def _wrk(base: str, path: str, body: bytes | None, seconds: float) -> float:
    with tempfile.TemporaryDirectory() as d:
        args = ["wrk", "-t1", "-c1", f"-d{seconds:g}s"]
        if body is not None:
            (Path(d) / "body.json").write_bytes(body)
            script = Path(d) / "post.lua"
            script.write_text(
                f'local f = io.open("{d}/body.json", "rb")\n'
                "wrk.method = 'POST'\nwrk.body = f:read('*a')\nf:close()\n"
                "wrk.headers['Content-Type'] = 'application/json'\n"
            )
            args += ["-s", str(script)]
        out = subprocess.run([*args, base + path], check=True, capture_output=True, text=True).stdout
    m = re.search(r"Requests/sec:\s+([\d.]+)", out)
    if m is None or "Non-2xx" in out:
        raise SystemExit(f"wrk on {path}: {out}")
    return float(m.group(1))


def _wrk_rows(sides: list[Side], seconds: float) -> list[dict[str, Any]]:
    small = orjson.dumps(request_types()["small tighten"]["body"])
    rows = []
    for s in sides:
        health = _wrk(s.server.base, "/healthz", None, seconds)
        rate = _wrk(s.server.base, "/v1/tighten", small, seconds)
        rows.append(
            {
                "tree": s.name,
                "healthz /s": health,
                "small tighten /s": rate,
                "tighten / healthz": rate / health,
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", help="a git revision to measure beside this tree")
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--seconds", type=float, default=5.0, help="of each wrk run")
    a = ap.parse_args()
    if shutil.which("wrk") is None:
        raise SystemExit("wrk not found: `make wrk` installs it")
    with worktree(a.before) as tree:
        sides = [Side("after" if a.before else "this", None)]
        try:
            if tree is not None:
                sides.insert(0, Side(f"before ({a.before})", tree))
            crs = _crs_rows(sides, a.repeat)  # first: the servers have seen no CRS but lon/lat
            stages = _stage_rows(sides, request_types(), a.repeat)
            rates = _wrk_rows(sides, a.seconds)
        finally:
            for s in sides:
                s.close()
    cols = ["request", "tree", "round trip ms (median)", "stages ms", *(f"{k} ms" for k in STAGES)]
    print(table(stages, [*cols, "core ms", "stages / core"]))
    print()
    print(table(crs, ["crs", "tree", "first ms", "best ms", "best / EPSG code"]))
    print()
    print(table(rates, ["tree", "healthz /s", "small tighten /s", "tighten / healthz"]))
    path = write("overhead", stages, before=a.before, repeat=a.repeat, crs=crs, wrk=rates)
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
