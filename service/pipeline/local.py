"""Inline obstacles, taken as a stored layer's are fetched: only the features near the route.

A request's inline obstacles, and those a batch shares among its routes,
are parsed once into a :class:`Local`; each route then takes the features
whose lon/lat boxes meet its grown hull (:mod:`service.pipeline.refs`), so an
inline request is solved on exactly what a layer request would fetch, and
land a thousand kilometres away neither costs time nor moves the plane.
Every coordinate is checked first, near or not: a bad one is refused with
its pointer.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from pyproj import CRS

from ..geo import geojson
from ..geo.plane import stack


class Local:
    """A parsed obstacle layer in the request's CRS, with the lon/lat box of each of its parts.

    A part is one Point feature of a FeatureCollection's bulk, a MultiPoint,
    a line, or a polygon (its rings together)."""

    def __init__(self, layer: geojson.Features, crs: CRS) -> None:
        self.layer = layer
        srcs = layer.sources
        # (kind, index): ("bulk", (k, row)), ("points", k), ("line", k), ("polygon", k), k the
        # index of an entry of the layer's kind
        self._parts: list[tuple[str, Any]] = []
        if not srcs:
            self._lo = self._hi = np.zeros((0, 2))
            return
        st = stack(crs, srcs)  # each source's lon/lat, taken there once, here: the plane reuses them
        starts, ll = st.starts[:-1], st.ll
        spans: list[tuple[int, int]] = []  # rows of ``ll`` whose box is each part's
        for k, (_, j) in enumerate(layer.points):
            s0, m = int(starts[j]), len(srcs[j].arr)
            if srcs[j].fids is not None:  # one part per Point feature
                self._parts += [("bulk", (k, r)) for r in range(m)]
                spans += [(s0 + r, s0 + r + 1) for r in range(m)]
            elif m:
                self._parts.append(("points", k))
                spans.append((s0, s0 + m))
        for k, (_, j) in enumerate(layer.lines):
            self._parts.append(("line", k))
            spans.append((int(starts[j]), int(starts[j]) + len(srcs[j].arr)))
        for k, (_, rings) in enumerate(layer.polygons):
            self._parts.append(("polygon", k))
            spans.append((int(starts[rings[0]]), int(starts[rings[0]]) + len(srcs[rings[0]].arr)))
        if not spans:
            self._lo = self._hi = np.zeros((0, 2))
            return
        first = np.asarray([a for a, _ in spans], dtype=np.intp)
        order = np.argsort(first, kind="stable")
        # Each part's run of rows reaches to the next part's first row: the rows
        # between are its polygon's holes, whose box is inside its outer ring's.
        # Boxes are enough to select by: what they let through in excess the
        # solver ignores, and no feature meeting the area is missed.
        self._lo = np.empty((len(first), 2))
        self._hi = np.empty((len(first), 2))
        for i in (0, 1):
            self._lo[order, i] = np.minimum.reduceat(ll[:, i], first[order])
            self._hi[order, i] = np.maximum.reduceat(ll[:, i], first[order])

    def __len__(self) -> int:
        return len(self._parts)

    def extent(self) -> tuple[float, float, float, float] | None:
        """The lon/lat box of every feature, or None when there is none."""
        if not self._parts:
            return None
        lo, hi = self._lo.min(axis=0), self._hi.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def near(self, area: Any) -> geojson.Features:
        """The features whose parts' boxes meet ``area`` (lon/lat), numbered and named as in the body,
        their sources with their lon/lat."""
        src = self.layer
        out = src.like()
        if not self._parts:
            return out
        x0, y0, x1, y1 = area.bounds
        lo, hi = self._lo, self._hi
        cand = np.nonzero((lo[:, 0] <= x1) & (hi[:, 0] >= x0) & (lo[:, 1] <= y1) & (hi[:, 1] >= y0))[0]
        if len(cand):
            boxes = shapely.box(lo[cand, 0], lo[cand, 1], hi[cand, 0], hi[cand, 1])
            cand = cand[shapely.intersects(boxes, area)]
        bulk: dict[int, list[int]] = {}
        srcs = src.sources
        for j in cand.tolist():
            kind, ix = self._parts[j]
            if kind == "bulk":
                bulk.setdefault(ix[0], []).append(ix[1])
            elif kind == "points":
                f, k = src.points[ix]
                out.add_points(f, srcs[k])
            elif kind == "line":
                f, k = src.lines[ix]
                out.add_line(f, srcs[k])
            else:
                f, rings = src.polygons[ix]
                out.add_polygon(f, [srcs[r] for r in rings])
        for k, rows in bulk.items():
            f, j = src.points[k]
            whole = srcs[j]
            assert whole.fids is not None
            r = np.asarray(rows, dtype=np.intp)
            sub = geojson.Source(
                np.ascontiguousarray(whole.arr[r]), whole.ptr, True, whole.fids[r], ll=whole.lonlat_rows()[r]
            )
            out.add_points(f[r], sub)
        return out

    def shapes(self) -> NDArray[np.object_]:
        """Every feature's parts as lon/lat shapely geometries (the points of a FeatureCollection's
        bulk as one MultiPoint), for a navigation mesh of them; ValueError naming the first polygon
        that is not valid (the plans' corridors mend it, a mesh is not made of it)."""
        src = self.layer
        ll = [s.lonlat_rows() for s in src.sources]
        out: list[Any] = [shapely.multipoints(ll[k]) for _, k in src.points if len(ll[k])]
        out += [shapely.linestrings(ll[k]) for _, k in src.lines]
        polys = [shapely.Polygon(ll[rings[0]], [ll[r] for r in rings[1:]]) for _, rings in src.polygons]
        bad = (
            np.flatnonzero(~shapely.is_valid(np.asarray(polys, dtype=object))) if polys else np.zeros(0, int)
        )
        if len(bad):
            raise ValueError(f"{src.pointer(src.polygons[int(bad[0])][0])} is not a valid polygon")
        geoms = np.empty(len(out) + len(polys), dtype=object)
        geoms[:] = out + polys
        return geoms
