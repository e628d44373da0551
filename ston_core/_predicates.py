"""Robust orientation predicates.

``orient`` returns the exact sign of the 2-D orientation determinant.  A
floating-point evaluation is trusted when its magnitude exceeds Shewchuk's
forward error bound for the two-product form; the few entries below the bound
are recomputed exactly in integer arithmetic.  Plain floating point gets
the sign wrong for a large share of points within a few ulps of a line, which
is exactly where a taut string lives.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

_EPS = np.finfo(float).eps / 2.0  # unit roundoff, 2**-53
# Shewchuk, "Adaptive Precision Floating-Point Arithmetic and Fast Robust
# Geometric Predicates" (1997): ccwerrboundA = (3 + 16 eps) eps.
ERRBOUND = (3.0 + 16.0 * _EPS) * _EPS


def _exact_sign(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> int:
    # Every double is n / 2**k; over the largest denominator all six become
    # integers and the determinant is evaluated exactly in Python ints.
    ratios = [v.as_integer_ratio() for v in (ax, ay, bx, by, cx, cy)]
    den = max(d for _, d in ratios)
    iax, iay, ibx, iby, icx, icy = (n * (den // d) for n, d in ratios)
    det = (ibx - iax) * (icy - iay) - (iby - iay) * (icx - iax)
    return (det > 0) - (det < 0)


_CHUNK = 4096  # rows at a time: temporaries of 128 KiB and more are mapped afresh by malloc, and cost 5x


def orient(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> NDArray[np.int8]:
    """Exact sign of ``cross(b - a, c - a)`` for broadcastable (..., 2) arrays.

    +1 when ``c`` lies left of the directed line ``a -> b``, -1 when right,
    0 when the three points are exactly collinear.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c = np.asarray(c, dtype=float)
    if not a.shape == b.shape == c.shape:
        a, b, c = np.broadcast_arrays(a, b, c)
    if a.ndim != 2 or len(a) <= _CHUNK:
        return _orient(a, b, c)
    out = np.empty(len(a), dtype=np.int8)
    for lo in range(0, len(a), _CHUNK):
        hi = lo + _CHUNK
        out[lo:hi] = _orient(a[lo:hi], b[lo:hi], c[lo:hi])
    return out


def _orient(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.int8]:
    ax, ay = a[..., 0], a[..., 1]
    bx, by = b[..., 0], b[..., 1]
    cx, cy = c[..., 0], c[..., 1]
    left = (bx - ax) * (cy - ay)
    right = (by - ay) * (cx - ax)
    det = left - right
    sign = np.sign(det).astype(np.int8)
    unsure = ~(np.abs(det) > ERRBOUND * (np.abs(left) + np.abs(right)))
    if not unsure.any():
        return sign
    # A product with an exactly zero factor is exactly zero; when both are,
    # the determinant is exactly 0, as it is when two of the points coincide,
    # and so is its sign already; neither needs the exact pass (degenerate
    # triangles and axis-aligned edges would otherwise all fall below the bound).
    zero = ((bx == ax) | (cy == ay)) & ((by == ay) | (cx == ax)) | ((bx == cx) & (by == cy))
    for pos in zip(*np.nonzero(unsure & ~zero), strict=True):
        sign[pos] = _exact_sign(*(float(v[pos]) for v in (ax, ay, bx, by, cx, cy)))
    return sign


def orients(
    *triples: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
) -> list[NDArray[np.int8]]:
    """:func:`orient` of several ``(a, b, c)`` triples of (n_i, 2) arrays in one
    evaluation: for the short arrays of a pass, numpy's per-call overhead is
    most of the cost, and one call on the stacked rows pays it once."""
    if sum(len(t[0]) for t in triples) > _CHUNK:  # long enough that the overhead is nothing
        return [orient(*t) for t in triples]
    a, b, c = (np.concatenate([t[k] for t in triples]) for k in range(3))
    sign = orient(a, b, c)
    out, lo = [], 0
    for t in triples:
        out.append(sign[lo : lo + len(t[0])])
        lo += len(t[0])
    return out


def orient_xy(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> int:
    """Scalar form of :func:`orient` on Python floats, for the per-processor loops."""
    # Python floats: arithmetic on numpy scalars costs several times more.
    left = (bx - ax) * (cy - ay)
    right = (by - ay) * (cx - ax)
    det = left - right
    if abs(det) > ERRBOUND * (abs(left) + abs(right)):
        return 1 if det > 0 else -1
    return _exact_sign(ax, ay, bx, by, cx, cy)


def orient1(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]) -> int:
    """Scalar form of :func:`orient` for three (2,) points."""
    ax, ay = a.tolist()
    bx, by = b.tolist()
    cx, cy = c.tolist()
    return orient_xy(ax, ay, bx, by, cx, cy)


def in_closed_triangle(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    p: NDArray[np.float64],
    s: NDArray[np.int8] | None = None,
) -> NDArray[np.bool_]:
    """Whether each ``p`` lies in the closed triangle ``(a, b, c)`` (row-wise).

    A degenerate (collinear) triangle is the segment spanning its three
    vertices, and a point on it counts as inside.  ``s``, each triangle's
    :func:`orient`, may come from a caller that tests one triangle many times.
    """
    if s is None:
        s, o1, o2, o3 = orients((a, b, c), (a, b, p), (b, c, p), (c, a, p))
    else:
        o1, o2, o3 = orients((a, b, p), (b, c, p), (c, a, p))
    # Signs are -1, 0 or 1: a product of two is too, and int8 holds it.
    inside = (o1 * s >= 0) & (o2 * s >= 0) & (o3 * s >= 0) & (s != 0)
    degenerate = s == 0
    if degenerate.any():
        d = np.nonzero(degenerate)[0]
        on_line = (o1[d] == 0) & (o2[d] == 0) & (o3[d] == 0)
        lo = np.minimum(np.minimum(a[d], b[d]), c[d])
        hi = np.maximum(np.maximum(a[d], b[d]), c[d])
        within = np.all((p[d] >= lo) & (p[d] <= hi), axis=1)
        inside[d] = on_line & within
    return inside


def in_closed_triangle1(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], p: NDArray[np.float64]
) -> bool:
    """Scalar form of :func:`in_closed_triangle` for a triangle with area (a flat one holds nothing)."""
    ax, ay = a.tolist()
    bx, by = b.tolist()
    cx, cy = c.tolist()
    px, py = p.tolist()
    return in_triangle_xy(ax, ay, bx, by, cx, cy, orient_xy(ax, ay, bx, by, cx, cy), px, py)


def in_triangle_xy(
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float, s: int, px: float, py: float
) -> bool:
    """Whether ``p`` lies in the closed triangle ``(a, b, c)`` of orientation ``s``
    (its :func:`orient_xy`, computed once by a caller that tests many points)."""
    if s == 0:
        return False
    if (px == bx and py == by) or (px == ax and py == ay) or (px == cx and py == cy):
        # A vertex: on two edges, where the determinants are exactly zero and
        # the error bound would send both to the exact test.  (A processor
        # placed again where it stands lands here.)
        return True
    return (
        orient_xy(ax, ay, bx, by, px, py) * s >= 0
        and orient_xy(bx, by, cx, cy, px, py) * s >= 0
        and orient_xy(cx, cy, ax, ay, px, py) * s >= 0
    )
