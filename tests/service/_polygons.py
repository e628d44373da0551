"""Random little cities: polygons of many shapes on a grid of blocks, and routes along its streets.

Everything is in UTM 33N metres near its central meridian (where the grid
is within 4e-4 of the ground and its straight lines are geodesics to a
nanometre over a block), so a test can check answers with shapely.

Blocks are ``BLOCK`` metres square with ``STREET``-metre streets between
them.  A block holds one of: a convex polygon, an L, a U (whose notch a
route may visit), a square with a courtyard (a hole), two buildings sharing
a wall (one with an extra vertex on it: a T-junction), two squares touching
at a corner, or nothing.  Routes follow the streets' centre lines with a
jitter that keeps them in the street.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

X0, Y0 = 500_000.0, 5_800_000.0
CRS = "EPSG:32633"
BLOCK = 20.0
STREET = 6.0
PITCH = BLOCK + STREET
KINDS = ("convex", "L", "U", "hole", "shared", "corners", "empty")


@dataclass
class City:
    polygons: list[shapely.Polygon]
    kinds: list[str]  # per block
    nx: int
    ny: int

    def feature_collection(self) -> dict:
        return {
            "type": "FeatureCollection",
            "features": [
                {"type": "Feature", "id": f"p{k}", "properties": {}, "geometry": shapely.geometry.mapping(p)}
                for k, p in enumerate(self.polygons)
            ],
        }


def _box(x0: float, y0: float, x1: float, y1: float) -> shapely.Polygon:
    return shapely.box(x0, y0, x1, y1)


def block_origin(i: int, j: int) -> tuple[float, float]:
    return X0 + i * PITCH, Y0 + j * PITCH


def _shapes(kind: str, x0: float, y0: float, rng: np.random.Generator) -> list[shapely.Polygon]:
    m = 1.0  # every shape keeps a metre inside its block
    a0, b0, a1, b1 = x0 + m, y0 + m, x0 + BLOCK - m, y0 + BLOCK - m
    mid_x, mid_y = (a0 + a1) / 2, (b0 + b1) / 2
    if kind == "convex":
        pts = np.c_[rng.uniform(a0, a1, 8), rng.uniform(b0, b1, 8)]
        hull = shapely.MultiPoint(pts).convex_hull
        return [hull] if hull.geom_type == "Polygon" else []
    if kind == "L":
        return [shapely.Polygon([(a0, b0), (a1, b0), (a1, mid_y), (mid_x, mid_y), (mid_x, b1), (a0, b1)])]
    if kind == "U":  # open to the south, so a route in the street below can visit the notch
        w = (a1 - a0) / 4
        return [
            shapely.Polygon(
                [
                    (a0, b1),
                    (a0, b0),
                    (a0 + w, b0),
                    (a0 + w, b1 - w),
                    (a1 - w, b1 - w),
                    (a1 - w, b0),
                    (a1, b0),
                    (a1, b1),
                ]
            )
        ]
    if kind == "hole":
        w = (a1 - a0) / 4
        return [
            shapely.Polygon(
                _box(a0, b0, a1, b1).exterior.coords, [_box(a0 + w, b0 + w, a1 - w, b1 - w).exterior.coords]
            )
        ]
    if kind == "shared":
        left = _box(a0, b0, mid_x, b1)
        # The right building has a vertex in the middle of the shared wall.
        right = shapely.Polygon([(mid_x, b0), (a1, b0), (a1, b1), (mid_x, b1), (mid_x, mid_y)])
        return [left, right]
    if kind == "corners":
        return [_box(a0, b0, mid_x, mid_y), _box(mid_x, mid_y, a1, b1)]
    return []


def city(rng: np.random.Generator, nx: int = 4, ny: int = 3) -> City:
    polys: list[shapely.Polygon] = []
    kinds: list[str] = []
    for j in range(ny):
        for i in range(nx):
            kind = str(rng.choice(KINDS))
            kinds.append(kind)
            polys.extend(_shapes(kind, *block_origin(i, j), rng))
    return City(polys, kinds, nx, ny)


def street_point(i: int, j: int) -> np.ndarray:
    """The crossing of streets south-west of block (i, j) (i, j may reach nx, ny)."""
    x, y = block_origin(i, j)
    return np.array([x - STREET / 2, y - STREET / 2])


def route(rng: np.random.Generator, c: City, steps: int = 8, notch: bool = True) -> np.ndarray:
    """A random walk over the street crossings, jittered within the streets.

    With ``notch``, it may step into a U's notch and back out, a dead end the
    taut path must leave."""
    i, j = int(rng.integers(0, c.nx + 1)), int(rng.integers(0, c.ny + 1))
    pts = [street_point(i, j)]
    for _ in range(steps):
        moves = [
            (di, dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di <= c.nx and 0 <= j + dj <= c.ny
        ]
        di, dj = moves[int(rng.integers(len(moves)))]
        a = street_point(i, j)
        i, j = i + di, j + dj
        b = street_point(i, j)
        # Points along the street, each within a metre and a half of its centre line.
        for t in sorted(rng.uniform(0.1, 0.9, int(rng.integers(0, 3)))):
            p = a + t * (b - a)
            p[0 if dj else 1] += rng.uniform(-1.5, 1.5)
            pts.append(p)
        pts.append(b + rng.uniform(-1.5, 1.5, 2))
        if notch and dj == 0 and di != 0 and j < c.ny and rng.random() < 0.5:
            # Block (min(i, i - di), j) lies north of this street: visit its notch if it is a U.
            bi = min(i, i - di)
            if 0 <= bi < c.nx and c.kinds[j * c.nx + bi] == "U":
                x0, y0 = block_origin(bi, j)
                gate = np.array([x0 + BLOCK / 2, y0 - STREET / 2])
                inside = np.array([x0 + BLOCK / 2, y0 + BLOCK - 1.0 - (BLOCK - 2.0) / 4 - 0.5])
                pts += [gate, inside, gate, b.copy()]
    return np.array(pts)


def deepest(polys: list[shapely.Polygon], line: np.ndarray, step: float = 0.01) -> float:
    """How deep (m) the polyline runs inside any polygon's interior, checked every ``step`` m."""
    line = np.asarray(line, dtype=float)
    # A closed route around nothing is answered as a path of length zero: its point is what to check.
    dense = (
        shapely.segmentize(shapely.LineString(line), step)
        if np.ptp(line, axis=0).any()
        else shapely.MultiPoint(line)
    )
    pts = shapely.points(shapely.get_coordinates(dense))
    worst = 0.0
    for p in polys:
        inside = pts[shapely.contains(p, pts)]
        if len(inside):
            worst = max(worst, float(shapely.distance(inside, p.boundary).max()))
    return worst


def collection(geoms: list[shapely.Geometry]) -> dict:
    """Shapely geometries as a GeoJSON FeatureCollection, one Feature each, as a body sends them."""
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(g)} for g in geoms
        ],
    }
