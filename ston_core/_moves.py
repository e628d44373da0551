"""The local moves of one processor, each checked with exact predicates.

For processor ``b`` between neighbours ``a`` and ``c`` with obstacles ``S`` in
the closed triangle ``(a, b, c)``, the string ``a-b-c`` may be replaced by any
path from ``a`` to ``c`` that stays in the triangle and keeps every obstacle
of ``S`` on the far side.  The shortest such path is the arc of
``conv({a, c} | S)`` that faces ``b`` (the hull of the obstacles on ``b``'s
side, sec. 4 of the paper).  New processors go just outside each strictly
convex vertex of that arc, inside the wedge bounded by the extensions of the
two adjacent hull edges (Appendix, Theorem 3), so no segment of the new string
meets the hull.  Every placement is verified with exact orientation tests
before it is accepted; if floating point cannot place a point in its wedge the
standoff is halved, and if that fails too the processor stays where it is,
which is always safe.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ._geometry import cull_interior, monotone_chain, polyline_length
from ._predicates import ERRBOUND, in_closed_triangle, in_closed_triangle1, in_triangle_xy, orient1, orient_xy

Move = tuple[NDArray[np.float64], NDArray[np.intp]]

_HALVINGS = 40
_LONG_ARC = 512  # placements between limit checks on a long arc
_SCALAR = 24  # below this many points a Python loop of scalar predicates beats numpy's overhead
_PAIRS = 4096  # up to this many (triangle, obstacle) pairs, testing them all beats an index query
_CULL = 64  # from this many obstacles the Akl-Toussaint throw-away pays for itself


def facing_arc(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], S: NDArray[np.float64], side: int
) -> list[int]:
    """Indices into ``S`` of the strictly convex arc of ``conv({a, c} | S)`` facing ``b``.

    ``side`` is ``orient(a, c, b)``.  The arc runs from ``a`` to ``c``.
    """
    if len(S) >= _CULL:
        cand = cull_interior(S, extra=np.vstack([a, c]), directions=16, below=_CULL)
    elif len(S) > 8:
        cand = _beyond_apex(a, c, S, side)
    else:
        cand = np.arange(len(S))
    H = monotone_chain([a.tolist(), c.tolist(), *S[cand].tolist()])
    if 0 not in H or 1 not in H:
        return []
    ia, ic = H.index(0), H.index(1)
    step = -1 if side > 0 else 1
    arc: list[int] = []
    i = ia
    n = len(H)
    while True:
        i = (i + step) % n
        if H[i] == 1 or i == ic:
            break
        arc.append(int(cand[H[i] - 2]))
    return arc


def _unit(x: float, y: float) -> tuple[float, float] | None:
    n = math.hypot(x, y)
    if n == 0.0 or not math.isfinite(n):
        return None
    return x / n, y / n


def _beyond_apex(
    a: NDArray[np.float64], c: NDArray[np.float64], S: NDArray[np.float64], side: int
) -> NDArray[np.intp]:
    """Indices of ``S`` not certainly inside the triangle of the base a-c and the
    obstacle farthest from it: only those can be on the facing arc.

    The farthest one is found in floating point and may not be the farthest,
    but it is one of ``S``, so whatever its triangle holds strictly is inside
    the hull.  Strictly inside is decided by the plain determinants with
    Shewchuk's error bound; a point they cannot decide is kept.  Scalar code:
    below ``_CULL`` points it beats numpy's overhead.
    """
    (ax, ay), (cx, cy) = a.tolist(), c.tolist()
    xy = S.tolist()
    ex, ey = cx - ax, cy - ay
    far = [side * (ex * (y - ay) - ey * (x - ax)) for x, y in xy]
    mx, my = xy[far.index(max(far))]
    e1x, e1y, e2x, e2y = mx - ax, my - ay, cx - mx, cy - my
    keep = []
    for i, (px, py) in enumerate(xy):
        # Strictly right of a->m and of m->c (for side +1): inside the triangle.
        left, right = e1x * (py - ay), e1y * (px - ax)
        if (right - left) * side > ERRBOUND * (abs(left) + abs(right)):
            left, right = e2x * (py - my), e2y * (px - mx)
            if (right - left) * side > ERRBOUND * (abs(left) + abs(right)):
                continue
        keep.append(i)
    return np.asarray(keep, dtype=np.intp)


Tri = tuple[float, float, float, float, float, float, int]  # (ax, ay, bx, by, cx, cy, orient(a, b, c))


def _bend_length(tri: Tri) -> float:
    """Length of the string a-b-c of ``tri``, the one a move must not exceed."""
    ax, ay, bx, by, cx, cy, _ = tri
    return math.hypot(ax - bx, ay - by) + math.hypot(bx - cx, by - cy)


def _no_longer(q: tuple[float, float], tri: Tri) -> bool:
    """Whether a-q-c is no longer than a-b-c, ``tri`` being (a, b, c)."""
    ax, ay, _, _, cx, cy, _ = tri
    qx, qy = q
    return math.hypot(ax - qx, ay - qy) + math.hypot(qx - cx, qy - cy) <= _bend_length(tri)


def _tri(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]) -> Tri:
    """Triangle ``(a, b, c)`` as floats with its orientation, computed once for all its placements."""
    (ax, ay), (bx, by), (cx, cy) = a.tolist(), b.tolist(), c.tolist()
    return ax, ay, bx, by, cx, cy, orient_xy(ax, ay, bx, by, cx, cy)


def _place(
    v: list[float], prev: list[float], nxt: list[float], side: int, standoff: float, tri: Tri
) -> tuple[float, float] | None:
    """A point just outside hull vertex ``v``, strictly inside its wedge and in triangle ``tri``."""
    (vx, vy), (px, py), (nx, ny) = v, prev, nxt
    d1 = _unit(vx - px, vy - py)
    d2 = _unit(vx - nx, vy - ny)
    if d1 is None or d2 is None:
        return None
    u = _unit(d1[0] + d2[0], d1[1] + d2[1])
    if u is None:
        u = _unit(-(ny - py) * side, (nx - px) * side)
        if u is None:
            return None
    ax, ay, bx, by, cx, cy, s = tri

    def ok(qx: float, qy: float) -> bool:
        return (
            orient_xy(px, py, vx, vy, qx, qy) == side
            and orient_xy(vx, vy, nx, ny, qx, qy) == side
            and in_triangle_xy(ax, ay, bx, by, cx, cy, s, qx, qy)
        )

    delta = min(standoff, 0.25 * math.hypot(vx - px, vy - py), 0.25 * math.hypot(vx - nx, vy - ny))
    return _step_out(vx, vy, u, delta, ok)


def _step_out(
    vx: float, vy: float, u: tuple[float, float], delta: float, ok: Callable[[float, float], bool]
) -> tuple[float, float] | None:
    """The first of ``v + delta u``, ``v + delta u / 2``, ... that is ``ok``: the
    standoff halved until floating point places the point where it must be."""
    ux, uy = u
    for _ in range(_HALVINGS):
        qx, qy = vx + delta * ux, vy + delta * uy
        if ok(qx, qy):
            return qx, qy
        delta *= 0.5
    return None


Count = Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]], NDArray[np.intp]]


def replace(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    S: NDArray[np.float64],
    S_ids: NDArray[np.intp],
    standoff: float,
    count: Count | None = None,
    expired: Callable[[], bool] | None = None,
) -> Move | None:
    """Processors replacing ``b`` around the obstacles ``S``, or None to keep ``b``.

    ``count(A, B, C)`` gives how many obstacles lie in each closed triangle
    (an index query); without it the triangles are tested against ``S``.
    ``expired()`` is polled while a long arc is placed: when it turns true
    the move is given up and ``b`` stays, which is always safe.
    """
    tri = _tri(a, b, c)
    ax, ay, bx, by, cx, cy, s = tri
    side = orient_xy(ax, ay, cx, cy, bx, by)
    if side == 0:
        # a, b and c collinear: by the invariant no obstacle touches a-b-c, so
        # S is empty and this is never reached; keeping b is the safe answer.
        return None
    if len(S) == 1 and orient1(a, c, S[0]) == side:
        # The usual case: one obstacle strictly on b's side of the base is the
        # whole facing arc, and one placement is the whole move.
        return _around_one(S[0], int(S_ids[0]), side, standoff, tri)
    arc = facing_arc(a, b, c, S, side)
    if not arc:
        # Every obstacle lies on the base a-c: one processor just off the
        # middle one keeps them all on the far side.
        e = c - a
        t = (S - a) @ e
        mid = int(np.argsort(t)[len(t) // 2])
        m = S[mid]
        nrm = _unit(-float(e[1]) * side, float(e[0]) * side)
        if nrm is None:
            return None
        q = _step_out(
            float(m[0]),
            float(m[1]),
            nrm,
            min(standoff, 0.25 * math.dist(m, a), 0.25 * math.dist(m, c)),
            lambda qx, qy: (
                orient_xy(ax, ay, cx, cy, qx, qy) == side
                and in_triangle_xy(ax, ay, bx, by, cx, cy, s, qx, qy)
            ),
        )
        if q is None or not _no_longer(q, tri):
            return None
        return np.array([q]), np.array([S_ids[mid]], dtype=np.intp)
    verts = S[arc]
    chain = [[ax, ay], *verts.tolist(), [cx, cy]]
    out = np.empty_like(verts)
    for j in range(len(arc)):
        if expired is not None and j % _LONG_ARC == _LONG_ARC - 1 and expired():
            return None
        q = _place(chain[j + 1], chain[j], chain[j + 2], side, standoff, tri)
        if q is None:
            return None
        out[j] = q
    if polyline_length(np.vstack([a, out, c])) > _bend_length(tri):
        return None
    keep = _needed(a, out, c, S, count, expired, verts)
    if keep is None:
        return None
    return out[keep], S_ids[np.asarray(arc, dtype=np.intp)[keep]]


def _around_one(p: NDArray[np.float64], p_id: int, side: int, standoff: float, tri: Tri) -> Move | None:
    """``b`` of ``tri`` replaced by one processor just outside ``p``, strictly on
    b's side of the base a-c, when that does not lengthen a-b-c."""
    q = _place(p.tolist(), [tri[0], tri[1]], [tri[4], tri[5]], side, standoff, tri)
    if q is None or not _no_longer(q, tri):
        return None
    return np.array([q]), np.array([p_id], dtype=np.intp)


