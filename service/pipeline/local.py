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
        self._source = {id(s.arr): s for s in srcs}
        # (kind, index): ("bulk", (array, row)), ("points", array), ("line", k), ("polygon", k)
        self._parts: list[tuple[str, Any]] = []
        # Each source array's lon/lat rows by id(), taken there once, here: the plane reuses them.
        self.lonlat: dict[int, NDArray[np.float64]] = {}
        if not srcs:
            self._lo = self._hi = np.zeros((0, 2))
            return
        st = stack(crs, srcs)
        starts, ll = st.starts[:-1], st.ll
        self.lonlat = {id(s.arr): ll[st.starts[i] : st.starts[i + 1]] for i, s in enumerate(srcs)}
        at = {id(s.arr): int(starts[i]) for i, s in enumerate(srcs)}
        spans: list[tuple[int, int]] = []  # rows of ``ll`` whose box is each part's
        for k, (_, a) in enumerate(layer.points):
            s0 = at[id(a)]
            if self._source[id(a)].fids is not None:  # one part per Point feature
                self._parts += [("bulk", (k, r)) for r in range(len(a))]
                spans += [(s0 + r, s0 + r + 1) for r in range(len(a))]
            elif len(a):
                self._parts.append(("points", k))
                spans.append((s0, s0 + len(a)))
        for k, (_, a) in enumerate(layer.lines):
            self._parts.append(("line", k))
            spans.append((at[id(a)], at[id(a)] + len(a)))
        for k, (_, rings) in enumerate(layer.polygons):
            self._parts.append(("polygon", k))
            spans.append((at[id(rings[0])], at[id(rings[0])] + len(rings[0])))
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

    def near(self, area: Any, lonlat: dict[int, NDArray[np.float64]] | None = None) -> geojson.Features:
        """The features whose parts' boxes meet ``area`` (lon/lat), numbered and named as in the body;
        their lon/lat rows go into ``lonlat``, by id() of their arrays, when it is given."""
        src = self.layer
        out = geojson.Features(src.ptr, src.collection, ids=src.ids, names=src.names)
        if not self._parts:
            return out
        x0, y0, x1, y1 = area.bounds
        lo, hi = self._lo, self._hi
        cand = np.nonzero((lo[:, 0] <= x1) & (hi[:, 0] >= x0) & (lo[:, 1] <= y1) & (hi[:, 1] >= y0))[0]
        if len(cand):
            boxes = shapely.box(lo[cand, 0], lo[cand, 1], hi[cand, 0], hi[cand, 1])
            cand = cand[shapely.intersects(boxes, area)]
        bulk: dict[int, list[int]] = {}
        for j in cand.tolist():
            kind, ix = self._parts[j]
            if kind == "bulk":
                bulk.setdefault(ix[0], []).append(ix[1])
            elif kind == "points":
                f, a = src.points[ix]
                out.points.append((f, a))
                out.sources.append(self._source[id(a)])
            elif kind == "line":
                f, a = src.lines[ix]
                out.lines.append((f, a))
                out.sources.append(self._source[id(a)])
            else:
                f, rings = src.polygons[ix]
                out.polygons.append((f, rings))
                out.sources += [self._source[id(r)] for r in rings]
        for k, rows in bulk.items():
            f, a = src.points[k]
            whole = self._source[id(a)]
            r = np.asarray(rows, dtype=np.intp)
            sub = np.ascontiguousarray(a[r])
            out.points.append((f[r], sub))
            assert whole.fids is not None
            out.sources.append(geojson.Source(sub, whole.ptr, True, whole.fids[r]))
            if lonlat is not None:
                lonlat[id(sub)] = self.lonlat[id(a)][r]
        if lonlat is not None:
            lonlat.update(
                (id(s.arr), self.lonlat[id(s.arr)]) for s in out.sources if id(s.arr) in self.lonlat
            )
        return out

    def shapes(self) -> NDArray[np.object_]:
        """Every feature's parts as lon/lat shapely geometries (the points of a FeatureCollection's
        bulk as one MultiPoint), for a navigation mesh of them; ValueError naming the first polygon
        that is not valid (the plans' corridors mend it, a mesh is not made of it)."""
        ll, src = self.lonlat, self.layer
        out: list[Any] = [shapely.multipoints(ll[id(a)]) for _, a in src.points if len(a)]
        out += [shapely.linestrings(ll[id(a)]) for _, a in src.lines]
        polys = [
            shapely.Polygon(ll[id(rings[0])], [ll[id(r)] for r in rings[1:]]) for _, rings in src.polygons
        ]
        bad = (
            np.flatnonzero(~shapely.is_valid(np.asarray(polys, dtype=object))) if polys else np.zeros(0, int)
        )
        if len(bad):
            raise ValueError(f"{src.pointer(src.polygons[int(bad[0])][0])} is not a valid polygon")
        geoms = np.empty(len(out) + len(polys), dtype=object)
        geoms[:] = out + polys
        return geoms
