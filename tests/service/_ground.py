"""Ground truth for service tests, computed independently of the service: pyproj alone."""

from __future__ import annotations

import numpy as np
from pyproj import Geod, Transformer

GEOD = Geod(ellps="WGS84")


def lonlat(coords, crs: str) -> np.ndarray:
    """Coordinates in ``crs`` as WGS 84 lon/lat."""
    xy = np.asarray(coords, dtype=float).reshape(-1, 2)
    if crs in ("EPSG:4326", "OGC:CRS84"):
        return xy
    x, y = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(xy[:, 0], xy[:, 1])
    return np.c_[x, y]


def ground_length(coords, crs: str) -> float:
    """Geodesic length on WGS 84 of a polyline given in ``crs``."""
    ll = lonlat(coords, crs)
    return float(GEOD.line_length(ll[:, 0], ll[:, 1]))


def map_positions(obj, f):
    """A GeoJSON object with every position replaced by ``f(position)``."""
    if isinstance(obj, list) and obj and isinstance(obj[0], int | float):
        return f(obj)
    if isinstance(obj, list):
        return [map_positions(x, f) for x in obj]
    if isinstance(obj, dict):
        return {k: map_positions(v, f) if isinstance(v, dict | list) else v for k, v in obj.items()}
    return obj
