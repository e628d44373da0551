"""Plane geometry shared by the moves and the hull: polyline lengths, convex
hulls of small point sets, and the Akl-Toussaint throw-away that spares the
larger ones most of their points.  The hulls are exact: a point is dropped
only when it is certainly not a hull vertex."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ._predicates import ERRBOUND, orient_xy


def polyline_length(p: NDArray[np.float64], closed: bool = False) -> float:
    """Euclidean length of the polyline through the rows of ``p``; ``closed`` adds the closing edge."""
    if len(p) < 2:
        return 0.0
    if len(p) <= 8:  # a move's few points: scalar arithmetic beats numpy's overhead
        total = sum(math.dist(p[i], p[i + 1]) for i in range(len(p) - 1))
    else:
        d = np.diff(p, axis=0)
        total = float(np.sum(np.hypot(d[:, 0], d[:, 1])))
    if closed:
        total += math.dist(p[-1], p[0])
    return total


def monotone_chain(P: NDArray[np.float64] | list[list[float]]) -> list[int]:
    """Strictly convex hull vertices of ``P`` in counter-clockwise order (Andrew's monotone chain).

    ``P`` is an (n, 2) array or, from a caller that has them, its rows as lists."""
    xy = P.tolist() if isinstance(P, np.ndarray) else P
    if len(xy) > 64:
        arr = np.asarray(P)
        order = np.lexsort((arr[:, 1], arr[:, 0])).tolist()
    else:  # the same order (by x, then y, stable), without numpy's overhead
        order = sorted(range(len(xy)), key=xy.__getitem__)

    def chain(seq: list[int]) -> list[int]:
        out: list[int] = []
        for i in seq:
            x, y = xy[i]
            while len(out) >= 2:
                (ax, ay), (bx, by) = xy[out[-2]], xy[out[-1]]
                # orient_xy inlined (this loop is the hot spot of a move): the
                # plain determinant decides when its error bound allows.
                left = (bx - ax) * (y - ay)
                right = (by - ay) * (x - ax)
                det = left - right
                bound = ERRBOUND * (abs(left) + abs(right))
                if det > bound or (det >= -bound and orient_xy(ax, ay, bx, by, x, y) > 0):
                    break
                out.pop()
            out.append(i)
        return out

    return chain(order)[:-1] + chain(order[::-1])[:-1]


def cull_interior(
    pts: NDArray[np.float64],
    *,
    extra: NDArray[np.float64] | None = None,
    directions: int = 8,
    below: int = 64,
) -> NDArray[np.intp]:
    """Indices of ``pts`` that may be vertices of the hull of ``pts`` and ``extra``.

    The points extreme in ``directions`` evenly spaced directions, with
    ``extra``, span a convex polygon; every point strictly inside it is
    inside the hull of the rest and is dropped (Akl and Toussaint).  The
    plain floating-point test with Shewchuk's error bound decides, and a
    point it cannot decide is kept, which never changes the hull.  Below
    ``below`` points, or with fewer than three polygon corners, nothing is
    dropped.
    """
    everything = np.arange(len(pts))
    if len(pts) < below:
        return everything
    ang = np.arange(directions) * (2 * np.pi / directions)
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    corners = pts[np.unique(np.argmax(pts @ dirs.T, axis=0))]
    if extra is not None:
        corners = np.vstack([extra, corners])
    poly = corners[monotone_chain(corners)]
    if len(poly) < 3:
        return everything
    x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    inside = np.ones(len(pts), dtype=bool)
    left, right, det = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    for i in range(len(poly)):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % len(poly)]
        np.multiply(bx - ax, y - ay, out=left)
        np.multiply(by - ay, x - ax, out=right)
        np.subtract(left, right, out=det)
        np.abs(left, out=left)
        np.abs(right, out=right)
        left += right
        left *= ERRBOUND
        inside &= det > left
    return np.flatnonzero(~inside)
