"""The tangent graph of a mesh: the shortest path between two points by a search over corners.

A shortest path among polygons bends only at obstacles' corners with more
than a half-turn of free ground round them (convex corners), and each of
its straight pieces is tangent to the obstacles at both its ends: it does
not cut into either obstacle there.  The *tangent graph* joins every two
convex corners in sight of each other by such a piece (Lozano-Perez and
Wesley's visibility graph, less the pieces no shortest path uses).  It is
built once per mesh, a corner at a time: what a corner sees is swept over
the mesh by the interval search without bends (:mod:`._interval`).

A query sweeps what its two ends see, as far as a way through them could
be the shortest (:func:`query`), then searches the graph best first (A*, bounded by the straight way to the
goal and by 16 landmarks' ways, see :func:`astar`) and only along *taut*
turns: a path that turns at a corner the way its obstacle does not lie can
be pulled shorter, so it is never followed.  The first time the goal comes
off the queue its path is the shortest.

The path found is then handed on as a channel: walked along the path
through the triangles it crosses and round the corners it bends at
(:func:`walk`), a few hundred microseconds across a city of 10^5
footprints.  Should rounding lose the walk its way, the interval search,
let into the triangles the path touches alone (:func:`along`), finds the
channel instead.  Either gives the triangles whose funnel is the path, and
its guide, which the service draws and checks.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numba import njit
from numpy.typing import NDArray

from . import _interval
from ._kernel import _heap_pop, heap_push
from ._mesh import Mesh

CONVEX = 0.0  # a corner's free ground exceeds a half-turn by more than this (radians) to be one
NOWHERE = np.array([np.nan, np.nan])


@dataclass(frozen=True, eq=False)
class Graph:
    """A mesh's tangent graph.  ``corners`` are the convex corners' wedge ids; corner ``i``'s
    neighbours are ``nbr[indptr[i] : indptr[i + 1]]`` (corner indices).  ``w1[i]`` and ``w2[i]``
    are the directions its wedge's two walls leave it in (where obstacles touch at a point, each
    side is a wedge and a corner of its own).  ``dist[k]`` is the length of the shortest
    way from corner ``landmarks[k]`` to every corner (infinite where none): the search's bound
    (see :func:`astar`)."""

    corners: NDArray[np.int64]
    indptr: NDArray[np.int64]
    nbr: NDArray[np.int32]
    w1: NDArray[np.float64]
    w2: NDArray[np.float64]
    landmarks: NDArray[np.int64]  # corner indices
    dist: NDArray[np.float64]  # (landmarks, corners): the shortest way from each landmark to each corner
    wedges: int  # the mesh's
    xy: NDArray[np.float64]  # the corners' coordinates, the mesh's vertices at them

    # The arrays that are the graph; the rest is its mesh's (:meth:`of`).
    STORED: ClassVar[tuple[str, ...]] = ("corners", "indptr", "nbr", "w1", "w2", "landmarks", "dist")

    @classmethod
    def of(cls, mesh: Mesh, **stored: NDArray[Any]) -> Graph:
        """The graph of ``mesh`` whose :data:`STORED` arrays are ``stored``."""
        w = mesh.wedges
        return cls(**stored, wedges=len(w), xy=mesh.verts[w.vertex[stored["corners"]]])

    @cached_property
    def index(self) -> NDArray[np.int64]:
        """Each wedge's corner index, -1 for a wedge that is no convex corner (and for the start)."""
        out = np.full(self.wedges + 1, -1, dtype=np.int64)
        out[self.corners] = np.arange(len(self.corners))
        return out

    @property
    def nbytes(self) -> int:
        held = (*(getattr(self, name) for name in self.STORED), self.xy, self.index)
        return sum(a.nbytes for a in held)

    @property
    def edges(self) -> int:
        return len(self.nbr)


def _corners(mesh: Mesh) -> NDArray[np.int64]:
    """The convex corners: the wedges (:class:`~._mesh.Wedges`) at a wall wider than a half-turn."""
    w = mesh.wedges
    return np.flatnonzero((w.walls == 2) & (w.angle > math.pi + CONVEX))


