"""The shortest path on a mesh by intervals (Polyanya's search: Cui, Harabor and Grastien, 2017).

A search node is a *root* (the start, or an obstacle's corner where the
path last bent) and an *interval* of one side of a triangle, every point
of which the root sees straight through the triangles behind it; the node
enters the triangle beyond that side.  Expanding it projects the interval
from the root across the triangle onto its two far sides:

- the parts the root sees (*observable*) keep the root;
- where an end of the interval is an obstacle's corner with more than a
  half-turn of free ground round it, the parts of the far sides behind that
  corner, out of the root's sight, get the corner as their root
  (*non-observable*), at the root's length plus the way to the corner.

A node is valued by its root's length plus the shortest way from the root
through the interval to the goal (the goal mirrored across the interval's
line when it lies on the root's side), a lower bound of every path through
it; the first time the goal comes off the queue its path is the shortest.
Two prunings keep the shortest path's nodes and drop others:

- a node whose root was reached by a shorter way goes (root-level pruning):
  every path through it can bend at that root after the shorter way instead;
- a node farther from its whole interval than the shortest ways found to
  the side's two ends, and on along the side, go to any point of it (the
  channel search's pruning of a prefix the long way to its edge).

Roots are *wedges* (:class:`~._mesh.Wedges`), not vertices: where two
obstacles touch at a point, a way to it from one side goes on from that side
only, and each side's wedge keeps its own shortest length.

A root on the side a node enters by (a corner the path bends round, seen
from the triangles about it; or a start on a side) sees the whole triangle
beyond, which is convex: both far sides are observable, and the one that
meets the corner carries the fan on round it, to the next wall.

Unlike the channel search (:mod:`._search`), a node is one interval, not
the channel that led to it.  On a corridor's mesh it finds the same length
about twice as fast (it expands more nodes, each cheaper); across a city of
10^5 footprints both run out of budget, which is why a layer's mesh is
searched over its tangent graph (:mod:`._graph`) instead.  The graph uses
this search too, with no bends, to sweep what a point sees (``turn=False``),
and, where walking the graph's path through the mesh loses its way, to hand
the path on as a channel: let into the triangles the path touches alone
(``allowed``), the triangles the nodes entered from the start to the goal
are a channel whose funnel is the path.

The search runs compiled (numba) in :func:`run`, which goes on from where
it stopped until it must hand over: its arrays are full (``GROW``), it is
time to ask whether to stop (``ASK``), the goal came off the queue
(``FOUND``), the queue ran dry (``DONE``), or the budget ran out
(``BUDGET``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kernel import _heap_pop, _to_segment, _via_segment, heap_push

DONE, FOUND, GROW, ASK, BUDGET = range(5)
# The counters (an int64 array).
C_NODES, C_HEAP, C_COUNTER, C_EXPANDED, C_BUDGET, C_OUT, C_PENDING, C_START_ROOT, C_START_TRI = range(9)
N_COUNTERS = 9
# A node's int fields: its root (a wedge id; the start's own id past them when it is on no corner),
# the triangle it enters, the side it enters by (-1: the start's own triangle), its parent.
I_ROOT, I_TRI, I_SIDE, I_PARENT = range(4)
# Its float fields: the length to its root, then its interval's left and right ends, as seen from
# the root looking into the triangle.
F_G, F_LX, F_LY, F_RX, F_RY = range(5)
ROOM = 8  # nodes (and queue entries) one expansion adds at most: two far sides, three roots, a goal


@njit(cache=True, inline="always")
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@njit(cache=True)
def _clip(ux, uy, vx, vy, c0, c1, keep_negative, lo, hi):
    """Narrow the parameters [lo, hi] of the segment u -> v to where a value linear along it (c0 at
    u, c1 at v) is <= 0 (``keep_negative``) or >= 0."""
    if not keep_negative:
        c0, c1 = -c0, -c1
    if c0 <= 0.0 and c1 <= 0.0:
        return lo, hi
    if c0 > 0.0 and c1 > 0.0:
        return 1.0, 0.0
    t = c0 / (c0 - c1)
    if c0 > 0.0:
        return max(lo, t), hi
    return lo, min(hi, t)


@njit(cache=True)
def _add(ni, nf, hf, hc, hn, hd, cnt, known, root, g, rx, ry, tri, side, parent, u, v, ux, uy, vx, vy, lo, hi,
         gx, gy, tie):  # fmt: skip
    """A node entering ``tri`` by ``side`` over the part [lo, hi] of the segment u -> v (a far
    side of its parent's triangle, u its first corner there; ``u`` and ``v`` are the two corners'
    wedges, their coordinates ``ux`` ... ``vy``), when that part has a length.  The
    start's root never enters the start's triangle again (its fan round a start on a vertex
    would go round and round)."""
    if not hi > lo or (root == cnt[C_START_ROOT] and tri == cnt[C_START_TRI]):
        return
    # The ends exactly at the corners where the part reaches them: an end at a corner is tested
    # against the corner's own coordinates when the node is expanded.
    ax, ay = (ux, uy) if lo == 0.0 else (ux + lo * (vx - ux), uy + lo * (vy - uy))
    bx, by = (vx, vy) if hi == 1.0 else (ux + hi * (vx - ux), uy + hi * (vy - uy))
    if ax == bx and ay == by:
        return
    # The way to the interval's ends and on along the side to its corners is a real way to them;
    # with the shortest found to each corner, it bounds the way to every point of the side.  A node
    # farther from its whole interval than that bound is the long way to all of it: no shortest
    # path goes through it (the channel search's pruning of a prefix the long way to its edge).
    da, db = math.hypot(ax - rx, ay - ry), math.hypot(bx - rx, by - ry)
    ku = known[u] = min(known[u], g + da + math.hypot(ax - ux, ay - uy))
    kv = known[v] = min(known[v], g + db + math.hypot(bx - vx, by - vy))
    w = math.hypot(vx - ux, vy - uy)
    at = min(max((kv + w - ku) / 2, lo * w), hi * w)  # where the two bounds meet, within the interval
    if g + _to_segment(rx, ry, ax, ay, bx, by) > min(ku + at, kv + w - at) * tie:
        return
    m = cnt[C_NODES]
    cnt[C_NODES] = m + 1
    ni[m, I_ROOT], ni[m, I_TRI], ni[m, I_SIDE], ni[m, I_PARENT] = root, tri, side, parent
    # Seen from beyond u -> v (it runs v -> u in the triangle entered), v's end is on the left.
    nf[m, F_G], nf[m, F_LX], nf[m, F_LY], nf[m, F_RX], nf[m, F_RY] = g, bx, by, ax, ay
    if gx != gx:  # no goal (NaN): every way out, in order of the way to the interval
        f = g + _to_segment(rx, ry, bx, by, ax, ay)
    else:
        f = g + _via_segment(rx, ry, bx, by, ax, ay, gx, gy)
    cnt[C_HEAP] = heap_push(hf, hc, hn, hd, cnt[C_HEAP], f, cnt[C_COUNTER], m, False)
    cnt[C_COUNTER] += 1


@njit(cache=True, inline="always")
def _into(w1x, w1y, w2x, w2y, dx, dy):
    """Whether direction d points strictly into the wedge from w1 to w2 (under a half-turn)."""
    s = w1x * w2y - w1y * w2x
    return (w1x * dy - w1y * dx) * s > 0.0 and (dx * w2y - dy * w2x) * s > 0.0


@njit(cache=True)
def _off_tangents(w1x, w1y, w2x, w2y, ax, ay, bx, by):
    """Whether every way from a corner (walls w1, w2) to an interval (its ends a and b, seen from
    the corner) cuts into the obstacle there, or out of the side opposite it: the line of no such
    way is tangent at the corner, and no piece of the tangent graph leaves the corner so.  Both
    cones are under a half-turn, so an interval whose two ends lie in one lies in it whole."""
    if _into(w1x, w1y, w2x, w2y, ax, ay) and _into(w1x, w1y, w2x, w2y, bx, by):
        return True
    return _into(w1x, w1y, w2x, w2y, -ax, -ay) and _into(w1x, w1y, w2x, w2y, -bx, -by)


@njit(cache=True)
def _goal(hf, hc, hn, hd, cnt, n, f):
    """The goal reached in node ``n``'s triangle, at length ``f``."""
    cnt[C_HEAP] = heap_push(hf, hc, hn, hd, cnt[C_HEAP], f, cnt[C_COUNTER], n, True)
    cnt[C_COUNTER] += 1


