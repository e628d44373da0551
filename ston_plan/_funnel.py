"""The funnel: the shortest path through a sequence of portals, a portal at a time.

Points are plain float tuples: the search runs a funnel step for every
prefix it makes, and numpy points made it four times slower.
"""

from __future__ import annotations

import math

Pt = tuple[float, float]  # points of the search are plain tuples: a funnel step is a few float ops


def _funnel(portals: list[tuple[Pt, Pt]]) -> list[Pt]:
    """The funnel over (left, right) portals, left and right as seen going through them: the
    bends of the shortest path so far.

    The same string pulling as ``ston_core.reference``'s funnel, kept apart on purpose: the search
    runs it (as :func:`_push`, a portal at a time) for every prefix, so it works on float tuples
    with plain orientation tests (numpy points made the search four times slower).  The answers
    do not rest on it: each is tightened by the core and checked exactly."""
    path = [portals[0][0]]
    state = _start(path[0])
    for portal in portals[1:]:
        state = _push(state, portal, path)
    return path


# A funnel's state once some portals are taken: its apex; its left and right chains, the shortest
# ways on from the apex to the last portal's two ends (the points after the apex, each chain's
# last the portal's end); and the path's length up to the apex.
State = tuple[Pt, tuple[Pt, ...], tuple[Pt, ...], float]


def _start(s: Pt) -> State:
    return (s, (), (), 0.0)


def _push(state: State, portal: tuple[Pt, Pt], bends: list[Pt] | None = None) -> State:
    """The funnel from ``state`` on through ``portal``; each new apex goes on ``bends`` when it
    is given.

    Each end of the portal goes on its own chain, after the points it makes needless (those its
    chain would bend round the wrong way to reach it); when it empties its chain, past the apex,
    the apex moves on along the other chain for as long as the end lies across it.  A step costs
    the points it takes off the chains, not the portals since the apex, so a search step in a long
    open channel is as cheap as one in a short one.  The orientation tests break ties as the
    reference's do: a point on the line counts as narrowing its side and as crossing the other."""
    apex, left, right, length = state
    pl, pr = portal
    ax, ay = apex
    if pr != apex and (not right or pr != right[-1]):
        px, py = pr
        n = len(right)
        while n:
            qx, qy = right[n - 2] if n > 1 else apex
            tx, ty = right[n - 1]
            if (tx - qx) * (py - qy) - (ty - qy) * (px - qx) < 0:
                break  # the chain bends right round its tip on the way to pr: it stays
            n -= 1
        if n or not right:
            # A chain that was empty (its end the apex) takes its point as the reference's does.
            right = (*right[:n], pr)
        else:
            k = 0
            while k < len(left):
                lx, ly = left[k]
                if (lx - ax) * (py - ay) - (ly - ay) * (px - ax) < 0:
                    break  # pr is right of the way on to the left chain's point: the funnel is open
                length += math.hypot(lx - ax, ly - ay)
                apex = left[k]
                ax, ay = apex
                if bends is not None:
                    bends.append(apex)
                k += 1
            left, right = left[k:], (pr,)
    if pl != apex and (not left or pl != left[-1]):
        px, py = pl
        n = len(left)
        while n:
            qx, qy = left[n - 2] if n > 1 else apex
            tx, ty = left[n - 1]
            if (tx - qx) * (py - qy) - (ty - qy) * (px - qx) > 0:
                break
            n -= 1
        if n or not left:
            left = (*left[:n], pl)
        else:
            k = 0
            while k < len(right):
                rx, ry = right[k]
                if (rx - ax) * (py - ay) - (ry - ay) * (px - ax) > 0:
                    break
                length += math.hypot(rx - ax, ry - ay)
                apex = right[k]
                ax, ay = apex
                if bends is not None:
                    bends.append(apex)
                k += 1
            left, right = (pl,), right[k:]
    return (apex, left, right, length)


def _chain_length(apex: Pt, chain: tuple[Pt, ...] | list[Pt]) -> float:
    """The length of the way from ``apex`` along ``chain`` to its end (a funnel's chain, or a
    path after its first point)."""
    x, y = apex
    total = 0.0
    for px, py in chain:
        total += math.hypot(px - x, py - y)
        x, y = px, py
    return total


def _to_segment(a: Pt, p: Pt, q: Pt) -> float:
    """The distance from ``a`` to the segment ``pq``."""
    dx, dy = q[0] - p[0], q[1] - p[1]
    u = ((a[0] - p[0]) * dx + (a[1] - p[1]) * dy) / max(dx * dx + dy * dy, 1e-300)
    u = min(1.0, max(0.0, u))
    return math.hypot(p[0] + u * dx - a[0], p[1] + u * dy - a[1])


def _via_segment(a: Pt, p: Pt, q: Pt, g: Pt) -> float:
    """min over x on segment pq of |a x| + |x g|: straight to g when the segment is crossed on the
    way (or on the way to g's mirror image, for g on a's side), else by the nearer end."""
    dx, dy = q[0] - p[0], q[1] - p[1]
    nx, ny = -dy, dx
    side_a = (a[0] - p[0]) * nx + (a[1] - p[1]) * ny
    side_g = (g[0] - p[0]) * nx + (g[1] - p[1]) * ny
    if side_a * side_g <= 0:
        tx, ty = g
    else:
        k = 2 * side_g / (nx * nx + ny * ny)
        tx, ty = g[0] - k * nx, g[1] - k * ny
    denom = (tx - a[0]) * nx + (ty - a[1]) * ny
    if abs(denom) > 1e-300:
        t = ((p[0] - a[0]) * nx + (p[1] - a[1]) * ny) / denom
        x, y = a[0] + t * (tx - a[0]), a[1] + t * (ty - a[1])
        u = ((x - p[0]) * dx + (y - p[1]) * dy) / max(dx * dx + dy * dy, 1e-300)
        if 0.0 <= u <= 1.0:
            return math.hypot(tx - a[0], ty - a[1])
    return min(
        math.hypot(p[0] - a[0], p[1] - a[1]) + math.hypot(g[0] - p[0], g[1] - p[1]),
        math.hypot(q[0] - a[0], q[1] - a[1]) + math.hypot(g[0] - q[0], g[1] - q[1]),
    )