@njit(cache=True)
def _tangent(w1x, w1y, w2x, w2y, dx, dy):
    """Whether the line in direction d through a corner whose walls leave it in directions w1 and
    w2 keeps out of the obstacle there (its wedge is under a half-turn): neither d nor -d points
    strictly into the wedge (:func:`~._interval._into`).  True where the walls are not known
    (zero)."""
    return not (_interval._into(w1x, w1y, w2x, w2y, dx, dy) or _interval._into(w1x, w1y, w2x, w2y, -dx, -dy))


@njit(cache=True)
def _tangent_at(w1, w2, js, d):
    """For each corner ``js[k]`` seen from a point along ``d[k]``: whether that way is tangent there."""
    out = np.empty(len(js), dtype=np.bool_)
    for k in range(len(js)):
        j = js[k]
        out[k] = _tangent(w1[j, 0], w1[j, 1], w2[j, 0], w2[j, 1], d[k, 0], d[k, 1])
    return out


@njit(cache=True)
def _tangent_both(w1, w2, i, js, d):
    """For each corner ``js[k]`` in sight of corner ``i`` (``d[k]`` the way to it): whether the
    piece between them is tangent at both ends."""
    out = np.empty(len(js), dtype=np.bool_)
    for k in range(len(js)):
        j = js[k]
        dx, dy = d[k, 0], d[k, 1]
        out[k] = _tangent(w1[i, 0], w1[i, 1], w2[i, 0], w2[i, 1], dx, dy) and _tangent(
            w1[j, 0], w1[j, 1], w2[j, 0], w2[j, 1], dx, dy
        )
    return out


def build(mesh: Mesh, workers: int | None = None) -> Graph:
    """The tangent graph of ``mesh``: each convex corner's sweep, kept to the pieces tangent at
    both ends, in ``workers`` threads (the sweeps run compiled, without the GIL; default: one
    per CPU); then the landmarks' ways to every corner."""
    wedges = mesh.wedges
    ids = _corners(mesh)
    w1, w2 = wedges.w1[ids], wedges.w2[ids]
    nw = len(wedges)
    index = np.full(nw + 1, -1, dtype=np.int64)
    index[ids] = np.arange(len(ids))
    incident = _a_triangle_in(mesh)
    xy_c = mesh.verts[wedges.vertex[ids]]
    marks = _landmarks(xy_c, LANDMARKS)
    mark_set = set(marks.tolist())
    n = len(ids)
    out: list[NDArray[np.int32]] = [np.zeros(0, dtype=np.int32)] * n
    seeds: dict[int, NDArray[np.int64]] = {}
    workers = max(1, workers or os.cpu_count() or 1)

    def work(part: int) -> None:
        st = _interval.State(nw + 1)
        for i in range(part, n, workers):
            # A landmark's ways start from it in every direction; another corner's pieces are
            # tangent there, and its sweep keeps to the ways that are.
            cone = None if i in mark_set else np.concatenate((w1[i], w2[i]))
            js = index[_sweep(mesh, st, xy_c[i], int(incident[ids[i]]), cone)]
            js = js[(js >= 0) & (js != i)]
            d = xy_c[js] - xy_c[i]
            out[i] = js[_tangent_both(w1, w2, i, js, d)].astype(np.int32)
            if i in mark_set:  # a landmark is where its ways start: they need not leave it tangent
                seeds[i] = js[_tangent_at(w1, w2, js, -d)]

    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(work, range(workers)))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum([len(o) for o in out], out=indptr[1:])
    nbr = np.concatenate(out) if n else np.zeros(0, dtype=np.int32)
    with ThreadPoolExecutor(workers) as pool:
        rows = list(pool.map(lambda k: _dijkstra(indptr, nbr, xy_c, int(k), seeds[int(k)]), marks.tolist()))
    dist = np.array(rows).reshape(len(marks), n)
    return Graph(ids, indptr, nbr, w1, w2, marks, dist, nw, xy_c)


LANDMARKS = 16  # corners whose ways to every corner bound the search (ALT: Goldberg and Harrelson)


