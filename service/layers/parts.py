"""Stored features as the solver takes them: each feature's coordinate arrays, in lon/lat.

The tile cache computes them once per tile (:mod:`.cache`); a request joins
the parts of the features it fetched into an obstacle layer whose sources
hold lon/lat, so they go from lon/lat straight to the working plane.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson
import shapely
from numpy.typing import NDArray

from ..geo import geojson
from ..problems import quote
from .store import feature_id

Parts = list[list[tuple[str, Any]]]  # per feature: ("point" | "line", xy) or ("polygon", [ring xy, ...])


def feature_parts(geoms: NDArray[np.object_]) -> Parts:
    """Each lon/lat feature's points, lines and polygons as coordinate arrays, multi-parts split."""
    out: Parts = [[] for _ in range(len(geoms))]
    owner = np.arange(len(geoms))
    while len(geoms):
        multi = np.isin(shapely.get_type_id(geoms), [4, 5, 6, 7])
        if not multi.any():
            break
        parts, k = shapely.get_parts(geoms[multi], return_index=True)
        geoms = np.concatenate([geoms[~multi], parts])
        owner = np.concatenate([owner[~multi], owner[multi][k]])
    keep = ~shapely.is_empty(geoms)
    geoms, owner = geoms[keep], owner[keep]
    kinds = shapely.get_type_id(geoms)
    pts = kinds == 0
    if pts.any():
        xy = shapely.get_coordinates(geoms[pts])
        for j, o in enumerate(owner[pts].tolist()):
            out[o].append(("point", xy[j : j + 1]))
    for g, o in zip(
        geoms[(kinds == 1) | (kinds == 2)], owner[(kinds == 1) | (kinds == 2)].tolist(), strict=True
    ):
        out[o].append(("line", shapely.get_coordinates(g)))
    polys = kinds == 3
    if polys.any():
        rings, poly_of = shapely.get_rings(geoms[polys], return_index=True)
        coords, ring_of = shapely.get_coordinates(rings, return_index=True)
        arrs = np.split(coords, np.cumsum(np.bincount(ring_of, minlength=len(rings)))[:-1])
        firsts = np.searchsorted(poly_of, np.arange(int(polys.sum()) + 1))
        for k, o in enumerate(owner[polys].tolist()):
            out[o].append(("polygon", arrs[firsts[k] : firsts[k + 1]]))
    return out


def layer_of_parts(
    parts: Parts, rows: NDArray[np.int64], ids: list[bytes], source: str, ptr: str
) -> geojson.Features:
    """Lon/lat features (their :func:`feature_parts`) as an obstacle layer whose
    sources hold lon/lat, so they go straight to the working plane; messages
    name feature k by its one id, ``feature {id} of {source}``: the id it was
    stored with, or else its row ``rows[k]``."""
    out = geojson.Features(ptr)
    pf: list[int] = []
    pxy: list[NDArray[np.float64]] = []
    for k, feature in enumerate(parts):
        for kind, value in feature:
            if kind == "point":
                pf.append(k)
                pxy.append(value)
            elif kind == "line":
                out.add_line(k, geojson.Source(value, ptr, True, lonlat=True))
            else:
                out.add_polygon(k, [geojson.Source(r, ptr, True, lonlat=True) for r in value])
    if pf:
        arr = np.vstack(pxy)
        out.add_points(np.asarray(pf, dtype=np.intp), geojson.Source(arr, ptr, True, lonlat=True))

    def names(fid: int) -> tuple[str, str]:
        # The one id the layer's features and its OGC items give it (feature_id).
        return ptr, f"feature {quote(orjson.loads(feature_id(int(rows[fid]), ids[fid])))} of {source}"

    out.names = names
    return out


def as_layer(
    geoms: NDArray[np.object_], rows: NDArray[np.int64], ids: list[bytes], source: str, ptr: str
) -> geojson.Features:
    """Lon/lat shapely features as an obstacle layer (see :func:`layer_of_parts`)."""
    return layer_of_parts(feature_parts(geoms), rows, ids, source, ptr)
