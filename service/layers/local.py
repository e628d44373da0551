"""Inline obstacles shared by the routes of a batch: parsed and indexed once,
each route taking the features near it, as a stored layer's are fetched."""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pyproj import CRS

from .. import geo
from ..projection import to_wgs84


class Local:
    """A parsed obstacle layer in the request's CRS, with a lon/lat index of its parts."""

    def __init__(self, layer: geo.Layer, crs: CRS) -> None:
        self.layer = layer
        self._kind: list[str] = []
        self._fid: list[int] = []
        self._value: list[Any] = []  # a point's xy, a line's xy, a polygon's rings
        outlines: list[NDArray[np.float64]] = []

        def add(kind: str, fid: int, value: Any, outline: NDArray[np.float64]) -> None:
            self._kind.append(kind)
            self._fid.append(int(fid))
            self._value.append(value)
            outlines.append(outline)

        for fids, arr in layer.points:
            for f, p in zip(fids.tolist(), arr, strict=True):
                add("point", f, p, p[None])
        for fid, arr in layer.lines:
            add("line", fid, arr, arr)
        for fid, rings in layer.polygons:
            add("polygon", fid, rings, rings[0])
        self._tree = None
        if outlines:
            t = to_wgs84(crs)
            lo, hi = [], []
            for xy in outlines:
                if t is not None:
                    x, y = t.transform(xy[:, 0], xy[:, 1])
                    xy = np.column_stack([x, y])
                lo.append(xy.min(axis=0))
                hi.append(xy.max(axis=0))
            # Boxes are enough to select by: what they let through in excess
            # the solver ignores, and no feature meeting the area is missed.
            a, b = np.array(lo), np.array(hi)
            self._tree = shapely.STRtree(shapely.box(a[:, 0], a[:, 1], b[:, 0], b[:, 1]))

    def near(self, area: Any) -> geo.Layer:
        """The features whose parts' boxes meet ``area`` (lon/lat), numbered and named as in the body."""
        src = self.layer
        out = geo.Layer(src.ptr, src.collection, ids=src.ids, names=src.names)
        if self._tree is None:
            return out
        hit = np.sort(self._tree.query(area, predicate="intersects"))
        pf: list[int] = []
        pxy: list[NDArray[np.float64]] = []
        for k in hit.tolist():
            kind, fid, value = self._kind[k], self._fid[k], self._value[k]
            ptr = src.pointer(fid)
            if kind == "point":
                pf.append(fid)
                pxy.append(value)
            elif kind == "line":
                out.lines.append((fid, value))
                out.sources.append(geo.Source(value, ptr, True))
            else:
                out.polygons.append((fid, value))
                out.sources += [geo.Source(r, ptr, True) for r in value]
        if pf:
            arr = np.array(pxy, dtype=float).reshape(-1, 2)
            out.points.append((np.array(pf, dtype=np.intp), arr))
            out.sources.append(geo.Source(arr, src.ptr, True))
        return out