def _landmarks(xy: NDArray[np.float64], k: int) -> NDArray[np.int64]:
    """Up to ``k`` corners round the map's edge: in each of ``k`` equal angles about the corners'
    centre, the one farthest from it (the planar choice, which bounds well the ways that cross
    the map)."""
    if not len(xy):
        return np.zeros(0, dtype=np.int64)
    d = xy - xy.mean(axis=0)
    sector = np.floor((np.arctan2(d[:, 1], d[:, 0]) + math.pi) / (2 * math.pi) * k).astype(np.int64) % k
    r = np.hypot(d[:, 0], d[:, 1])
    out = []
    for j in range(k):
        idx = np.flatnonzero(sector == j)
        if len(idx):
            out.append(int(idx[np.argmax(r[idx])]))
    return np.array(out, dtype=np.int64)


@njit(cache=True, nogil=True)
def _dijkstra(indptr, nbr, xy, src, seeds):
    """The shortest way from corner ``src`` to every corner of the graph, its first piece to any
    of the corners ``seeds`` in its sight (tangent there, not necessarily at ``src``).  A way
    from ``src`` as far as a corner and on through the graph is a way of the search's kind from
    ``src`` to the goal, so the lengths bound the search (see :func:`astar`)."""
    n = len(xy)
    g = np.full(n, np.inf)
    cap = 1024
    hf = np.empty(cap)
    hc = np.empty(cap, dtype=np.int64)
    hn = np.empty(cap, dtype=np.int64)
    hd = np.zeros(cap, dtype=np.bool_)
    g[src] = 0.0
    size = 0
    counter = 0
    for v in seeds:
        g[v] = math.hypot(xy[v, 0] - xy[src, 0], xy[v, 1] - xy[src, 1])
        if size + 1 > len(hf):
            hf, hc, hn, hd = _grown(hf, hc, hn, hd, size)
        size = heap_push(hf, hc, hn, hd, size, g[v], counter, v, False)
        counter += 1
    while size > 0:
        f, _, u, _, size = _heap_pop(hf, hc, hn, hd, size)
        if f > g[u]:
            continue
        for k in range(indptr[u], indptr[u + 1]):
            v = nbr[k]
            d = g[u] + math.hypot(xy[v, 0] - xy[u, 0], xy[v, 1] - xy[u, 1])
            if d < g[v]:
                g[v] = d
                if size + 1 > len(hf):
                    hf, hc, hn, hd = _grown(hf, hc, hn, hd, size)
                size = heap_push(hf, hc, hn, hd, size, d, counter, v, False)
                counter += 1
    return g


@njit(cache=True, nogil=True)
def _grown(hf, hc, hn, hd, size):
    """The heap's arrays, twice as long."""
    cap = 2 * len(hf)
    hf2 = np.empty(cap)
    hc2 = np.empty(cap, dtype=np.int64)
    hn2 = np.empty(cap, dtype=np.int64)
    hd2 = np.zeros(cap, dtype=np.bool_)
    hf2[:size], hc2[:size], hn2[:size], hd2[:size] = hf[:size], hc[:size], hn[:size], hd[:size]
    return hf2, hc2, hn2, hd2


def _a_triangle_in(mesh: Mesh) -> NDArray[np.int64]:
    """For each wedge, one triangle of it."""
    of = mesh.wedges.of.ravel()
    out = np.full(len(mesh.wedges), -1, dtype=np.int64)
    out[of[::-1]] = np.repeat(np.arange(len(mesh.tris)), 3)[::-1]
    return out


def _seen(mesh: Mesh, st: _interval.State) -> NDArray[np.int64]:
    """The wedges a sweep saw: of the triangles it entered, those it found a length to."""
    touched = _touched(mesh, st)
    return touched[np.isfinite(st.best[touched])]


def _touched(mesh: Mesh, st: _interval.State) -> NDArray[np.int64]:
    """The wedges of the triangles a search's nodes entered."""
    n = int(st.cnt[_interval.C_NODES])
    return np.unique(mesh.wedges.of[st.ni[:n, _interval.I_TRI]])


def _sweep(
    mesh: Mesh, st: _interval.State, p: NDArray[np.float64], t0: int, cone: NDArray[np.float64] | None = None
) -> NDArray[np.int64]:
    """The wedges in straight sight of ``p`` (in triangle ``t0``), by the interval search with no
    bends, reusing ``st``'s arrays (left as they were found); with ``cone`` (a corner's walls'
    directions), only those the ways tangent at the corner reach, and perhaps some more."""
    _, st = _interval.search(mesh, p, t0, NOWHERE, -1, turn=False, state=st, cone=cone)
    touched = _touched(mesh, st)
    seen = touched[np.isfinite(st.best[touched])]
    for lengths in (st.best, st.known):  # all a sweep sets: the wedges of its triangles, the start's
        lengths[touched] = np.inf
        lengths[-1] = np.inf
    return seen


