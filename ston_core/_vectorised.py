"""The moves of :mod:`._moves` for all the processors of a pass at once.

Numpy's cost per call is most of the cost of a move on a short arc, so the
steps that do not depend on one another across processors are taken for all
of them together: the placements at the arc's vertices with the first
standoff, the length check and the test that every new processor's triangle
holds its obstacle.  The facing arcs themselves are still found one
processor at a time (:func:`._moves.facing_arc`).  The checks are the exact
ones of the scalar moves; whatever they do not settle (a placement that
needs a smaller standoff, a long arc, an arc along the base) is left to
:func:`._moves.replace`, so each processor gets the move it would get alone.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._moves import _LONG_ARC, Count, Move, _needed, facing_arc
from ._predicates import in_closed_triangle, orient, orients
from ._types import CHECK_EVERY, Limit

Rows = NDArray[np.float64]


def _place_all(
    v: Rows, prev: Rows, nxt: Rows, side: NDArray[np.int8], a: Rows, b: Rows, c: Rows, standoff: float
) -> tuple[NDArray[np.bool_], Rows]:
    """:func:`._moves._place` with its first standoff, for each hull vertex ``v``
    between ``prev`` and ``nxt`` in the triangle ``(a, b, c)`` whose base a-c
    has b on ``side``.

    Returns ``(placed, q)``: ``q`` is strictly inside its wedge and in the
    closed triangle where ``placed``; elsewhere it is only a finite stand-in.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        e1, e2 = v - prev, v - nxt
        n1, n2 = np.hypot(*e1.T), np.hypot(*e2.T)
        d = e1 / n1[:, None] + e2 / n2[:, None]
        nu = np.hypot(*d.T)
        delta = np.minimum(np.minimum(standoff, 0.25 * n1), 0.25 * n2)
        q = v + delta[:, None] * (d / nu[:, None])
    # n1 or n2 zero makes nu NaN; q's two coordinates are finite when their sum is.
    tried = (side != 0) & (nu > 0) & np.isfinite(nu + n1 + n2) & np.isfinite(q[:, 0] + q[:, 1])
    q = np.where(tried[:, None], q, v)
    # In the wedge, and in the closed triangle (a, b, c), whose orientation is -side.
    w1, w2, t1, t2, t3 = orients((prev, v, q), (v, nxt, q), (a, b, q), (b, c, q), (c, a, q))
    placed = tried & (w1 == side) & (w2 == side) & (t1 != side) & (t2 != side) & (t3 != side)
    return placed, q


def _bend(a: Rows, b: Rows, c: Rows) -> NDArray[np.float64]:
    """Length of each string a-b-c, which a move must not exceed."""
    return np.hypot(*(a - b).T) + np.hypot(*(b - c).T)


def around_apex(
    a: Rows, b: Rows, c: Rows, tri: NDArray[np.intp], S: Rows, standoff: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], Rows, NDArray[np.intp], NDArray[np.bool_]]:
    """:func:`._moves.replace` where one obstacle is the whole facing arc:
    processor ``b[j]``, between ``a[j]`` and ``c[j]``, sees the obstacles
    ``S[tri == j]`` (``tri`` sorted, every row present).

    The arc is the single apex ``p`` when every other obstacle lies in the
    closed triangle ``(a, p, c)``; the apex tried is the obstacle farthest
    from the base on b's side, in floating point, and the containment is
    decided exactly.

    Returns ``(decided, moves, q, apex, maybe)``.  Where ``decided``, the
    move is settled: ``b[j]`` goes to ``q[j]``, holding ``S[apex[j]]``, if
    ``moves[j]``, and stays otherwise.  On a string that has settled nearly
    every processor wraps one obstacle, and this is the whole sweep.
    ``maybe`` marks the obstacles that can be on a facing arc at all: the
    others lie in the closed triangle of the base and an apex, and are not
    strictly convex vertices of the hull.
    """
    n = len(a)
    e = c - a
    at, ct = a[tri], c[tri]
    side = orient(a, c, b)
    height = side[tri] * (e[tri, 0] * (S[:, 1] - at[:, 1]) - e[tri, 1] * (S[:, 0] - at[:, 0]))
    starts = np.searchsorted(tri, np.arange(n))
    apex = np.lexsort((-height, tri))[starts]
    p = S[apex]
    pt = p[tri]
    placed, q = _place_all(p, a, c, side, a, b, c, standoff)
    # The apex strictly on b's side of the base, and every obstacle in the
    # closed triangle (a, p, c), of orientation -side once it is, and at
    # neither end of the base.
    o_p, h1, h2, h3 = orients((a, c, p), (at, pt, S), (pt, ct, S), (ct, at, S))
    st = side[tri]
    hull = (h1 != st) & (h2 != st) & (h3 != st)
    hull &= ((S[:, 0] != at[:, 0]) | (S[:, 1] != at[:, 1])) & ((S[:, 0] != ct[:, 0]) | (S[:, 1] != ct[:, 1]))
    hull &= (o_p == side)[tri]
    placed &= (o_p == side) & np.logical_and.reduceat(hull, starts)
    with np.errstate(over="ignore", invalid="ignore"):
        no_longer = np.hypot(*(a - q).T) + np.hypot(*(q - c).T) <= _bend(a, b, c)
    maybe = ~hull
    maybe[apex] = True
    return placed, placed & no_longer, q, apex, maybe


