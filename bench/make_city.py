"""A synthetic city of building footprints, and routes through its streets.

Houses are 10 m squares in blocks of two back-to-back rows of ten, so each
house shares its side walls with its neighbours and its back wall with the
house behind.  Streets between blocks are 10 m wide.  The city is laid out in
metres around (13.4 E, 52.5 N) and stored in lon/lat, through a local AEQD.

Routes run along the streets, mostly eastwards with jogs of one block north
or south, 50 vertices over about 1 km, each vertex within 2 m of the street's
centre line.

``python bench/make_city.py 1000000 city.gpkg`` writes a GeoPackage that
``ston layer import`` reads.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import shapely
from pyproj import Transformer

HOUSE = 10.0
STREET = 10.0
PER_ROW = 10
PITCH_X = PER_ROW * HOUSE + STREET  # 110 m
PITCH_Y = 2 * HOUSE + STREET  # 30 m
CENTRE = (13.4, 52.5)
_AEQD = Transformer.from_crs(
    f"+proj=aeqd +lat_0={CENTRE[1]} +lon_0={CENTRE[0]} +ellps=WGS84", 4326, always_xy=True
)


def layout(n: int) -> tuple[int, int]:
    """Blocks across and up for ``n`` houses, the city about square."""
    blocks = math.ceil(n / (2 * PER_ROW))
    bx = max(1, round(math.sqrt(blocks * PITCH_Y / PITCH_X)))
    return bx, math.ceil(blocks / bx)


def to_lonlat(xy: np.ndarray) -> np.ndarray:
    x, y = _AEQD.transform(xy[:, 0], xy[:, 1])
    return np.column_stack([x, y])


def houses(n: int, bx: int | None = None) -> np.ndarray:
    """``n`` house footprints, lon/lat shapely polygons, block by block."""
    if bx is None:
        bx, _ = layout(n)
    k = np.arange(n)
    block, within = divmod(k, 2 * PER_ROW)
    row, col = divmod(within, PER_ROW)
    by_, bx_ = divmod(block, bx)
    x0 = bx_ * PITCH_X + col * HOUSE
    y0 = by_ * PITCH_Y + row * HOUSE
    corners = np.stack(
        [np.c_[x0, y0], np.c_[x0 + HOUSE, y0], np.c_[x0 + HOUSE, y0 + HOUSE], np.c_[x0, y0 + HOUSE]], axis=1
    )
    ll = to_lonlat(corners.reshape(-1, 2)).reshape(n, 4, 2)
    return shapely.polygons(np.concatenate([ll, ll[:, :1]], axis=1))


def route(rng: np.random.Generator, ix: int, iy: int, *, blocks: int = 9, vertices: int = 50) -> np.ndarray:
    """A street route from the corner west of block (ix, iy), east for ``blocks`` blocks,
    jogging a block north or south at random corners; lon/lat, ``vertices`` long."""
    x = ix * PITCH_X - STREET / 2
    y = iy * PITCH_Y - STREET / 2
    corners = [(x, y)]
    row = iy
    for _ in range(blocks):
        if rng.random() < 0.4:
            row = int(rng.choice([r for r in (iy - 1, iy, iy + 1) if r != row]))
            corners.append((x, row * PITCH_Y - STREET / 2))
        x += PITCH_X
        corners.append((x, row * PITCH_Y - STREET / 2))
    c = np.array(corners)
    # Every corner is a vertex (a chord across one would cut a house), the
    # rest are spread along the streets by length.
    lengths = np.hypot(*np.diff(c, axis=0).T)
    extra = np.floor(lengths / lengths.sum() * (vertices - len(c))).astype(int)
    extra[: vertices - len(c) - extra.sum()] += 1
    parts = [c[:1]]
    for a, b, k in zip(c[:-1], c[1:], extra, strict=True):
        t = np.linspace(0, 1, k + 2)[1:, None]
        parts.append(a + t * (b - a))
    pts = np.vstack(parts)
    pts[1:-1] += rng.uniform(-2, 2, (len(pts) - 2, 2))
    return to_lonlat(pts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("n", type=int, help="houses")
    ap.add_argument("out", help="a GeoPackage to write")
    args = ap.parse_args()
    import pyogrio.raw

    g = houses(args.n)
    ids = np.array([f"h{k}" for k in range(args.n)], dtype=object)
    pyogrio.raw.write(
        args.out,
        np.array(shapely.to_wkb(g), dtype=object),
        [ids],
        ["id"],
        driver="GPKG",
        crs="EPSG:4326",
        geometry_type="Polygon",
    )


if __name__ == "__main__":
    main()