@njit(cache=True)
def _taut(px, py, cx, cy, qx, qy, w1x, w1y, w2x, w2y):
    """Whether the turn p -> c -> q at a corner whose walls leave it in directions w1, w2 goes
    round the obstacle (the obstacle lies inside the turn): a turn the other way, or one that
    misses the obstacle, can be pulled shorter.  Straight on, and where the walls are not known,
    count as taut."""
    ux, uy, vx, vy = cx - px, cy - py, qx - cx, qy - cy
    turn = ux * vy - uy * vx
    if turn == 0.0 or (w1x == 0.0 and w1y == 0.0):
        return True
    n1 = math.hypot(w1x, w1y)
    n2 = math.hypot(w2x, w2y)
    mx, my = w1x / n1 + w2x / n2, w1y / n1 + w2y / n2  # into the obstacle, its wedge under a half-turn
    if turn > 0.0:  # left: the obstacle between the way on and the way back, counter-clockwise
        return vx * my - vy * mx > 0.0 and mx * (-uy) - my * (-ux) > 0.0
    return (-ux) * my - (-uy) * mx > 0.0 and mx * vy - my * vx > 0.0


@njit(cache=True)
def astar(xy, indptr, nbr, w1, w2, dist, lg, from_s, to_g, sx, sy, gx, gy, budget, limit):
    """A* over the corners (``xy``, their graph ``indptr``/``nbr``) from the start, which sees the
    corners ``from_s``, to the goal, seen from each corner ``i`` at ``to_g[i]`` (infinite where not),
    along taut turns only.  Answers the goal's length (infinite: no path), the parents (the start
    is ``n``, the goal ``n + 1``) and the corners expanded (negative: the budget ran out).

    A corner is valued by its length plus the larger of the straight way to the goal and the
    landmarks' bound (ALT's, one way round): the way from a landmark to the goal (``lg``) is at
    most its way to the corner (``dist``) and on from there, the paths this search follows being
    among those the landmark's lengths range over.  Both bounds are consistent, so a corner's
    first length off the queue is its shortest.  A corner valued above ``limit`` is left off the
    queue: the search answers only a path no longer than that, or none."""
    n = len(xy)
    s_id, g_id = n, n + 1
    g = np.full(n + 2, np.inf)
    parent = np.full(n + 2, -1, dtype=np.int64)
    closed = np.zeros(n + 2, dtype=np.bool_)
    bound = np.full(n + 2, -1.0)
    cap = 1024
    hf = np.empty(cap)
    hc = np.empty(cap, dtype=np.int64)
    hn = np.empty(cap, dtype=np.int64)
    hd = np.zeros(cap, dtype=np.bool_)
    size = heap_push(hf, hc, hn, hd, 0, math.hypot(gx - sx, gy - sy), 0, s_id, False)
    counter = 1
    g[s_id] = 0.0
    expanded = 0
    while size > 0:
        _, _, u, _, size = _heap_pop(hf, hc, hn, hd, size)
        if closed[u]:
            continue
        closed[u] = True
        if u == g_id:
            return g[u], parent, expanded
        expanded += 1
        if expanded > budget:
            return np.inf, parent, -expanded
        if u == s_id:
            ux, uy = sx, sy
            lo, hi = 0, len(from_s)
        else:
            ux, uy = xy[u, 0], xy[u, 1]
            lo, hi = indptr[u], indptr[u + 1]
        p = parent[u]
        if p >= 0:
            px = sx if p == s_id else xy[p, 0]
            py = sy if p == s_id else xy[p, 1]
        for k in range(lo, hi + 1):
            if k == hi:  # the goal, when this corner sees it
                if u == s_id or to_g[u] == np.inf:
                    continue
                v = g_id
                vx, vy = gx, gy
            else:
                v = from_s[k] if u == s_id else nbr[k]
                vx, vy = xy[v, 0], xy[v, 1]
            if closed[v]:
                continue
            if p >= 0 and not _taut(px, py, ux, uy, vx, vy, w1[u, 0], w1[u, 1], w2[u, 0], w2[u, 1]):
                continue
            d = g[u] + math.hypot(vx - ux, vy - uy)
            if d < g[v]:
                g[v] = d
                parent[v] = u
                if size + 1 > len(hf):
                    hf, hc, hn, hd = _grown(hf, hc, hn, hd, size)
                h = bound[v]
                if h < 0.0:  # a corner's bound, worked out once
                    h = math.hypot(gx - vx, gy - vy)
                    if v < n:
                        for j in range(len(lg)):
                            if lg[j] < np.inf:
                                h = max(h, lg[j] - dist[j, v])
                    bound[v] = h
                if d + h > limit:
                    continue
                size = heap_push(hf, hc, hn, hd, size, d + h, counter, v, False)
                counter += 1
    return np.inf, parent, expanded


