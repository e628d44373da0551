"""The same route among the same buildings, sent in five CRSs: are the metres the same?

The terrace example (144 row houses with shared walls) is moved to Dallas so
that a Texas state plane in US feet applies, then sent as WGS 84 and NAD83
lon/lat, Web Mercator, UTM 14N and EPSG:2276.  For each CRS it reports:

- ``length_m`` of the tightened path, and its ground length recomputed here
  from the returned coordinates with pyproj alone (geodesic on WGS 84);
- the length of the same answer measured on the map, in the CRS's own units
  made metres, to show what "metres" would mean without the ground;
- the least ground distance from a smoothed path with ``clearance_m: 2`` to
  any building, measured in a local transverse Mercator with scale 1.

Run ``python bench/bench_crs.py``; writes ``bench/results/crs.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from _common import table, write
from fastapi.testclient import TestClient
from pyproj import CRS, Geod, Transformer
from shapely import LineString, Polygon

from service.web.app import app

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.service._ground import lonlat as _lonlat
from tests.service._ground import map_positions as _map

TERRACE = Path(__file__).resolve().parents[1] / "examples" / "terrace"
SHIFT = (-96.80 - 13.3880, 32.78 - 52.5160)
CRSS = ["EPSG:4326", "EPSG:4269", "EPSG:3857", "EPSG:32614", "EPSG:2276"]
GEOD = Geod(ellps="WGS84")


def main() -> None:
    route = _map(
        json.loads((TERRACE / "route.geojson").read_text()), lambda p: [p[0] + SHIFT[0], p[1] + SHIFT[1]]
    )
    obs = _map(
        json.loads((TERRACE / "obstacles.geojson").read_text()), lambda p: [p[0] + SHIFT[0], p[1] + SHIFT[1]]
    )
    centre = np.mean(route["geometry"]["coordinates"], axis=0)
    ruler = Transformer.from_crs(
        "EPSG:4326",
        f"+proj=tmerc +lat_0={centre[1]} +lon_0={centre[0]} +k=1 +ellps=WGS84 +units=m",
        always_xy=True,
    )
    houses = [
        Polygon(np.c_[ruler.transform(*np.asarray(f["geometry"]["coordinates"][0]).T)])
        for f in obs["features"]
    ]
    rows = []
    with TestClient(app) as client:
        for crs in CRSS:
            tr = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
            to = (lambda p, tr=tr: list(tr.transform(*p))) if crs != "EPSG:4326" else (lambda p: p)
            body = {"route": _map(route, to), "obstacles": _map(obs, to), "crs": crs}
            doc = client.post("/v1/tighten", json=body).json()
            coords = doc["geometry"]["coordinates"]
            ll = _lonlat(coords, crs)
            unit = CRS(crs).axis_info[0].unit_conversion_factor if CRS(crs).is_projected else None
            body["options"] = {"clearance_m": 2.0}
            smooth = client.post("/v1/smooth", json=body).json()
            sx, sy = ruler.transform(*_lonlat(smooth["geometry"]["coordinates"], crs).T)
            path = LineString(np.c_[sx, sy])
            rows.append(
                {
                    "crs": crs,
                    "length_m": doc["properties"]["length_m"],
                    "ground length m (pyproj)": float(GEOD.line_length(ll[:, 0], ll[:, 1])),
                    "map length m": LineString(coords).length * unit if unit else "n/a",
                    "smooth clearance m (asked 2)": min(path.distance(h) for h in houses),
                    "working plane": doc["properties"]["diagnostics"]["working_crs"][:24],
                }
            )
    lengths = [r["length_m"] for r in rows]
    spread = max(lengths) / min(lengths) - 1
    shown = [{k: f"{v:.6f}" if isinstance(v, float) else v for k, v in r.items()} for r in rows]
    print(table(shown, list(rows[0])))
    print(f"\nlargest relative spread of length_m across the five CRSs: {spread:.2e}")
    write("crs", rows, spread=spread)


if __name__ == "__main__":
    main()