def _needed(
    a: NDArray[np.float64],
    out: NDArray[np.float64],
    c: NDArray[np.float64],
    S: NDArray[np.float64],
    count: Count | None = None,
    expired: Callable[[], bool] | None = None,
    verts: NDArray[np.float64] | None = None,
) -> NDArray[np.intp] | None:
    """Indices of the placed processors the new string needs.

    At a hull vertex that is barely convex, the placed processor can land on
    the near side of the chord between its new neighbours, so its own
    triangle holds no obstacle and the next sweep would retire it, and the
    one after would place it again: churn that never settles.  Such a
    processor is dropped at once.  Its triangle lies inside ``(a, b, c)``, so
    only ``S`` can be in it, and an empty one is swept by no obstacle: the
    homotopy class is kept and the string only gets shorter.  At least one
    processor stays.

    All triangles are first counted at once, as if every processor stayed;
    usually they do, and a long arc (the hull of a circle of points) costs
    one index query, not one scan of ``S`` per processor.  ``verts[j]``, the
    obstacle processor ``j`` was placed at, is tried first: a triangle that
    holds it holds an obstacle, whatever else it holds.
    """
    n = len(out)
    own = verts is not None and 1 < n <= _LONG_ARC
    wide = len(S) > _SCALAR and (count is not None or n * len(S) <= _PAIRS)
    if own or wide:  # the new string's triangles, all at once
        prev_all = np.vstack([a[None], out[:-1]])
        next_all = np.vstack([out[1:], c[None]])
    if own and verts is not None and _hold_their_own(prev_all, out, next_all, verts):
        return np.arange(n, dtype=np.intp)
    if wide:
        if n * len(S) <= _PAIRS:
            # A short arc: every triangle against every obstacle of S, in one
            # vectorised test, costs less than an index query.
            k = len(S)
            hit = in_closed_triangle(
                np.repeat(prev_all, k, 0), np.repeat(out, k, 0), np.repeat(next_all, k, 0), np.tile(S, (n, 1))
            )
            full = bool(hit.reshape(n, k).any(axis=1).all())
        else:
            assert count is not None
            full = True
            for lo in range(0, n, _LONG_ARC):  # in chunks, with the limit between them
                if lo and expired is not None and expired():
                    return None
                hi = lo + _LONG_ARC
                full &= bool(np.all(count(prev_all[lo:hi], out[lo:hi], next_all[lo:hi]) > 0))
        if full:
            return np.arange(n, dtype=np.intp)
    keep: list[int] = []
    prev = a
    for j in range(n):
        nxt = out[j + 1] if j + 1 < n else c
        q = out[j]
        if count is not None and len(S) > _SCALAR:
            holds = bool(count(prev[None], q[None], nxt[None])[0] > 0)
        else:
            holds = _any_in_triangle(prev, q, nxt, S)
        if (j == n - 1 and not keep) or holds:
            keep.append(j)
            prev = q
    return np.asarray(keep, dtype=np.intp)


