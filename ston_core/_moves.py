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
from ._predicates import in_closed_triangle, in_closed_triangle1, orient1

Move = tuple[NDArray[np.float64], NDArray[np.intp]]

_HALVINGS = 40
_LONG_ARC = 512  # placements between limit checks on a long arc
_SCALAR = 24  # below this many points a Python loop of scalar predicates beats numpy's overhead


def facing_arc(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], S: NDArray[np.float64], side: int
) -> list[int]:
    """Indices into ``S`` of the strictly convex arc of ``conv({a, c} | S)`` facing ``b``.

    ``side`` is ``orient(a, c, b)``.  The arc runs from ``a`` to ``c``.
    """
    cand = cull_interior(S, extra=np.vstack([a, c]), directions=16, below=33)
    P = np.vstack([a[None], c[None], S[cand]])
    H = monotone_chain(P)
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


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64] | None:
    n = math.hypot(float(v[0]), float(v[1]))
    if n == 0.0 or not math.isfinite(n):
        return None
    return v / n


def _place(
    v: NDArray[np.float64],
    prev: NDArray[np.float64],
    nxt: NDArray[np.float64],
    side: int,
    standoff: float,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
) -> NDArray[np.float64] | None:
    """A point just outside hull vertex ``v``, strictly inside its wedge and in triangle abc."""
    d1 = _unit(v - prev)
    d2 = _unit(v - nxt)
    if d1 is None or d2 is None:
        return None
    u = _unit(d1 + d2)
    if u is None:
        w = nxt - prev
        u = _unit(np.array([-w[1], w[0]]) * side)
        if u is None:
            return None
    return _step_out(
        v,
        u,
        min(standoff, 0.25 * math.dist(v, prev), 0.25 * math.dist(v, nxt)),
        lambda q: (
            orient1(prev, v, q) == side and orient1(v, nxt, q) == side and in_closed_triangle1(a, b, c, q)
        ),
    )


def _step_out(
    v: NDArray[np.float64], u: NDArray[np.float64], delta: float, ok: Callable[[NDArray[np.float64]], bool]
) -> NDArray[np.float64] | None:
    """The first of ``v + delta u``, ``v + delta u / 2``, ... that is ``ok``: the
    standoff halved until floating point places the point where it must be."""
    for _ in range(_HALVINGS):
        q = v + delta * u
        if ok(q):
            return q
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
    side = orient1(a, c, b)
    if side == 0:
        # a, b and c collinear: by the invariant no obstacle touches a-b-c, so
        # S is empty and this is never reached; keeping b is the safe answer.
        return None
    arc = facing_arc(a, b, c, S, side)
    if not arc:
        # Every obstacle lies on the base a-c: one processor just off the
        # middle one keeps them all on the far side.
        e = c - a
        t = (S - a) @ e
        mid = int(np.argsort(t)[len(t) // 2])
        m = S[mid]
        nrm = _unit(np.array([-e[1], e[0]]) * side)
        if nrm is None:
            return None
        q = _step_out(
            m,
            nrm,
            min(standoff, 0.25 * math.dist(m, a), 0.25 * math.dist(m, c)),
            lambda q: orient1(a, c, q) == side and in_closed_triangle1(a, b, c, q),
        )
        if q is None or math.dist(a, q) + math.dist(q, c) > math.dist(a, b) + math.dist(b, c):
            return None
        return q[None], np.array([S_ids[mid]], dtype=np.intp)
    verts = S[arc]
    chain = np.vstack([a[None], verts, c[None]])
    out = np.empty_like(verts)
    for j in range(len(arc)):
        if expired is not None and j % _LONG_ARC == _LONG_ARC - 1 and expired():
            return None
        q = _place(chain[j + 1], chain[j], chain[j + 2], side, standoff, a, b, c)
        if q is None:
            return None
        out[j] = q
    old = math.dist(a, b) + math.dist(b, c)
    if polyline_length(np.vstack([a, out, c])) > old:
        return None
    keep = _needed(a, out, c, S, count, expired)
    if keep is None:
        return None
    return out[keep], S_ids[np.asarray(arc, dtype=np.intp)[keep]]


def _needed(
    a: NDArray[np.float64],
    out: NDArray[np.float64],
    c: NDArray[np.float64],
    S: NDArray[np.float64],
    count: Count | None = None,
    expired: Callable[[], bool] | None = None,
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
    one index query, not one scan of ``S`` per processor.
    """
    n = len(out)
    if count is not None and len(S) > _SCALAR:
        prev_all = np.vstack([a[None], out[:-1]])
        next_all = np.vstack([out[1:], c[None]])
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


def _any_in_triangle(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], S: NDArray[np.float64]
) -> bool:
    """Whether any of ``S`` lies in the closed triangle ``(a, b, c)``, as :func:`in_closed_triangle` says."""
    if len(S) <= _SCALAR:
        if orient1(a, b, c) != 0:
            return any(in_closed_triangle1(a, b, c, p) for p in S)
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
    target: Move | None
    if orient1(a, c, p) == side:
        # The usual case: p is strictly on b's side of the base, so it alone is
        # the facing arc and replace() reduces to one placement.
        q0 = _place(p, a, c, side, standoff, a, b, c)
        ok = q0 is not None and math.dist(a, q0) + math.dist(q0, c) <= math.dist(a, b) + math.dist(b, c)
        target = (q0[None], np.array([p_id], dtype=np.intp)) if ok and q0 is not None else None
    else:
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