@njit(cache=True, nogil=True)
def run(verts, tris, across, back, wedge, wv, turns, allowed, ends, t1, ni, nf, hf, hc, hn, hd, best, known, cnt,
        out, stop_every, tie, turn, limit, cone):  # fmt: skip
    """Go on with the search until it must hand over (see the module's opening).  ``ends``: the
    start and the goal; ``t1`` the goal's triangle; ``back[t, e]`` the side of ``across[t, e]``
    that is side ``e`` of ``t``; ``wedge[t, k]`` the wedge (:class:`~._mesh.Wedges`) corner ``k``
    of ``t`` lies in, ``wv`` each wedge's vertex and ``turns`` whether a path may bend there; roots
    and the lengths to them are the wedges' (the start's own id past them), and so are ``best``
    and ``known``; the search enters only the triangles ``allowed``; ``best``
    the shortest length found to each root (the vertices, then the start), infinite where none;
    ``out[0]`` the path's length once the goal is found.  With ``turn`` false no path bends: the
    search sweeps what the start sees, and ``best`` says how far each corner it sees is.  A node
    valued above ``limit`` ends the search (``DONE``): every node left is valued above it.
    ``cone``: the walls' directions (w1, w2) at a start on a corner, whose sweep keeps only the
    ways tangent there (:func:`_off_tangents`); zeros for every way."""
    nw = len(wv)
    sx, sy, gx, gy = ends[0, 0], ends[0, 1], ends[1, 0], ends[1, 1]
    w1x, w1y, w2x, w2y = cone[0], cone[1], cone[2], cone[3]
    coned = not turn and (w1x != 0.0 or w1y != 0.0)
    while True:
        if cnt[C_PENDING] < 0 and cnt[C_HEAP] == 0:
            return DONE
        if cnt[C_NODES] + ROOM > len(ni) or cnt[C_HEAP] + ROOM > len(hf):
            return GROW
        if cnt[C_PENDING] >= 0:
            n = cnt[C_PENDING]
            cnt[C_PENDING] = -1
        else:
            f, _, n, done, cnt[C_HEAP] = _heap_pop(hf, hc, hn, hd, cnt[C_HEAP])
            if done:
                cnt[C_OUT], out[0] = n, f
                return FOUND
            if f > limit:
                cnt[C_HEAP] = 0
                return DONE
            if nf[n, F_G] > best[ni[n, I_ROOT]] * tie:
                continue  # its root was reached by a shorter way since
            if coned and _off_tangents(
                w1x, w1y, w2x, w2y, nf[n, F_LX] - sx, nf[n, F_LY] - sy, nf[n, F_RX] - sx, nf[n, F_RY] - sy
            ):
                continue
            cnt[C_EXPANDED] += 1
            if cnt[C_EXPANDED] > cnt[C_BUDGET]:
                return BUDGET
            if stop_every > 0 and cnt[C_EXPANDED] % stop_every == 0:
                cnt[C_PENDING] = n
                return ASK
        root, t, e, g = ni[n, I_ROOT], ni[n, I_TRI], ni[n, I_SIDE], nf[n, F_G]
        rx = verts[wv[root], 0] if root < nw else sx
        ry = verts[wv[root], 1] if root < nw else sy
        if e < 0:  # the start's triangle: the start sees all of it
            if t == t1:
                _goal(hf, hc, hn, hd, cnt, n, g + math.hypot(gx - rx, gy - ry))
            for k in range(3):
                nxt = across[t, k]
                if nxt >= 0 and allowed[nxt]:
                    u, v = tris[t, k], tris[t, (k + 1) % 3]
                    ux, uy, vx, vy = verts[u, 0], verts[u, 1], verts[v, 0], verts[v, 1]
                    _add(ni, nf, hf, hc, hn, hd, cnt, known, root, g, rx, ry, nxt, back[t, k], n,
                         wedge[t, k], wedge[t, (k + 1) % 3], ux, uy, vx, vy, 0.0, 1.0, gx, gy, tie)  # fmt: skip
            continue
        lv, rv, ov = tris[t, e], tris[t, (e + 1) % 3], tris[t, (e + 2) % 3]
        lw, rw, ow = wedge[t, e], wedge[t, (e + 1) % 3], wedge[t, (e + 2) % 3]
        lx_, ly_, rx_, ry_ = verts[lv, 0], verts[lv, 1], verts[rv, 0], verts[rv, 1]
        ox, oy = verts[ov, 0], verts[ov, 1]
        px, py, qx, qy = nf[n, F_LX], nf[n, F_LY], nf[n, F_RX], nf[n, F_RY]
        # The far sides, each from its first corner: R -> O (side e + 1), O -> L (side e + 2).
        s1, s2 = (e + 1) % 3, (e + 2) % 3
        a1, a2 = across[t, s1], across[t, s2]
        a1 = a1 if a1 >= 0 and allowed[a1] else -1
        a2 = a2 if a2 >= 0 and allowed[a2] else -1
        side_o = _cross(lx_, ly_, rx_, ry_, rx, ry)
        if side_o >= 0.0:
            # The root lies on the entry side's line (or past it by rounding): it sees the whole
            # triangle when it lies on the side itself, and nothing of it otherwise.
            dx, dy = rx_ - lx_, ry_ - ly_
            u = ((rx - lx_) * dx + (ry - ly_) * dy) / max(dx * dx + dy * dy, 1e-300)
            if root != lw and root != rw and not (0.0 <= u <= 1.0):
                continue
            if t == t1:
                _goal(hf, hc, hn, hd, cnt, n, g + math.hypot(gx - rx, gy - ry))
            if a1 >= 0:
                _add(ni, nf, hf, hc, hn, hd, cnt, known, root, g, rx, ry, a1, back[t, s1], n, rw, ow,
                     rx_, ry_, ox, oy, 0.0, 1.0, gx, gy, tie)  # fmt: skip
            if a2 >= 0:
                _add(ni, nf, hf, hc, hn, hd, cnt, known, root, g, rx, ry, a2, back[t, s2], n, ow, lw,
                     ox, oy, lx_, ly_, 0.0, 1.0, gx, gy, tie)  # fmt: skip
            continue
        # The cone from the root: right of (or on) the ray through p, left of (or on) that through q.
        cp_r, cp_o, cp_l = (
            _cross(rx, ry, px, py, rx_, ry_),
            _cross(rx, ry, px, py, ox, oy),
            _cross(rx, ry, px, py, lx_, ly_),
        )
        cq_r, cq_o, cq_l = (
            _cross(rx, ry, qx, qy, rx_, ry_),
            _cross(rx, ry, qx, qy, ox, oy),
            _cross(rx, ry, qx, qy, lx_, ly_),
        )
        if t == t1:
            cp_g, cq_g = _cross(rx, ry, px, py, gx, gy), _cross(rx, ry, qx, qy, gx, gy)
            if cp_g <= 0.0 and cq_g >= 0.0:
                _goal(hf, hc, hn, hd, cnt, n, g + math.hypot(gx - rx, gy - ry))
            elif turn and cq_g < 0.0 and qx == rx_ and qy == ry_ and turns[rw]:
                d = math.hypot(rx_ - rx, ry_ - ry)
                _goal(hf, hc, hn, hd, cnt, n, g + d + math.hypot(gx - rx_, gy - ry_))
            elif turn and cp_g > 0.0 and px == lx_ and py == ly_ and turns[lw]:
                d = math.hypot(lx_ - rx, ly_ - ry)
                _goal(hf, hc, hn, hd, cnt, n, g + d + math.hypot(gx - lx_, gy - ly_))
        # What the root sees of each far side.
        if a1 >= 0:
            lo, hi = _clip(rx_, ry_, ox, oy, cp_r, cp_o, True, 0.0, 1.0)
            lo, hi = _clip(rx_, ry_, ox, oy, cq_r, cq_o, False, lo, hi)
            _add(ni, nf, hf, hc, hn, hd, cnt, known, root, g, rx, ry, a1, back[t, s1], n, rw, ow,
                 rx_, ry_, ox, oy, lo, hi, gx, gy, tie)  # fmt: skip
        if a2 >= 0:
            lo, hi = _clip(ox, oy, lx_, ly_, cp_o, cp_l, True, 0.0, 1.0)
            lo, hi = _clip(ox, oy, lx_, ly_, cq_o, cq_l, False, lo, hi)
            _add(ni, nf, hf, hc, hn, hd, cnt, known, root, g, rx, ry, a2, back[t, s2], n, ow, lw,
                 ox, oy, lx_, ly_, lo, hi, gx, gy, tie)  # fmt: skip
        # Behind the interval's right end, when it is a corner: right of the ray through it; behind
        # its left end, left of the ray through that.
        if qx == rx_ and qy == ry_ and turns[rw]:
            _behind(ni, nf, hf, hc, hn, hd, cnt, known, best, turn, rw, g + math.hypot(rx_ - rx, ry_ - ry),
                    rx_, ry_, n, a1, a2, back[t, s1], back[t, s2], rw, ow, lw, rx_, ry_, ox, oy, lx_, ly_,
                    cq_r, cq_o, cq_l, True, gx, gy, tie)  # fmt: skip
        if px == lx_ and py == ly_ and turns[lw]:
            _behind(ni, nf, hf, hc, hn, hd, cnt, known, best, turn, lw, g + math.hypot(lx_ - rx, ly_ - ry),
                    lx_, ly_, n, a1, a2, back[t, s1], back[t, s2], rw, ow, lw, rx_, ry_, ox, oy, lx_, ly_,
                    cp_r, cp_o, cp_l, False, gx, gy, tie)  # fmt: skip