# A query first searches only as far as ways up to REACH times the straight one reach (most ways
# across a city are within a third of it), then GROW times as far each time it finds none there,
# ROUNDS times at most, and then everywhere.  Before that, when the landmarks' lengths between the
# corners at its two ends guess the way's stretch below REACH, a round within GUESS_SLACK times
# that guess (and at least GUESS_MIN times the straight way) comes first: ways at sea are within a
# few per cent of straight, and the ends' sweeps over open water cost as the area they may reach.
REACH, GROW, ROUNDS = 1.5, 4.0, 3
GUESS_SLACK, GUESS_MIN = 1.05, 1.05


def query(
    mesh: Mesh, graph: Graph, s: NDArray[np.float64], g: NDArray[np.float64], t0: int, t1: int, budget: int
) -> tuple[float, NDArray[np.float64] | None, int, bool]:
    """The shortest path from ``s`` (in triangle ``t0``) to ``g`` (in ``t1``): its length, its
    bends from ``s`` to ``g`` (None when there is no path), the corners expanded, and whether the
    budget ran out first.

    Each search is bounded by a length ``limit``: the start's sweep keeps the corners ``c`` it
    sees with ``|s c| + |c g|`` within it, the goal's likewise, and the graph's search every
    corner whose bound is.  A path that bends first or last at a corner left out, or passes one,
    is longer than the limit, so a path found within it is the shortest; with none found, the
    search is made again farther (:func:`limits`)."""
    spent = 0
    for limit in limits(mesh, graph, s, g, t0, t1):
        length, bends, expanded, cut = _bounded(mesh, graph, s, g, t0, t1, budget - spent, limit)
        spent += expanded
        if cut or bends is not None:
            break
    return length, bends, spent, cut


def limits(
    mesh: Mesh, graph: Graph, s: NDArray[np.float64], g: NDArray[np.float64], t0: int, t1: int
) -> list[float]:
    """The lengths a query from ``s`` to ``g`` is bounded by, round after round: a guess of its
    way's length when :func:`stretch` gives one under :data:`REACH`, then :data:`REACH` times the
    straight way, :data:`GROW` times farther each round after, and at last none.  Whatever the
    guess, each round answers only a shortest path, so a poor guess costs only its round."""
    straight = math.hypot(*(g - s).tolist())
    out = [REACH * straight * GROW**k for k in range(ROUNDS)] + [math.inf]
    guess = stretch(mesh, graph, s, g, t0, t1)
    if guess > 0.0:
        first = max(GUESS_MIN, GUESS_SLACK * guess)
        if first < REACH:
            out.insert(0, first * straight)
    return out


