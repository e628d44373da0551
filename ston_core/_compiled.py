"""The index's triangle query, compiled (numba): the same pairs as the numpy query, in the same order.

A query is many small numpy calls on short arrays, and in a tightening most
of its time was their overhead: 3 of 5 ms on the 144 Bubeneč footprints.
Here each triangle walks the grid's columns and rows and tests its
candidates with the orientation test's floating-point filter
(:data:`~._predicates.ERRBOUND`).  A pair the filter cannot decide (a point
within rounding of an edge's line, or a triangle flat to rounding) is marked
:data:`UNSURE`, and the caller decides it with the exact predicate, as the
numpy query decides every pair.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._predicates import ERRBOUND

OUT, IN, UNSURE = 0, 1, 2
_EPS = float(np.finfo(float).eps)


@njit(cache=True, inline="always")
def _sign(ax, ay, bx, by, cx, cy):
    """The sign of ``cross(b - a, c - a)`` where the filter is sure of it (-1, 0, 1), else 2: as
    :func:`~._predicates._orient` decides without its exact pass."""
    left = (bx - ax) * (cy - ay)
    right = (by - ay) * (cx - ax)
    det = left - right
    if abs(det) > ERRBOUND * (abs(left) + abs(right)):
        return 1 if det > 0.0 else -1
    # Products with an exactly zero factor, or two equal points: the determinant is exactly 0.
    if ((bx == ax or cy == ay) and (by == ay or cx == ax)) or (bx == cx and by == cy):
        return 0
    return 2


@njit(cache=True, inline="always")
def _inside(ax, ay, bx, by, cx, cy, s, px, py):
    """Whether ``p`` lies in the closed triangle (a, b, c) of orientation ``s`` (its :func:`_sign`):
    IN, OUT, or UNSURE when the filter cannot tell (a flat triangle is always left to the caller)."""
    if s == 0 or s == 2:
        return UNSURE
    unsure = False
    for o in (_sign(ax, ay, bx, by, px, py), _sign(bx, by, cx, cy, px, py), _sign(cx, cy, ax, ay, px, py)):
        if o == 2:
            unsure = True
        elif o * s < 0:
            return OUT
    return UNSURE if unsure else IN


@njit(cache=True)
def _grown(tri, ids, status, size):
    n = 2 * len(tri)
    t2, i2, s2 = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int8)
    t2[:size], i2[:size], s2[:size] = tri[:size], ids[:size], status[:size]
    return t2, i2, s2


@njit(cache=True)
def query(a, b, c, points, brute, x0, y0, h, nx, ny, start, sorted_ids, sorted_pts):
    """The candidate pairs (triangle, obstacle) of the triangles (a[k], b[k], c[k]) and their
    status (IN, OUT or UNSURE; OUT pairs are dropped), by triangle: with ``brute``, every obstacle
    of ``points`` in the triangle's box, in their order; else the obstacles the grid lists in
    the cells the triangle spans, column by column, as the numpy query finds them."""
    cap = 256
    tri = np.empty(cap, np.int64)
    ids = np.empty(cap, np.int64)
    status = np.empty(cap, np.int8)
    size = 0
    for k in range(len(a)):
        ax, ay, bx, by, cx, cy = a[k, 0], a[k, 1], b[k, 0], b[k, 1], c[k, 0], c[k, 1]
        s = _sign(ax, ay, bx, by, cx, cy)
        if brute:
            lox, hix = min(ax, bx, cx), max(ax, bx, cx)
            loy, hiy = min(ay, by, cy), max(ay, by, cy)
            for j in range(len(points)):
                px, py = points[j, 0], points[j, 1]
                if px < lox or px > hix or py < loy or py > hiy:
                    continue
                st = _inside(ax, ay, bx, by, cx, cy, s, px, py)
                if st == OUT:
                    continue
                if size == len(tri):
                    tri, ids, status = _grown(tri, ids, status, size)
                tri[size], ids[size], status[size] = k, j, st
                size += 1
            continue
        xs = (ax, bx, cx)
        ys = (ay, by, cy)
        # The numpy query's conservative margin: its interpolation is inexact, the test is not.
        pad = 1e-9 * h + 4 * _EPS * max(max(abs(ax), abs(bx), abs(cx)), max(abs(ay), abs(by), abs(cy)))
        xmin, xmax = min(ax, bx, cx) - pad, max(ax, bx, cx) + pad
        if not (xmax >= x0 and xmin <= x0 + nx * h):
            continue
        c0 = int(min(max(np.floor((xmin - x0) / h), 0.0), nx - 1.0))
        c1 = int(min(max(np.floor((xmax - x0) / h), -1.0), nx - 1.0))
        for col in range(c0, c1 + 1):
            sx0 = max(x0 + col * h, xmin)
            sx1 = min(x0 + (col + 1) * h, xmax)
            ylo, yhi = math.inf, -math.inf
            for e in range(3):
                px, py, qx, qy = xs[e], ys[e], xs[(e + 1) % 3], ys[(e + 1) % 3]
                ex0 = max(min(px, qx), sx0)
                ex1 = min(max(px, qx), sx1)
                if not ex0 <= ex1:
                    continue
                dx = qx - px
                if dx == 0.0:
                    e0, e1 = min(py, qy), max(py, qy)
                else:
                    slope = (qy - py) / dx
                    e0, e1 = py + (ex0 - px) * slope, py + (ex1 - px) * slope
                ylo = min(ylo, min(e0, e1))
                yhi = max(yhi, max(e0, e1))
            if not ylo <= yhi:
                continue
            r0 = np.floor((ylo - pad - y0) / h)
            r1 = np.floor((yhi + pad - y0) / h)
            if r1 < 0.0 or r0 > ny - 1.0:
                continue
            i0 = int(min(max(r0, 0.0), ny - 1.0))
            i1 = int(min(max(r1, -1.0), ny - 1.0))
            if i1 < i0:
                continue
            for pos in range(start[col * ny + i0], start[col * ny + i1 + 1]):
                st = _inside(ax, ay, bx, by, cx, cy, s, sorted_pts[pos, 0], sorted_pts[pos, 1])
                if st == OUT:
                    continue
                if size == len(tri):
                    tri, ids, status = _grown(tri, ids, status, size)
                tri[size], ids[size], status[size] = k, sorted_ids[pos], st
                size += 1
    return tri[:size], ids[:size], status[:size]