@njit(cache=True)
def _behind(ni, nf, hf, hc, hn, hd, cnt, known, best, turn, cw, g2, cx, cy, n, a1, a2, b1, b2, rw, ow, lw,
            rx_, ry_, ox, oy, lx_, ly_, c_r, c_o, c_l, right, gx, gy, tie):  # fmt: skip
    """The corner ``cw`` (at cx, cy) an end of node ``n``'s interval lies on, reached at ``g2``:
    its length kept when it is the shortest found, and (when paths ``turn``) the parts of
    its triangle's far sides (beyond ``a1`` and ``a2``) behind it, on the ``right`` of the ray through it (c_r, c_o, c_l:
    the ray's cross products at R, O and L) or its left, become nodes with the corner as root."""
    if not g2 <= best[cw] * tie:
        return
    best[cw] = min(best[cw], g2)
    if not turn:
        return
    if a1 >= 0:
        lo, hi = _clip(rx_, ry_, ox, oy, c_r, c_o, right, 0.0, 1.0)
        _add(ni, nf, hf, hc, hn, hd, cnt, known, cw, g2, cx, cy, a1, b1, n, rw, ow,
             rx_, ry_, ox, oy, lo, hi, gx, gy, tie)  # fmt: skip
    if a2 >= 0:
        lo, hi = _clip(ox, oy, lx_, ly_, c_o, c_l, right, 0.0, 1.0)
        _add(ni, nf, hf, hc, hn, hd, cnt, known, cw, g2, cx, cy, a2, b2, n, ow, lw,
             ox, oy, lx_, ly_, lo, hi, gx, gy, tie)  # fmt: skip