def stretch(
    mesh: Mesh, graph: Graph, s: NDArray[np.float64], g: NDArray[np.float64], t0: int, t1: int
) -> float:
    """A guess of how many times the straight way from ``s`` to ``g`` their shortest way is: the
    landmarks' largest difference of lengths between a convex corner of ``t0`` and one of ``t1``
    (ALT's bound between them), less the ways from the ends to those corners, over the straight
    way; 0 when either triangle has no convex corner.  A guess, not a bound: a landmark's length
    to a corner is over ways that leave it tangent, and the shortest way to the corner's point
    need not."""
    straight = math.hypot(*(g - s).tolist())
    ends = []
    for t, p in ((t0, s), (t1, g)):
        c = graph.index[mesh.wedges.of[t]]
        c = c[c >= 0]
        ends.append((c, np.hypot(*(graph.xy[c] - p).T)))
    (cs, ds), (cg, dg) = ends
    if not len(cs) or not len(cg) or straight <= 0.0:
        return 0.0
    a, b = graph.dist[:, cs][:, :, None], graph.dist[:, cg][:, None, :]
    known = np.isfinite(a) & np.isfinite(b)  # a landmark with no way to one of them says nothing
    diff = np.where(known, np.abs(np.where(known, a, 0.0) - np.where(known, b, 0.0)), -np.inf)
    best = diff.max(axis=0) - ds[:, None] - dg[None, :]
    return max(0.0, float(best.max()) / straight)


def _bounded(
    mesh: Mesh,
    graph: Graph,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    t0: int,
    t1: int,
    budget: int,
    limit: float,
) -> tuple[float, NDArray[np.float64] | None, int, bool]:
    """:func:`query`'s search bounded by ``limit``: the shortest path no longer than it, as
    :func:`query` answers, or none."""
    index, xy = graph.index, graph.xy
    reach = limit * (1 + 1e-9) if math.isfinite(limit) else math.inf
    status, st = _interval.search(mesh, s, t0, g, t1, turn=False, limit=reach)
    if status == _interval.FOUND:  # the start sees the goal
        return float(st.out[0]), np.array([s, g], dtype=np.float64), 0, False
    seen, ends = [], []
    for p, sweep in ((s, st), (g, _interval.search(mesh, g, t1, s, -1, turn=False, limit=reach)[1])):
        js = index[_seen(mesh, sweep)]
        js = js[js >= 0]
        seen.append(js)
        ends.append(js[_tangent_at(graph.w1, graph.w2, js, xy[js] - p)])
    to_g = np.full(len(xy), np.inf)
    to_g[ends[1]] = np.hypot(*(xy[ends[1]] - g).T)
    # The way from each landmark to the goal: straight when it sees the goal, else by the corner
    # the goal is seen from last.
    lg = np.full(len(graph.landmarks), np.inf)
    if len(ends[1]):
        lg = (graph.dist[:, ends[1]] + to_g[ends[1]]).min(axis=1)
    direct = np.isin(graph.landmarks, seen[1])
    lg[direct] = np.minimum(lg[direct], np.hypot(*(xy[graph.landmarks[direct]] - g).T))
    length, parent, expanded = astar(
        xy, graph.indptr, graph.nbr, graph.w1, graph.w2, graph.dist, lg, ends[0].astype(np.int64), to_g,
        float(s[0]), float(s[1]), float(g[0]), float(g[1]), budget, reach,
    )  # fmt: skip
    if not math.isfinite(length):
        return math.inf, None, abs(expanded), expanded < 0
    bends = [g]
    u = parent[len(xy) + 1]
    while u != len(xy):
        bends.append(xy[u])
        u = parent[u]
    bends.append(s)
    return float(length), np.array(bends[::-1], dtype=np.float64), expanded, False


def along(mesh: Mesh, bends: NDArray[np.float64]) -> NDArray[np.bool_]:
    """The triangles of ``mesh`` that the path through ``bends`` touches (to within rounding): they
    hold the path's channel, every triangle it crosses and the fans round the corners it touches
    or bends at."""
    mark = np.zeros(len(mesh.tris), dtype=np.bool_)
    nx, ny = mesh.shape
    _touch(
        mesh.verts, mesh.tris, mesh.starts, mesh.items, mesh.origin[0], mesh.origin[1], mesh.cell, nx, ny,
        np.ascontiguousarray(bends, dtype=np.float64), 1e-9 * max(mesh.span, 1.0), mark,
    )  # fmt: skip
    return mark