def replace_each(
    a: Rows,
    b: Rows,
    c: Rows,
    tri: NDArray[np.intp],
    S: Rows,
    ids: NDArray[np.intp],
    standoff: float,
    count: Count | None = None,
    maybe: NDArray[np.bool_] | None = None,
    expired: Limit | None = None,
) -> dict[int, Move | None]:
    """:func:`._moves.replace` for processors ``b[j]`` between ``a[j]`` and
    ``c[j]``, each seeing the obstacles ``S[tri == j]`` (numbered ``ids``;
    ``tri`` sorted), with the arcs placed all at once.  Only the obstacles
    ``maybe`` marks are looked at for the arcs (all of them without it).
    ``expired()`` is polled while the arcs are found, one processor at a
    time: once it is true, only the processors looked at so far are settled.

    Returns the move of each processor it settles (None: ``b[j]`` stays);
    the others are for :func:`._moves.replace`.
    """
    n = len(a)
    bounds = np.searchsorted(tri, np.arange(n + 1)).tolist()
    side = orient(a, c, b)
    rows: list[int] = []
    arcs: list[NDArray[np.intp]] = []
    for j, sj in enumerate(side.tolist()):
        if expired is not None and j % CHECK_EVERY == CHECK_EVERY - 1 and expired():
            break
        lo, hi = bounds[j], bounds[j + 1]
        if sj == 0 or hi - lo < 2:
            continue  # a flat triangle, or one obstacle: replace's own short cuts
        on = np.arange(lo, hi) if maybe is None else lo + np.flatnonzero(maybe[lo:hi])
        arc = facing_arc(a[j], b[j], c[j], S[on], sj)
        if 0 < len(arc) <= _LONG_ARC:
            rows.append(j)
            arcs.append(on[arc])
    if not rows:
        return {}
    r = np.asarray(rows, dtype=np.intp)
    m = np.fromiter((len(x) for x in arcs), dtype=np.intp, count=len(arcs))
    at = np.concatenate(arcs)
    V = S[at]
    first = np.cumsum(m) - m
    last = first + m - 1
    rr = np.repeat(r, m)
    prev, nxt = np.roll(V, 1, axis=0), np.roll(V, -1, axis=0)
    prev[first], nxt[last] = a[r], c[r]
    placed, q = _place_all(V, prev, nxt, side[rr], a[rr], b[rr], c[rr], standoff)
    # The new string a, q..., c: its length, and each triangle holding its obstacle.
    qp, qn = np.roll(q, 1, axis=0), np.roll(q, -1, axis=0)
    qp[first], qn[last] = a[r], c[r]
    with np.errstate(over="ignore", invalid="ignore"):
        length = np.add.reduceat(np.hypot(*(q - qp).T), first) + np.hypot(*(c[r] - q[last]).T)
    ok = np.logical_and.reduceat(placed, first)
    short = length <= _bend(a[r], b[r], c[r])
    holds = np.logical_and.reduceat(in_closed_triangle(qp, q, qn, V), first) | (m == 1)
    out: dict[int, Move | None] = {}
    for k in np.nonzero(ok)[0].tolist():
        j = rows[k]
        if not short[k]:
            out[j] = None
            continue
        sl = slice(first[k], first[k] + m[k])
        new, held = q[sl], ids[at[sl]]
        if not holds[k]:
            lo, hi = bounds[j], bounds[j + 1]
            keep = _needed(a[j], new, c[j], S[lo:hi], count)
            assert keep is not None  # no limit to strike
            new, held = new[keep], held[keep]
        out[j] = (new, held)
    return out


class Settled(NamedTuple):
    """What :func:`settle` decided for the processors of a pass."""

    rows: NDArray[np.intp]  # processors moved to one point each
    points: Rows  # where they went
    holds: NDArray[np.intp]  # the obstacle each holds now
    moves: dict[int, Move | None]  # the moves of more processors (None: the processor stays)
    left: NDArray[np.intp]  # processors still to look at, those of ``moves`` among them


def settle(
    a: Rows,
    b: Rows,
    c: Rows,
    rows: NDArray[np.intp],
    counts: NDArray[np.intp],
    obs: NDArray[np.intp],
    S: Rows,
    standoff: float,
    count: Count | None = None,
    expired: Limit | None = None,
) -> Settled:
    """The moves of processors ``rows`` of a pass, as far as they can be made at once.

    Processor ``i`` lies between ``a[i]`` and ``c[i]`` and sees
    ``counts[i]`` obstacles, the next ones numbered in ``obs`` (``S`` holds
    their points, pair by pair).  Those
    whose facing arc is one obstacle are placed together, then the arcs of
    those whose arc may hold several (:func:`replace_each`).
    """
    sub = np.repeat(np.arange(len(rows)), counts[rows])
    decided, moves, q, apex, maybe = around_apex(a[rows], b[rows], c[rows], sub, S, standoff)
    settled: dict[int, Move | None] = {}
    # Those left whose arc may hold several obstacles (the arc of one, the
    # apex, was just tried).
    multi = ~decided & (np.bincount(sub[maybe], minlength=len(rows)) >= 2)
    if np.count_nonzero(multi) >= 2:
        pair = np.repeat(multi, counts[rows])
        many = rows[multi]
        sub = np.repeat(np.arange(len(many)), counts[many])
        each = replace_each(
            a[many], b[many], c[many], sub, S[pair], obs[pair], standoff, count, maybe[pair], expired
        )
        settled = {int(many[k]): mv for k, mv in each.items()}
    return Settled(rows[moves], q[moves], obs[apex[moves]], settled, rows[~decided])