START = 1024  # nodes (and queue entries) the search starts with room for; it doubles them
EVERY_WAY = np.zeros(4)  # no cone: a sweep of every way


class State:
    """The search's arrays: the nodes and the queue, which grow by doubling when :func:`run`
    says ``GROW``, and the shortest length found to each root."""

    def __init__(self, points: int) -> None:
        self.ni = np.zeros((START, 4), dtype=np.int64)
        self.nf = np.zeros((START, 5), dtype=np.float64)
        self.hf, self.hc = np.zeros(START, dtype=np.float64), np.zeros(START, dtype=np.int64)
        self.hn, self.hd = np.zeros(START, dtype=np.int64), np.zeros(START, dtype=np.bool_)
        self.best = np.full(points, np.inf)
        self.known = np.full(points, np.inf)
        self.cnt = np.zeros(N_COUNTERS, dtype=np.int64)
        self.out = np.zeros(1, dtype=np.float64)

    def grow(self) -> None:
        for name in ("ni", "nf", "hf", "hc", "hn", "hd"):
            old = getattr(self, name)
            new = np.zeros((2 * len(old), *old.shape[1:]), dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    def channel(self, n: int) -> tuple[list[int], list[int]]:
        """The triangles node ``n``'s chain entered, from the start's, and the side by which it
        entered each (-1 for the start's)."""
        tris: list[int] = []
        sides: list[int] = []
        while n >= 0:
            _, tri, side, parent = self.ni[n].tolist()
            tris.append(tri)
            sides.append(side)
            n = parent
        tris.reverse()
        sides.reverse()
        return tris, sides


def search(
    mesh,
    s,
    t0: int,
    g,
    t1: int,
    *,
    turn: bool = True,
    budget: int = 1 << 62,
    stop=None,
    every: int = 0,
    tie: float = 1 + 1e-12,
    state=None,
    allowed=None,
    limit: float = math.inf,
    cone=None,
):
    """Run the search from ``s`` (in triangle ``t0``) to ``g`` (in ``t1``; ``t1 = -1`` and ``g``
    NaN: to everywhere; ``t1 = -1`` and ``g`` a point: to everywhere, nearest ``g`` first) to its
    end, and answer its status and :class:`State` (``state``'s arrays when given, their lengths to
    roots all infinite).  ``allowed``: the triangles it may enter (default: all).  ``limit``: no
    node valued above it is expanded (a node's value bounds every way through it from ``s`` to
    ``g`` from below).  ``cone``: at a start on a corner, the directions (w1, w2) its walls leave
    it in, for a sweep (``turn`` false) of the ways tangent there alone."""
    verts, tris, wedges = mesh.verts, mesh.tris, mesh.wedges
    nw = len(wedges)
    sp = (float(s[0]), float(s[1]))
    root = nw  # the start's own id, or the wedge of the corner it lies on
    for k, c in enumerate(tris[t0].tolist()):
        if (float(verts[c, 0]), float(verts[c, 1])) == sp:
            root = int(wedges.of[t0, k])
    st = State(nw + 1) if state is None else state
    cnt = st.cnt
    cnt[:] = 0
    st.ni[0] = (root, t0, -1, -1)
    st.nf[0] = (0.0, sp[0], sp[1], sp[0], sp[1])
    st.best[root] = 0.0
    cnt[C_HEAP] = heap_push(st.hf, st.hc, st.hn, st.hd, 0, 0.0, 0, 0, False)
    cnt[C_NODES], cnt[C_COUNTER], cnt[C_BUDGET], cnt[C_PENDING] = 1, 1, budget, -1
    cnt[C_START_ROOT], cnt[C_START_TRI] = root, t0
    ends = np.array([sp, (float(g[0]), float(g[1]))], dtype=np.float64)
    back = mesh.back
    while True:
        status = run(
            verts, tris, mesh.across, back, wedges.of, wedges.vertex, wedges.turns,
            mesh.everywhere if allowed is None else allowed, ends, t1, st.ni, st.nf, st.hf, st.hc, st.hn, st.hd,
            st.best, st.known, cnt, st.out, every, tie, turn, limit, EVERY_WAY if cone is None else cone,
        )  # fmt: skip
        if status == GROW:
            st.grow()
        elif status == ASK and not (stop is not None and stop()):
            continue
        else:
            return status, st