@njit(cache=True)
def _touch(verts, tris, starts, items, ox, oy, cell, nx, ny, bends, eps, mark):
    """Mark the triangles within about ``eps`` of a piece of the path ``bends``: of those the grid
    lists in the cells round the piece's, each that no axis separates from it by more than
    ``eps`` (the piece's normal and direction, and the triangle's sides' normals)."""
    seen = np.full(len(tris), -1, dtype=np.int64)  # the last piece each triangle was tested for
    for j in range(len(bends) - 1):
        ax, ay, bx, by = bends[j, 0], bends[j, 1], bends[j + 1, 0], bends[j + 1, 1]
        length = math.hypot(bx - ax, by - ay)
        steps = max(1, math.ceil(length / (cell / 2)))
        last = -1
        for i in range(steps + 1):
            px = ax + (bx - ax) * i / steps
            py = ay + (by - ay) * i / steps
            cx = math.floor((px - ox) / cell)
            cy = math.floor((py - oy) / cell)
            if cy * nx + cx == last:
                continue
            last = cy * nx + cx
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    x, y = cx + dx, cy + dy
                    if x < 0 or x >= nx or y < 0 or y >= ny:
                        continue
                    c = y * nx + x
                    for k in range(starts[c], starts[c + 1]):
                        t = items[k]
                        if seen[t] == j:
                            continue
                        seen[t] = j
                        if not mark[t] and _near(verts, tris, t, ax, ay, bx, by, eps):
                            mark[t] = True


@njit(cache=True, inline="always")
def _near(verts, tris, t, ax, ay, bx, by, eps):
    """Whether no axis separates triangle ``t`` from the segment a-b by more than ``eps``."""
    for axis in range(5):
        if axis == 0:
            nx_, ny_ = ay - by, bx - ax
        elif axis == 1:
            nx_, ny_ = bx - ax, by - ay
        else:
            k = axis - 2
            u, v = tris[t, k], tris[t, (k + 1) % 3]
            nx_, ny_ = verts[u, 1] - verts[v, 1], verts[v, 0] - verts[u, 0]
        norm = math.hypot(nx_, ny_)
        if norm == 0.0:
            continue
        nx_, ny_ = nx_ / norm, ny_ / norm
        lo, hi = math.inf, -math.inf
        for k in range(3):
            q = verts[tris[t, k], 0] * nx_ + verts[tris[t, k], 1] * ny_
            lo, hi = min(lo, q), max(hi, q)
        sa, sb = ax * nx_ + ay * ny_, bx * nx_ + by * ny_
        if hi < min(sa, sb) - eps or lo > max(sa, sb) + eps:
            return False
    return True


def walk(mesh: Mesh, bends: NDArray[np.float64], t0: int) -> tuple[list[int], list[int]] | None:
    """The channel of the path through ``bends`` (from ``s`` in triangle ``t0`` to ``g``, every
    other bend a corner of the mesh), walked along the path: the triangles it crosses, in order,
    and round each corner it bends at or runs through, the fan of triangles between the way in
    and the way out, the free side's; it ends in the first triangle that holds ``g`` (on a side
    or a corner, perhaps not the one ``g`` was located in).  As :meth:`_interval.State.channel`
    answers: the triangles, and the side by which each was entered (-1 for ``t0``).  None when
    the walk meets a wall or loses its way (an orientation that rounding decides otherwise than
    the graph did); the caller then searches the channel instead."""
    cap = 2 * len(mesh.tris) + 16
    out_t = np.empty(cap, dtype=np.int64)
    out_s = np.empty(cap, dtype=np.int64)
    n = _walk(
        mesh.verts, mesh.tris, mesh.across, mesh.back, np.ascontiguousarray(bends, dtype=np.float64),
        t0, out_t, out_s,
    )  # fmt: skip
    if n < 0:
        return None
    return out_t[:n].tolist(), out_s[:n].tolist()


@njit(cache=True)
def _corner_at(verts, tris, t, px, py):
    """The corner of triangle ``t`` at the point (px, py), or -1."""
    for c in range(3):
        v = tris[t, c]
        if verts[v, 0] == px and verts[v, 1] == py:
            return c
    return -1