def _hold_their_own(
    A: NDArray[np.float64], B: NDArray[np.float64], C: NDArray[np.float64], V: NDArray[np.float64]
) -> bool:
    """Whether every closed triangle ``(A[j], B[j], C[j])`` holds ``V[j]`` (at most
    ``_LONG_ARC`` of them: a long arc is counted in chunks, with the limit between)."""
    if len(A) > _SCALAR:
        return bool(np.all(in_closed_triangle(A, B, C, V)))
    rows = zip(A.tolist(), B.tolist(), C.tolist(), V.tolist(), strict=True)
    for (ax, ay), (bx, by), (cx, cy), (vx, vy) in rows:
        s = orient_xy(ax, ay, bx, by, cx, cy)
        if not in_triangle_xy(ax, ay, bx, by, cx, cy, s, vx, vy):
            return False
    return True


def _any_in_triangle(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], S: NDArray[np.float64]
) -> bool:
    """Whether any of ``S`` lies in the closed triangle ``(a, b, c)``, as :func:`in_closed_triangle` says."""
    if len(S) <= _SCALAR:
        (ax, ay), (bx, by), (cx, cy) = a.tolist(), b.tolist(), c.tolist()
        s = orient_xy(ax, ay, bx, by, cx, cy)
        if s != 0:
            return any(in_triangle_xy(ax, ay, bx, by, cx, cy, s, px, py) for px, py in S.tolist())
        # A flat triangle is the segment spanning its vertices.
        lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
        return any(
            orient1(a, b, p) == 0
            and orient1(b, c, p) == 0
            and orient1(c, a, p) == 0
            and bool(np.all((p >= lo) & (p <= hi)))
            for p in S
        )
    k = len(S)
    hit = in_closed_triangle(np.repeat(a[None], k, 0), np.repeat(b[None], k, 0), np.repeat(c[None], k, 0), S)
    return bool(hit.any())


def pull(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    p: NDArray[np.float64],
    p_id: int,
    alpha: float,
    standoff: float,
) -> Move | None:
    """The paper's eq. 4 toward the single obstacle ``p``, stopping at the standoff."""
    side = orient1(a, c, b)
    if side == 0:
        return None
    target = replace(a, b, c, p[None], np.array([p_id], dtype=np.intp), standoff)
    nb = b + alpha * (p - b)
    if target is not None:
        q = target[0][0]
        if math.dist(nb, p) <= math.dist(q, p):
            return target
    s = orient1(a, nb, c)
    inside = in_closed_triangle1(a, b, c, nb)
    if inside and s != 0 and orient1(a, nb, p) == s and orient1(nb, c, p) == s and orient1(c, a, p) * s >= 0:
        if math.dist(a, nb) + math.dist(nb, c) <= math.dist(a, b) + math.dist(b, c):
            return nb[None], np.array([-1], dtype=np.intp)
    return target
