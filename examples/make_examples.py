"""Regenerate the example data sets in this folder (deterministic).

- ``buildings``: a block of building footprints in Berlin-Mitte with a
  route weaving through the streets between them.
- ``scattered``: a field of scattered point obstacles (trees, bollards)
  crossed by a wandering route.
- ``winding``: a route that winds twice around a cluster of points.
- ``hull``: a point cloud for the convex hull.
- ``terrace``: 144 terraced houses in twelve blocks, each house sharing its
  side and back walls with its neighbours as OpenStreetMap draws them (one
  node for both walls, coordinates to 7 decimals, some rings repeating a
  vertex), with a route along the streets.

Each example has ``route.geojson`` (not for hull) and ``obstacles.geojson``
(``points.geojson`` for hull), in lon/lat (EPSG:4326).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LON0, LAT0 = 13.3880, 52.5160
M_LAT = 1 / 111_320.0
M_LON = 1 / (111_320.0 * np.cos(np.radians(LAT0)))


def _ll(xy) -> list[list[float]]:
    xy = np.asarray(xy, dtype=float)
    return [[round(LON0 + x * M_LON, 7), round(LAT0 + y * M_LAT, 7)] for x, y in xy]


def _write(folder: str, name: str, obj: dict) -> None:
    (HERE / folder).mkdir(exist_ok=True)
    (HERE / folder / name).write_text(json.dumps(obj, indent=1) + "\n")


def _route(xy, name: str) -> dict:
    return {
        "type": "Feature",
        "properties": {"name": name},
        "geometry": {"type": "LineString", "coordinates": _ll(xy)},
    }


def buildings() -> None:
    rng = np.random.default_rng(7)
    feats = []
    for i in range(5):
        for j in range(4):
            x0, y0 = i * 60.0 + rng.uniform(0, 6), j * 50.0 + rng.uniform(0, 6)
            w, h = rng.uniform(28, 40), rng.uniform(22, 32)
            ring = [[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h], [x0, y0]]
            feats.append(
                {
                    "type": "Feature",
                    "properties": {"kind": "building", "id": f"B{i}{j}"},
                    "geometry": {"type": "Polygon", "coordinates": [_ll(ring)]},
                }
            )
    _write("buildings", "obstacles.geojson", {"type": "FeatureCollection", "features": feats})
    # Along the streets: up between columns 0 and 1, along the top, down
    # between columns 2 and 3, along the street between rows 0 and 1, and
    # out between columns 3 and 4.
    pts = [[-15, -10], [53, -10], [53, 196], [173, 196], [173, 44], [233, 44], [233, -10], [300, -10]]
    x = np.concatenate(
        [np.linspace(pts[k], pts[k + 1], 8, endpoint=False) for k in range(len(pts) - 1)] + [[pts[-1]]]
    )
    wobble = np.c_[np.zeros(len(x)), 1.5 * np.sin(np.arange(len(x)))]
    _write("buildings", "route.geojson", _route(x + wobble, "weaving through the block"))


def scattered() -> None:
    rng = np.random.default_rng(11)
    pts = rng.random((400, 2)) * [600.0, 300.0]
    feats = [
        {"type": "Feature", "properties": {"kind": "tree"}, "geometry": {"type": "Point", "coordinates": c}}
        for c in _ll(pts)
    ]
    _write("scattered", "obstacles.geojson", {"type": "FeatureCollection", "features": feats})
    t = np.linspace(0, 1, 120)
    route = np.c_[-20 + 640 * t, 150 + 110 * np.sin(9 * t) * np.cos(3 * t)]
    _write("scattered", "route.geojson", _route(route, "a wandering walk"))


def winding() -> None:
    rng = np.random.default_rng(5)
    cluster = 120.0 + 25.0 * rng.standard_normal((40, 2))
    feats = [
        {"type": "Feature", "properties": {}, "geometry": {"type": "MultiPoint", "coordinates": _ll(cluster)}}
    ]
    _write("winding", "obstacles.geojson", {"type": "FeatureCollection", "features": feats})
    a = np.linspace(0, 4 * np.pi, 90)
    r = 110 + 25 * np.sin(3 * a)
    loop = np.c_[120 + r * np.cos(a), 120 + r * np.sin(a)]
    route = np.vstack([[[-60, 120]], loop, [[300, 120]]])
    _write("winding", "route.geojson", _route(route, "twice around the cluster"))


def hull() -> None:
    rng = np.random.default_rng(3)
    blobs = np.vstack(
        [c + s * rng.standard_normal((150, 2)) for c, s in (((0, 0), 40), ((180, 60), 30), ((60, 170), 25))]
    )
    _write(
        "hull",
        "points.geojson",
        {
            "type": "Feature",
            "properties": {"name": "survey points"},
            "geometry": {"type": "MultiPoint", "coordinates": _ll(blobs)},
        },
    )


def terrace() -> None:
    feats = []
    nodes: dict[tuple[int, int], list[float]] = {}

    def node(x: int, y: int) -> list[float]:
        # One node per corner, shared by every house that meets there.
        return nodes.setdefault((x, y), _ll([[x, y]])[0])

    for bi in range(4):
        for bj in range(3):
            x0, y0 = 62 * bi, 38 * bj
            for row in range(2):
                for k in range(6):
                    xa, ya = x0 + 8 * k, y0 + 12 * row
                    ring = [node(xa, ya), node(xa + 8, ya), node(xa + 8, ya + 12), node(xa, ya + 12)]
                    if k == 2:  # an OSM quirk: the same node twice in a row
                        ring.insert(1, ring[0])
                    n = len(feats)
                    feats.append(
                        {
                            "type": "Feature",
                            "id": f"way/{1000 + n}",
                            "properties": {"building": "terrace", "block": f"{bi}{bj}"},
                            "geometry": {"type": "Polygon", "coordinates": [[*ring, ring[0]]]},
                        }
                    )
    _write("terrace", "obstacles.geojson", {"type": "FeatureCollection", "features": feats})
    pts = [[-10, 31], [55, 31], [55, 69], [179, 69], [179, -7], [250, -7]]
    x = np.concatenate(
        [np.linspace(pts[k], pts[k + 1], 9, endpoint=False) for k in range(len(pts) - 1)] + [[pts[-1]]]
    )
    wobble = 1.5 * np.c_[np.sin(1.7 * np.arange(len(x))), np.cos(1.3 * np.arange(len(x)))]
    _write("terrace", "route.geojson", _route(x + wobble, "along the terraces"))


if __name__ == "__main__":
    terrace()
    buildings()
    scattered()
    winding()
    hull()