@njit(cache=True)
def _walk(verts, tris, across, back, bends, t0, out_t, out_s):
    """:func:`walk`'s channel into ``out_t`` and ``out_s``; its length, or -1."""
    cap = len(out_t)
    out_t[0], out_s[0] = t0, -1
    n = 1
    t = t0
    steps = 0
    last = len(bends) - 2
    for i in range(last + 1):
        px, py = bends[i, 0], bends[i, 1]
        qx, qy = bends[i + 1, 0], bends[i + 1, 1]
        while True:
            steps += 1
            if steps > cap or n >= cap:
                return -1
            if i == last:  # the goal: in t, or on its side or corner
                inside = True
                for j in range(3):
                    a, b = tris[t, j], tris[t, (j + 1) % 3]
                    if _cross(verts[a, 0], verts[a, 1], verts[b, 0], verts[b, 1], qx, qy) < 0.0:
                        inside = False
                if inside:
                    return n
            elif _corner_at(verts, tris, t, qx, qy) >= 0:
                break  # at the next bend
            dx, dy = qx - px, qy - py
            c = _corner_at(verts, tris, t, px, py)
            if c >= 0:  # on a corner of t: out by the far side, on through a corner, or round
                v1, v2 = tris[t, (c + 1) % 3], tris[t, (c + 2) % 3]
                u1x, u1y = verts[v1, 0] - px, verts[v1, 1] - py
                u2x, u2y = verts[v2, 0] - px, verts[v2, 1] - py
                o1 = dx * u1y - dy * u1x  # > 0: the first far corner lies left of the way on
                o2 = dx * u2y - dy * u2x
                if o1 < 0.0 < o2:
                    e = (c + 1) % 3
                elif o1 == 0.0 and dx * u1x + dy * u1y > 0.0:
                    px, py = verts[v1, 0], verts[v1, 1]  # straight through that corner
                    continue
                elif o2 == 0.0 and dx * u2x + dy * u2y > 0.0:
                    px, py = verts[v2, 0], verts[v2, 1]
                    continue
                else:
                    m = _round(verts, tris, across, back, t, tris[t, c], dx, dy, out_t, out_s, n)
                    if m < 0:
                        return -1
                    n = m
                    t = out_t[n - 1]
                    continue
            else:  # inside t or on a side: out by the side the way crosses, or through a corner
                e = -1
                for j in range(3):
                    a, b = tris[t, j], tris[t, (j + 1) % 3]
                    oa = dx * (verts[a, 1] - py) - dy * (verts[a, 0] - px)
                    ob = dx * (verts[b, 1] - py) - dy * (verts[b, 0] - px)
                    if oa < 0.0 < ob:
                        e = j
                        break
                    if oa == 0.0 and dx * (verts[a, 0] - px) + dy * (verts[a, 1] - py) > 0.0:
                        px, py = verts[a, 0], verts[a, 1]
                        e = -2
                        break
                if e == -2:
                    continue
                if e < 0:
                    return -1
            nt = across[t, e]
            if nt < 0:
                return -1
            out_t[n], out_s[n] = nt, back[t, e]
            n += 1
            t = nt
    return -1


@njit(cache=True)
def _round(verts, tris, across, back, t, v, dx, dy, out_t, out_s, n):
    """From triangle ``t`` round its corner ``v`` to the triangle whose corner there holds the
    direction (dx, dy), the triangles passed appended to ``out_t``/``out_s`` from ``n``: clockwise,
    or, when that meets a wall first, counter-clockwise.  The new length, or -1."""
    px, py = verts[v, 0], verts[v, 1]
    for way in range(2):
        m, at = n, t
        for _ in range(len(out_t)):
            c = 0
            while tris[at, c] != v:
                c += 1
            v1, v2 = tris[at, (c + 1) % 3], tris[at, (c + 2) % 3]
            c1 = (verts[v1, 0] - px) * dy - (verts[v1, 1] - py) * dx  # cross(u1, d) >= 0 ...
            c2 = dx * (verts[v2, 1] - py) - dy * (verts[v2, 0] - px)  # ... and cross(d, u2) >= 0
            if at != t and c1 >= 0.0 and c2 >= 0.0:
                return m
            e = c if way == 0 else (c + 2) % 3  # the side from v (clockwise), or to v
            nt = across[at, e]
            if nt < 0 or nt == t or m >= len(out_t):
                break
            out_t[m], out_s[m] = nt, back[at, e]
            m += 1
            at = nt
    return -1


@njit(cache=True, inline="always")
def _cross(ax, ay, bx, by, px, py):
    """Twice the signed area of a, b, p: positive when p lies left of a -> b."""
    return (bx - ax) * (py - ay) - (by - ay) * (px - ax)
