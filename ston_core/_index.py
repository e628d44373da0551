"""Spatial index answering "which obstacles lie in these triangles".

A uniform grid over the obstacles' bounding box, stored column-major in CSR
form: the obstacles of grid column ``ix`` and rows ``iy0..iy1`` are one
contiguous slice of the sorted array.  A triangle query clips the triangle to
each grid column it spans, which gives one slice per column, so a long thin
triangle costs the columns it crosses plus the candidates it touches, not its
bounding box.  Queries are vectorised over many triangles at once and finished
with the exact predicate of :mod:`._predicates`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _compiled
from ._predicates import in_closed_triangle, orient
from ._validate import as_points

__all__ = ["ObstacleIndex"]

_MAX_SIDE = 2048


# Queries with at most this many (triangle, obstacle) pairs skip the grid and
# test every pair's bounding box (measured, the two cost the same at 2e4 to
# 4e4 pairs; the grid gains when the triangles are large).
_BRUTE_PAIRS = 16384


class ObstacleIndex:
    """Point obstacles deduplicated and bucketed for triangle queries.

    Build it once and pass it to :func:`ston_core.tighten` or
    :func:`ston_core.smooth` in place of the obstacle array to reuse it for
    many routes against the same obstacle layer.

    Parameters
    ----------
    obstacles : array_like, shape (n, 2)
        Point obstacles; duplicates are allowed and merged.

    Attributes
    ----------
    points : ndarray, shape (u, 2)
        The distinct obstacles.
    original_index : ndarray, shape (u,)
        For each distinct obstacle, the index of its first occurrence in the
        caller's array (used in error messages).
    n_input : int
        Number of obstacles the caller passed.

    Examples
    --------
    >>> import numpy as np
    >>> from ston_core import ObstacleIndex
    >>> idx = ObstacleIndex([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    >>> len(idx.points), idx.n_input
    (2, 3)
    """

    def __init__(self, obstacles: ArrayLike) -> None:
        raw = as_points(obstacles, "obstacles")
        self.n_input = int(raw.shape[0])
        if raw.shape[0]:
            # Sort rows (stable, so each run of duplicates starts with its
            # first occurrence), keep run heads, then restore input order.
            key = np.ascontiguousarray(raw).view(np.complex128).ravel()  # sorts by (x, y)
            srt = np.argsort(key, kind="stable")
            rows = raw[srt]
            head = np.ones(len(rows), dtype=bool)
            head[1:] = np.any(rows[1:] != rows[:-1], axis=1)
            first = np.sort(srt[head])
            self.points: NDArray[np.float64] = np.ascontiguousarray(raw[first])
            self.original_index: NDArray[np.intp] = first
        else:
            self.points = np.zeros((0, 2))
            self.original_index = np.zeros(0, dtype=np.intp)
        self._build()

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def extent(self) -> float:
        """Largest extent of the obstacles along one axis (0 for fewer than 2)."""
        if len(self) < 2:
            return 0.0
        return float(np.max(self.points.max(axis=0) - self.points.min(axis=0)))

    def _build(self) -> None:
        pts = self.points
        n = len(pts)
        if n == 0:
            self.x0 = self.y0 = 0.0
            self.h = 1.0
            self.nx = self.ny = 1
            self.sorted_ids = np.zeros(0, dtype=np.intp)
            self.sorted_pts = np.zeros((0, 2))
            self.start = np.zeros(2, dtype=np.intp)
            return
        lo = pts.min(axis=0)
        hi = pts.max(axis=0)
        span = hi - lo
        big = float(span.max())
        if big <= 0.0:
            # One distinct point: a single cell of any positive size.
            h = max(1.0, float(np.abs(lo).max()))
        else:
            # About two obstacles a cell; a flat layer still gets a sensible cell.
            area = max(float(span[0] * span[1]), (big / max(n, 1)) ** 2)
            h = float(np.sqrt(area / max(n / 2.0, 1.0)))
            h = max(h, big / _MAX_SIDE)
        nx = min(int(span[0] / h) + 1, _MAX_SIDE)
        ny = min(int(span[1] / h) + 1, _MAX_SIDE)
        h = max(h, float(span[0]) / nx * (1 + 1e-12), float(span[1]) / ny * (1 + 1e-12))
        self.x0, self.y0, self.h, self.nx, self.ny = float(lo[0]), float(lo[1]), h, nx, ny
        ix = np.clip(((pts[:, 0] - lo[0]) / h).astype(np.intp), 0, nx - 1)
        iy = np.clip(((pts[:, 1] - lo[1]) / h).astype(np.intp), 0, ny - 1)
        cell = ix * ny + iy
        order = np.argsort(cell, kind="stable")
        self.sorted_ids = order
        self.sorted_pts = np.ascontiguousarray(pts[order])
        counts = np.bincount(cell, minlength=nx * ny)
        self.start = np.concatenate(([0], np.cumsum(counts))).astype(np.intp)

    def query_triangles(
        self, a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Pairs ``(triangle, obstacle)`` with the obstacle in the closed triangle.

        ``a``, ``b`` and ``c`` are (t, 2) arrays of triangle vertices.  The
        result is sorted by triangle.  Degenerate triangles are segments.
        Compiled (:mod:`._compiled`): the pairs and the order of
        :meth:`query_triangles_numpy`.
        """
        t = a.shape[0]
        if t == 0 or len(self) == 0:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        tri, ids, status = self._pairs(a, b, c, t * len(self) <= _BRUTE_PAIRS)
        unsure = np.flatnonzero(status == _compiled.UNSURE)
        if len(unsure):  # within rounding of an edge, or a flat triangle: the exact test decides
            k = tri[unsure]
            status[unsure] = in_closed_triangle(a[k], b[k], c[k], self.points[ids[unsure]])
        keep = status == _compiled.IN
        return tri[keep].astype(np.intp), ids[keep].astype(np.intp)

    def _pairs(
        self, a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], brute: bool
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int8]]:
        """:func:`._compiled.query` on this index: every obstacle of the triangles' boxes with
        ``brute``, else the grid's candidates."""
        a, b, c = (np.ascontiguousarray(v, dtype=np.float64) for v in (a, b, c))
        return _compiled.query(
            a, b, c, self.points, brute, self.x0, self.y0, self.h, self.nx, self.ny, self.start, self.sorted_ids,
            self.sorted_pts,
        )  # fmt: skip

    def query_triangles_numpy(
        self, a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """:meth:`query_triangles` in numpy, every pair decided by the exact predicate: the
        reference the compiled query is tested against."""
        empty = (np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp))
        t = a.shape[0]
        if t == 0 or len(self) == 0:
            return empty
        if t * len(self) <= _BRUTE_PAIRS:
            return self._query_all_pairs(a, b, c)
        h, nx, ny = self.h, self.nx, self.ny
        xs = np.stack([a[:, 0], b[:, 0], c[:, 0]], axis=1)
        ys = np.stack([a[:, 1], b[:, 1], c[:, 1]], axis=1)
        # Conservative margin: interpolation below is inexact, the final test is exact.
        pad = 1e-9 * h + 4 * np.finfo(float).eps * np.maximum(np.abs(xs).max(1), np.abs(ys).max(1))
        xmin = xs.min(1) - pad
        xmax = xs.max(1) + pad
        c0 = np.clip(np.floor((xmin - self.x0) / h), 0, nx - 1).astype(np.int64)
        c1 = np.clip(np.floor((xmax - self.x0) / h), -1, nx - 1).astype(np.int64)
        keep = (c1 >= c0) & (xmax >= self.x0) & (xmin <= self.x0 + nx * h)
        ncol = np.where(keep, c1 - c0 + 1, 0)
        total = int(ncol.sum())
        if total == 0:
            return empty
        tri = np.repeat(np.arange(t), ncol)
        offs = np.arange(total) - np.repeat(np.cumsum(ncol) - ncol, ncol)
        col = np.repeat(c0, ncol) + offs
        sx0 = np.maximum(self.x0 + col * h, xmin[tri])
        sx1 = np.minimum(self.x0 + (col + 1) * h, xmax[tri])
        ylo = np.full(total, np.inf)
        yhi = np.full(total, -np.inf)
        for i, j in ((0, 1), (1, 2), (2, 0)):
            px, py = xs[tri, i], ys[tri, i]
            qx, qy = xs[tri, j], ys[tri, j]
            ex0 = np.maximum(np.minimum(px, qx), sx0)
            ex1 = np.minimum(np.maximum(px, qx), sx1)
            valid = ex0 <= ex1
            dx = qx - px
            vertical = dx == 0
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = np.where(vertical, 0.0, (qy - py) / np.where(vertical, 1.0, dx))
            y0 = np.where(vertical, np.minimum(py, qy), py + (ex0 - px) * slope)
            y1 = np.where(vertical, np.maximum(py, qy), py + (ex1 - px) * slope)
            ylo = np.where(valid, np.minimum(ylo, np.minimum(y0, y1)), ylo)
            yhi = np.where(valid, np.maximum(yhi, np.maximum(y0, y1)), yhi)
        ok = ylo <= yhi
        ypad = pad[tri]
        r0 = np.floor((ylo - ypad - self.y0) / h)
        r1 = np.floor((yhi + ypad - self.y0) / h)
        ok &= (r1 >= 0) & (r0 <= ny - 1)
        r0 = np.clip(r0, 0, ny - 1).astype(np.int64)
        r1 = np.clip(r1, -1, ny - 1).astype(np.int64)
        ok &= r1 >= r0
        lo_s = self.start[col * ny + r0]
        hi_s = self.start[col * ny + r1 + 1]
        lens = np.where(ok, hi_s - lo_s, 0)
        m = int(lens.sum())
        if m == 0:
            return empty
        cand_tri = np.repeat(tri, lens)
        cand_pos = np.repeat(lo_s, lens) + (np.arange(m) - np.repeat(np.cumsum(lens) - lens, lens))
        s = orient(a, b, c)[cand_tri]  # each triangle's orientation once, not once per candidate
        inside = in_closed_triangle(a[cand_tri], b[cand_tri], c[cand_tri], self.sorted_pts[cand_pos], s)
        return cand_tri[inside], self.sorted_ids[cand_pos[inside]]

    def _query_all_pairs(
        self, a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Every triangle against every obstacle, for tiny queries where the
        grid's set-up costs more than the pairs (bounded by ``_BRUTE_PAIRS``)."""
        P = self.points
        lo = np.minimum(np.minimum(a, b), c)
        hi = np.maximum(np.maximum(a, b), c)
        px, py = P[:, 0], P[:, 1]
        box = (px >= lo[:, :1]) & (px <= hi[:, :1]) & (py >= lo[:, 1:]) & (py <= hi[:, 1:])
        tri, obs = np.nonzero(box)
        if len(tri) == 0:
            return tri.astype(np.intp), obs.astype(np.intp)
        inside = in_closed_triangle(a[tri], b[tri], c[tri], P[obs], orient(a, b, c)[tri])
        return tri[inside].astype(np.intp), obs[inside].astype(np.intp)


def warm() -> float:
    """Compile the index's kernels (or load them from numba's cache) by a query of each kind on a
    tiny index, so that no request pays for it; its seconds."""
    import time

    t = time.perf_counter()
    idx = ObstacleIndex([[0.25, 0.25], [2.0, 2.0]])
    a, b, c = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])
    for brute in (True, False):
        idx._pairs(a, b, c, brute)
    return time.perf_counter() - t
