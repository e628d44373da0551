"""The search: the shortest channel between two points of a mesh, and alternatives around it.

A path from one point to the other crosses a sequence of triangles of the
mesh (:mod:`._mesh`), a *channel*; the shortest path inside a channel is
its funnel, and channels are homotopy classes: two different simple
channels between the same triangles enclose an obstacle between them.

:func:`channels` searches the channels best first (A* over channel
prefixes, as TRA* does).  A prefix is valued by the exact length to the
apex of its funnel plus the straight way on from there through its last
edge to the goal, a lower bound of every channel that extends it; the first
complete channel taken is the shortest of all.  The search goes on for the
alternatives, taking each next complete channel in order of length that
shares at most ``rule.max_shared`` of its length with every one taken before
(alternatives, not the best path nudged past one more obstacle), up to
``rule.max_stretch`` times the best length, and within ``rule.alt_budget``
times the work the best path took (:class:`Rule`) (a grid of streets has many channels of
nearly one length: past that budget fewer alternatives are answered, and
the answer says the search was cut short).

The search drops a prefix that reaches its funnel's apex the long way, as
Polyanya's root pruning does.  The apex ``v`` lies on the shortest path
within the channel to every point past the prefix's last edge (a shortest
path in a sleeve of triangles crosses each of its edges once, so its way
to that edge is the prefix's funnel), so every completion passes ``v``
after exactly the prefix's length to it.  When another prefix reached
``v`` by a shorter way, that way and the same rest from ``v`` are a path
between the two points shorter than every completion: none of them is the
shortest path, and the prefix goes, when it is made and again when it
comes off the queue.  The shortest path's own prefixes reach each of its
bends by the shortest way there is, so they never go.  Where obstacles
meet at a point (two footprints touching at a corner, a pinch no channel
passes), a way to the point from one side would not go on from another,
but a channel bends round a vertex only where the free space there is
wider than a half-turn, and at a pinch at most one side is: the ways
compared all arrive on that side.

It drops, too, a prefix that is the long way to every point of its last
edge.  A funnel's two tips are in sight of its apex, so the way to the
apex and on in a straight line is a real way to each; the shortest found
to an edge's two ends bounds the way to each point of the edge, along it
(an edge of the triangulation lies in the free space), at worst where the
two bounds meet.  A prefix whose apex is farther from the whole edge than
that worst bound (its length to the apex added) is the long way to every
point of the edge, and every completion crosses the edge somewhere: none
is the shortest path, as above.  The shortest path's own prefixes are the
shortest way to where it crosses each edge, so they never go.

Alternatives come from the same search.  Until the best path is found it
prunes as for the best path alone, but the prefixes the long way to their
edge are set aside, not dropped; then they rejoin the queue, and the search
goes on with the first pruning only (a way round another block may well
reach an edge the long way, and on real footprints dropping them left most
requests for three paths with one).  Each alternative reaches every bend by
the shortest way the search found to it, so two ways that part and meet
again at a corner are one channel, not two.

"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numba import njit
from numpy.typing import NDArray

from . import _graph, _interval, _kernel
from ._funnel import Pt, State, _chain_length, _funnel, _push, _start, _to_segment, _via_segment
from ._mesh import Mesh
from .errors import OffMesh


@dataclass(frozen=True)
class Rule:
    """What makes a channel an alternative to those found before it, and how far the search for
    alternatives may look; a keyword option of :func:`channels`, passed whole.

    ``visits`` bounds the prefixes kept per (triangle, entry edge) once the best path is found, the
    alternatives' search alone: before, every prefix the prunings keep is searched, since a cap
    there could drop the best."""

    max_shared: float = 0.5  # of an alternative's length, within share_width of a shorter one
    share_width: float = 0.02  # of the straight distance between the ends (at least 1 m)
    max_stretch: float = 2.0  # alternatives are at most this many times the best length
    alt_budget: int = 4  # the alternatives may expand this many times what the best path took (and 500 more)
    visits: int = 8


RULE = Rule()  # the service's rule, said in every plan's diagnostics
BUDGET = 200_000  # prefixes expanded per search
CHECKPOINT = 32  # a node in so many keeps the set of triangles its channel has passed
# A prefix is dropped only when it is longer by more than rounding could make it: two ways of one
# length found through different channels, a few units in the last place apart, both stay.
TIE = 1 + 1e-12
STOP_EVERY = 256  # prefixes expanded between two askings whether to stop (a few milliseconds)


@dataclass(frozen=True)
class Channel:
    """A channel: its triangles, its funnel (the shortest path within it) and that path's length,
    and a guide route inside it, off every obstacle, a few vertices a bend of the funnel."""

    triangles: tuple[int, ...]
    path: NDArray[np.float64]
    length: float
    guide: NDArray[np.float64]


@dataclass
class Search:
    """What :func:`channels` found, and how far it looked."""

    found: list[Channel]
    expanded: int
    complete: int  # complete channels taken off the queue
    exhausted: bool  # the budget ran out before the search was done
    triangles: int
    shared: list[float] = field(default_factory=list)  # each alternative's share with shorter ones
    stopped: bool = False  # ``stop()`` said so (the deadline, the client gone) before it was done


def channels_python(
    mesh: Mesh,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    k: int = 1,
    *,
    budget: int = BUDGET,
    prune: bool = True,
    stop: Callable[[], bool] | None = None,
    rule: Rule = RULE,
) -> Search:
    """The shortest channel from ``s`` to ``g`` through ``mesh``, then up to ``k - 1`` alternatives
    by ``rule``.
    ``prune=False`` keeps the prefixes the long way to their apex or their last edge (to check
    the pruning).  ``stop()``, asked every :data:`STOP_EVERY` prefixes, ends the search with
    what it found so far.

    Raises :class:`~.errors.OffMesh` when ``s`` or ``g`` lies in no triangle of ``mesh``."""
    t0, t1 = _located(mesh, s, g)
    n_tri = len(mesh)
    verts: list[Pt] = list(map(tuple, mesh.verts.tolist()))
    tris, across = mesh.tris.tolist(), mesh.across.tolist()
    sp: Pt = (float(s[0]), float(s[1]))
    gp: Pt = (float(g[0]), float(g[1]))
    width = max(1.0, rule.share_width * float(math.hypot(*(g - s))))
    # A node: (triangle, parent node, portal as (left vertex, right vertex)); beside it, its depth
    # (its portal's index: the start is portal 0) and its funnel's state through that portal.
    nodes: list[tuple[int, int, tuple[int, int] | None]] = [(t0, -1, None)]
    depth: list[int] = [0]
    state: list[State] = [_start(sp)]
    # The triangles of the channel up to every node whose depth is a multiple of CHECKPOINT, so a
    # node's own are those since its last such ancestor and that ancestor's.
    passed: dict[int, frozenset[int]] = {0: frozenset((t0,))}

    def on_path(n: int) -> tuple[set[int], frozenset[int]]:
        recent = set()
        while depth[n] % CHECKPOINT:
            recent.add(nodes[n][0])
            n = nodes[n][1]
        return recent, passed[n]

    straight = math.hypot(gp[0] - sp[0], gp[1] - sp[1])
    queue: list[tuple[float, int, int, bool]] = [(straight, 0, 0, False)]
    if t0 == t1:  # one triangle holds both: the straight way is a channel of one triangle
        heapq.heappush(queue, (straight, -1, 0, True))
    visits: dict[tuple[int, int, int], int] = {}
    roots: dict[Pt, float] = {sp: 0.0}  # the shortest length found to each apex
    known: dict[int, float] = {}  # the shortest real way found to each vertex
    # Prefixes the long way to their whole last edge, set aside until the best path is found when
    # alternatives are asked for (with one path asked for, they go).
    waiting: list[tuple[float, int, int, bool]] = []
    found: list[Channel] = []
    shared: list[float] = []
    zones: list[Any] = []  # each path found, widened by the share's width
    expanded = complete = 0
    counter = 1

    def portals_of(n: int) -> tuple[list[tuple[Pt, Pt]], list[int]]:
        out, path = [], []
        while n >= 0:
            t, parent, portal = nodes[n]
            path.append(t)
            if portal is not None:
                out.append((verts[portal[0]], verts[portal[1]]))
            n = parent
        out.append((sp, sp))
        out.reverse()
        path.reverse()
        return out, path

    while queue and len(found) < k:
        f, _, n, done = heapq.heappop(queue)
        if found and f > rule.max_stretch * found[0].length:
            break
        t = nodes[n][0]
        if done:
            complete += 1
            portals, path = portals_of(n)
            geom = _take(portals, path, gp, found, shared, zones, rule.max_shared)
            if geom is None:
                continue
            if len(found) < k:  # the ground within share_width of it, for the alternatives' shares
                zones.append(geom.buffer(width))
            if len(found) == 1:  # the alternatives get a share of the work the best path took
                budget = min(budget, expanded * (1 + rule.alt_budget) + 500)
                for entry in waiting:
                    heapq.heappush(queue, entry)
                waiting.clear()
            continue
        apex, to_apex = state[n][0], state[n][3]
        if prune and to_apex > roots.get(apex, math.inf) * TIE:
            continue  # a shorter way to its apex was found after it was queued
        expanded += 1
        if expanded > budget:
            return Search(found, expanded, complete, True, n_tri, shared)
        if stop is not None and expanded % STOP_EVERY == 0 and stop():
            return Search(found, expanded, complete, True, n_tri, shared, stopped=True)
        recent, before = on_path(n)
        corner, beyond = tris[t], across[t]
        for e in range(3):
            nxt = beyond[e]
            if nxt < 0:
                continue  # a wall: an obstacle's edge or the corridor's
            if nxt in recent or nxt in before:
                continue  # a channel crosses a triangle once (so never back the way it came)
            # Crossing side e of a counter-clockwise triangle, its first end is on the right.
            right, left = corner[e], corner[e - 2]
            seen = (nxt, left, right) if left < right else (nxt, right, left)
            if found and visits.get(seen, 0) >= rule.visits:  # the alternatives only: see Rule
                continue
            nodes.append((nxt, n, (left, right)))
            m = len(nodes) - 1
            d = depth[n] + 1
            depth.append(d)
            if d % CHECKPOINT == 0:
                passed[m] = before | recent | {nxt}
            lp, rp = verts[left], verts[right]
            st = _push(state[n], (lp, rp))
            new_apex, to_b = st[0], st[3]
            long_way = aside = False
            if prune and new_apex != apex:  # a new apex: the long way to it goes
                best = roots.get(new_apex, math.inf)
                long_way = to_b > best * TIE
                if not long_way:
                    roots[new_apex] = min(best, to_b)
            if prune and not found and not long_way:
                # Each chain ends at an end of the edge: the way to the apex and on along it is a
                # real way there.
                dl = min(known.get(left, math.inf), to_b + _chain_length(new_apex, st[1]))
                dr = min(known.get(right, math.inf), to_b + _chain_length(new_apex, st[2]))
                known[left], known[right] = dl, dr
                w = math.hypot(lp[0] - rp[0], lp[1] - rp[1])
                worst = min(dl + w, dr + w, (dl + dr + w) / 2)  # known to every point of the edge
                aside = to_b + _to_segment(new_apex, lp, rp) > worst * TIE  # the long way to all of it
                long_way = aside and k == 1  # alternatives may yet go through it: it waits
            if long_way:
                nodes.pop()
                depth.pop()
                passed.pop(m, None)
                continue
            if not aside:
                visits[seen] = visits.get(seen, 0) + 1
            state.append(st)
            bound = to_b + _via_segment(new_apex, lp, rp, gp)
            entries = [(bound, counter, m, False)]
            if nxt == t1:
                end = _push(st, (gp, gp))
                whole = end[3] + math.hypot(gp[0] - end[0][0], gp[1] - end[0][1])
                entries.append((whole, counter + 1, m, True))
            counter += 2
            for entry in entries:
                if aside:
                    waiting.append(entry)
                else:
                    heapq.heappush(queue, entry)
    return Search(found, expanded, complete, False, n_tri, shared)


def channels(
    mesh: Mesh,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    k: int = 1,
    *,
    budget: int = BUDGET,
    prune: bool = True,
    stop: Callable[[], bool] | None = None,
    graph: _graph.Graph | None = None,
    rule: Rule = RULE,
) -> Search:
    """As :func:`channels_python`, with the search compiled (:mod:`._kernel`): the same prefixes in
    the same order, and the same answer, 5 to 50 times faster (about 3 us a prefix on a city's
    mesh of 60 000 triangles, against 8 to 20 us).

    One path (``k == 1``) is searched otherwise, and faster: over the mesh's tangent ``graph``
    when it is given (:mod:`._graph`), else by intervals (:mod:`._interval`), ``budget`` counting
    the corners or the intervals expanded.  Should the channel handed on not give the length the
    search found (which no test has seen), the channel search answers."""
    t0, t1 = _located(mesh, s, g)
    if k == 1 and prune:
        if graph is not None:
            one = by_graph(mesh, graph, s, g, t0, t1, budget=budget, stop=stop)
        else:
            one = shortest(mesh, s, g, t0, t1, budget=budget, stop=stop)
        if one is not None:
            return one
    return _by_channels(mesh, s, g, t0, t1, k, budget=budget, prune=prune, stop=stop, rule=rule)


def by_channels(
    mesh: Mesh,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    k: int = 1,
    *,
    budget: int = BUDGET,
    prune: bool = True,
    stop: Callable[[], bool] | None = None,
    rule: Rule = RULE,
) -> Search:
    """The compiled channel search alone, for every ``k``: :func:`channels_python`'s prefixes in
    the same order."""
    t0, t1 = _located(mesh, s, g)
    return _by_channels(mesh, s, g, t0, t1, k, budget=budget, prune=prune, stop=stop, rule=rule)


def by_graph(
    mesh: Mesh,
    graph: _graph.Graph,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    t0: int,
    t1: int,
    *,
    budget: int = BUDGET,
    stop: Callable[[], bool] | None = None,
) -> Search | None:
    """The shortest path over ``mesh``'s tangent ``graph``, handed on as the channel it runs in,
    with its funnel and guide: walked along the path (:func:`._graph.walk`), or, should the walk
    lose its way or its funnel not be the graph's path, found by the interval search let into
    the triangles the path touches alone.  None when that channel's path is not the graph's
    either, to within 1e-9."""
    length, bends, expanded, cut = _graph.query(mesh, graph, s, g, t0, t1, budget)
    if bends is None:
        return Search([], expanded, 0, cut, len(mesh))
    walked = _graph.walk(mesh, bends, t0)
    if walked is not None:
        found = _channel(mesh, s, g, *walked)
        if abs(found.length - length) <= 1e-9 * max(length, 1.0):
            return Search([found], expanded, 1, False, len(mesh))
    allowed = _graph.along(mesh, bends)
    allowed[t0] = allowed[t1] = True
    one = shortest(mesh, s, g, t0, t1, budget=budget, stop=stop, allowed=allowed)
    if one is None or not one.found or abs(one.found[0].length - length) > 1e-9 * max(length, 1.0):
        return None
    return Search(one.found, expanded + one.expanded, 1, False, len(mesh))


def shortest(
    mesh: Mesh,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    t0: int,
    t1: int,
    *,
    budget: int = BUDGET,
    stop: Callable[[], bool] | None = None,
    allowed: NDArray[np.bool_] | None = None,
) -> Search | None:
    """The shortest path from ``s`` (in triangle ``t0``) to ``g`` (in ``t1``) by the interval
    search, as a :class:`Search` of one channel at most: the triangles its nodes entered, whose
    funnel is the path; through the triangles ``allowed`` alone when given.  None when that
    funnel's length is not the search's, to within 1e-9."""
    n_tri = len(mesh)
    status, st = _interval.search(
        mesh,
        s,
        t0,
        g,
        t1,
        budget=budget,
        stop=stop,
        every=STOP_EVERY if stop is not None else 0,
        tie=TIE,
        allowed=allowed,
    )

    def searched(found: list[Channel], exhausted: bool, stopped: bool = False) -> Search:
        return Search(found, int(st.cnt[_interval.C_EXPANDED]), len(found), exhausted, n_tri, [], stopped)

    if status == _interval.ASK:
        return searched([], True, True)
    if status == _interval.BUDGET:
        return searched([], True)
    if status == _interval.DONE:
        return searched([], False)
    found = _channel(mesh, s, g, *st.channel(int(st.cnt[_interval.C_OUT])))
    length = float(st.out[0])
    if abs(found.length - length) > 1e-9 * max(length, 1.0):
        return None
    return searched([found], False)


def _channel(
    mesh: Mesh, s: NDArray[np.float64], g: NDArray[np.float64], path: list[int], sides: list[int]
) -> Channel:
    """The channel of the triangles ``path`` from ``s`` to ``g``, each entered by its side in
    ``sides`` (the first, ``s``'s own, by none): its funnel (compiled, as :func:`_take` pulls
    it) and guide."""
    verts, tris = mesh.verts, mesh.tris
    nv = len(verts)
    t, e = np.asarray(path[1:], dtype=np.int64), np.asarray(sides[1:], dtype=np.int64)
    lefts, rights = tris[t, e], tris[t, (e + 1) % 3]
    ends = np.array([s, g], dtype=np.float64)
    ids = _kernel.funnel(verts, ends, np.append(lefts, nv + 1), np.append(rights, nv + 1))
    pulled = [
        (float(verts[i, 0]), float(verts[i, 1]))
        if i < nv
        else (float(ends[i - nv, 0]), float(ends[i - nv, 1]))
        for i in [*ids.tolist(), nv + 1]
    ]
    bends = [p for i, p in enumerate(pulled) if i == 0 or p != pulled[i - 1]]
    line = np.array(bends)
    edges = np.stack([verts[lefts], verts[rights]], axis=1)
    guide = _guide_of(ends[0], edges, ends[1], line)
    return Channel(tuple(path), line, _chain_length(bends[0], bends[1:]), guide)


def _by_channels(
    mesh: Mesh,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    t0: int,
    t1: int,
    k: int,
    *,
    budget: int,
    prune: bool,
    stop: Callable[[], bool] | None,
    rule: Rule,
) -> Search:
    """The channel search of :func:`channels`, compiled."""
    verts, tris, across = mesh.verts, mesh.tris, mesh.across
    nv, n_tri = len(verts), len(mesh)
    sp: Pt = (float(s[0]), float(s[1]))
    gp: Pt = (float(g[0]), float(g[1]))
    ends = np.array([sp, gp], dtype=np.float64)
    # An end on a corner of its triangle is that vertex, as the Python search compares points.
    sid, gid = nv, nv + 1
    for c in tris[t0].tolist():
        if (float(verts[c, 0]), float(verts[c, 1])) == sp:
            sid = c
    for c in tris[t1].tolist():
        if (float(verts[c, 0]), float(verts[c, 1])) == gp:
            gid = c
    st = _State(START, nv + 2, n_tri)
    nodes, cnt = st.nodes, st.cnt
    nodes[0] = (t0, -1, -1, -1, 0, sid, 0, 0, 0, 0, 0)  # the root is a checkpoint: its set is t0
    st.sets[0] = t0
    cnt[_kernel.C_SETS] = 1
    st.nlen[0] = 0.0
    st.roots[sid] = 0.0
    cnt[_kernel.C_NODES], cnt[_kernel.C_COUNTER], cnt[_kernel.C_BUDGET] = 1, 1, budget
    cnt[_kernel.C_PENDING] = -1
    straight = math.hypot(gp[0] - sp[0], gp[1] - sp[1])
    cnt[_kernel.C_HEAP] = _kernel.heap_push(st.hf, st.hc, st.hn, st.hd, 0, straight, 0, 0, False)
    if t0 == t1:
        cnt[_kernel.C_HEAP] = _kernel.heap_push(st.hf, st.hc, st.hn, st.hd, 1, straight, -1, 0, True)
    width = max(1.0, rule.share_width * float(math.hypot(*(g - s))))
    found: list[Channel] = []
    shared: list[float] = []
    zones: list[Any] = []
    stretch_of = math.inf
    every = STOP_EVERY if stop is not None else 0

    def searched(exhausted: bool, stopped: bool = False) -> Search:
        return Search(
            found,
            int(cnt[_kernel.C_EXPANDED]),
            int(cnt[_kernel.C_COMPLETE]),
            exhausted,
            n_tri,
            shared,
            stopped,
        )

    while True:
        status = _kernel.run(
            verts, tris, across, ends, t1, gid, k == 1, prune, every, stretch_of,
            st.nodes, st.nlen, st.pool, st.sets, st.hf, st.hc, st.hn, st.hd, st.wf, st.wc, st.wn, st.wd,
            st.roots, st.known, st.visits, cnt, rule.visits, TIE,
        )  # fmt: skip
        if status == _kernel.GROW:
            st.grow()
            continue
        if status == _kernel.ASK:
            if stop is not None and stop():
                return searched(True, True)
            continue
        if status == _kernel.BUDGET:
            return searched(True)
        if status != _kernel.COMPLETE:
            break
        portals, path = st.portals(int(cnt[_kernel.C_OUT]), verts, sp)
        geom = _take(portals, path, gp, found, shared, zones, rule.max_shared)
        if geom is None:
            continue
        if len(found) >= k:
            break
        zones.append(geom.buffer(width))
        if len(found) == 1:
            cnt[_kernel.C_BUDGET] = min(budget, int(cnt[_kernel.C_EXPANDED]) * (1 + rule.alt_budget) + 500)
            st.release()
            stretch_of = rule.max_stretch * found[0].length
        cnt[_kernel.C_FOUND] = len(found)
    return searched(False)


def _located(mesh: Mesh, s: NDArray[np.float64], g: NDArray[np.float64]) -> tuple[int, int]:
    """The triangles holding ``s`` and ``g``; :class:`~.errors.OffMesh` when one lies in none."""
    t0, t1 = mesh.locate(s), mesh.locate(g)
    if t0 is None or t1 is None:
        raise OffMesh("start" if t0 is None else "goal")
    return t0, t1


def _take(
    portals: list[tuple[Pt, Pt]],
    path: list[int],
    gp: Pt,
    found: list[Channel],
    shared: list[float],
    zones: list[Any],
    max_shared: float,
) -> Any:
    """A complete channel off the queue: its funnel, and whether it is an answer.  The first always
    is; each next one when it shares at most ``max_shared`` of its length with the ``zones``
    round those found before.  Taken, it goes on ``found`` (its share on ``shared``) and its line
    is returned; else None."""
    pulled = [*_funnel([*portals, (gp, gp)]), gp]
    # The goal may be taken as the last bend too: said once.
    bends = [p for i, p in enumerate(pulled) if i == 0 or p != pulled[i - 1]]
    line = np.array(bends)
    length = _chain_length(bends[0], bends[1:])
    geom = shapely.LineString(line)
    if found:
        share = max(float(shapely.intersection(geom, z).length) for z in zones) / max(length, 1e-12)
        if share > max_shared:
            return None
        shared.append(share)
    found.append(Channel(tuple(path), line, length, _guide(portals, gp, line)))
    return geom


START = 1024  # nodes (and queue entries) the compiled search starts with room for; it doubles them


class _State:
    """The compiled search's arrays: those it grows by doubling when it says so, and those over the
    mesh's vertices (and the two ends) and triangle sides."""

    def __init__(self, cap: int, points: int, triangles: int) -> None:
        self.nodes = np.zeros((cap, _kernel.N_FIELDS), dtype=np.int64)
        self.nlen = np.zeros(cap, dtype=np.float64)
        self.pool = np.zeros(8 * cap, dtype=np.int64)
        self.sets = np.zeros(8 * cap, dtype=np.int64)
        self.hf, self.hc = np.zeros(cap, dtype=np.float64), np.zeros(cap, dtype=np.int64)
        self.hn, self.hd = np.zeros(cap, dtype=np.int64), np.zeros(cap, dtype=np.bool_)
        self.wf, self.wc = np.zeros(cap, dtype=np.float64), np.zeros(cap, dtype=np.int64)
        self.wn, self.wd = np.zeros(cap, dtype=np.int64), np.zeros(cap, dtype=np.bool_)
        self.roots = np.full(points, np.inf)
        self.known = np.full(points, np.inf)
        self.visits = np.zeros(3 * triangles, dtype=np.int32)
        self.cnt = np.zeros(_kernel.N_COUNTERS, dtype=np.int64)

    def grow(self) -> None:
        """Every growing array twice as long: the search asks rarely (the sizes double), and it
        may need more of any one of them than is free at once (a long chain, every waiting
        prefix back on the queue)."""
        for name in ("nodes", "nlen", "pool", "sets", "hf", "hc", "hn", "hd", "wf", "wc", "wn", "wd"):
            old = getattr(self, name)
            new = np.zeros((2 * len(old), *old.shape[1:]), dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    def release(self) -> None:
        """The waiting prefixes back on the queue, with room made for them first."""
        c = self.cnt
        while c[_kernel.C_HEAP] + c[_kernel.C_WAIT] + 8 > len(self.hf):
            self.grow()
        _kernel.release(self.hf, self.hc, self.hn, self.hd, self.wf, self.wc, self.wn, self.wd, c)

    def portals(self, n: int, verts: NDArray[np.float64], sp: Pt) -> tuple[list[tuple[Pt, Pt]], list[int]]:
        """The portals of node ``n``'s channel from the start, and its triangles."""
        out: list[tuple[Pt, Pt]] = []
        path: list[int] = []
        while n >= 0:
            tri, parent, left, right = self.nodes[n, :4].tolist()
            path.append(tri)
            if parent >= 0:
                out.append(
                    (
                        (float(verts[left, 0]), float(verts[left, 1])),
                        (float(verts[right, 0]), float(verts[right, 1])),
                    )
                )
            n = parent
        out.append((sp, sp))
        out.reverse()
        path.reverse()
        return out, path


HUG = 0.05  # a guide point's share of the way from the funnel's crossing of an edge to its middle
RUN = 4096  # the most edges one straight piece of a guide crosses (the pull's work is their square)


def _guide(portals: list[tuple[Pt, Pt]], g: Pt, funnel: NDArray[np.float64]) -> NDArray[np.float64]:
    """A route inside the channel from the start to the goal, off every obstacle and close to the
    funnel (the shortest path in the channel), with few vertices.

    First a point inside every edge the channel crosses: where the funnel crosses the edge,
    moved :data:`HUG` of the way to the edge's middle, so at least half that share of the edge
    from either end.  Then that route pulled straight (:func:`_pull`): each piece as long as it
    crosses every edge between its ends in order, and as far from their ends.  A piece between
    two points of the channel that crosses each edge between them lies inside the triangles
    between them, so the route stays in the channel and off every obstacle, and the string the
    core tightens from it has a few processors a bend, not one an edge."""
    edges = np.array(portals[1:], dtype=float).reshape(-1, 2, 2)
    return _guide_of(np.array(portals[0][0], dtype=float), edges, np.array(g, dtype=float), funnel)


def _guide_of(
    start: NDArray[np.float64],
    edges: NDArray[np.float64],
    g: NDArray[np.float64],
    funnel: NDArray[np.float64],
) -> NDArray[np.float64]:
    """:func:`_guide` of the channel from ``start`` across ``edges`` (each an edge's two ends, in
    the order crossed) to ``g``."""
    if not len(edges):
        return np.array([start, g])
    mids = edges.mean(axis=1)
    at, hit = _crossings(np.ascontiguousarray(funnel, dtype=np.float64), edges)
    dense = np.vstack([start, np.where(hit[:, None], at + HUG * (mids - at), mids), g])
    return dense[_pull(dense, edges, HUG / 2)]


@njit(cache=True)
def _pull(dense, edges, margin):
    """Which of the points of ``dense`` (the start, a point inside each of ``edges`` in order,
    the goal) a route keeps: from each point kept, the next is the farthest one the straight
    way to which crosses every edge between them, in order, within ``margin`` of its length
    from either end (the points themselves are no nearer), up to :data:`RUN` edges on."""
    m = len(edges)
    keep = np.zeros(m + 2, dtype=np.bool_)
    keep[0] = keep[m + 1] = True
    i = 0
    while i < m + 1:
        best = i + 1
        for j in range(i + 2, min(m + 2, i + 2 + RUN)):
            if not _straight(dense, edges, margin, i, j):
                break
            best = j
        keep[best] = True
        i = best
    return np.nonzero(keep)[0]


@njit(cache=True)
def _straight(dense, edges, margin, i, j):
    """Whether the straight way from point ``i`` of ``dense`` to point ``j`` crosses edges ``i``
    to ``j - 2`` (those between them), in order, each within ``margin`` of its length from
    either end."""
    px, py = dense[i, 0], dense[i, 1]
    qx, qy = dense[j, 0], dense[j, 1]
    last = 0.0
    for k in range(i, j - 1):
        ax, ay, bx, by = edges[k, 0, 0], edges[k, 0, 1], edges[k, 1, 0], edges[k, 1, 1]
        d1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
        d2 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
        if not ((d1 < 0.0 < d2) or (d2 < 0.0 < d1)):
            return False
        t = d1 / (d1 - d2)
        if t < last:
            return False
        last = t
        e1 = (qx - px) * (ay - py) - (qy - py) * (ax - px)
        e2 = (qx - px) * (by - py) - (qy - py) * (bx - px)
        if e1 == e2:
            return False
        u = e1 / (e1 - e2)
        if not (margin <= u <= 1.0 - margin):
            return False
    return True


@njit(cache=True)
def _crossings(funnel, edges):
    """Where the funnel first meets each edge, the edges in the order it crosses them (so the
    search for each goes on from the funnel's piece that met the one before); and whether it
    does (a funnel along an edge meets it where it reaches it)."""
    m = len(edges)
    at = np.zeros((m, 2))
    hit = np.zeros(m, dtype=np.bool_)
    j0 = 0
    for i in range(m):
        ax, ay, bx, by = edges[i, 0, 0], edges[i, 0, 1], edges[i, 1, 0], edges[i, 1, 1]
        for j in range(j0, len(funnel) - 1):
            px, py, qx, qy = funnel[j, 0], funnel[j, 1], funnel[j + 1, 0], funnel[j + 1, 1]
            d1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
            d2 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
            d3 = (qx - px) * (ay - py) - (qy - py) * (ax - px)
            d4 = (qx - px) * (by - py) - (qy - py) * (bx - px)
            if d1 * d2 > 0.0 or d3 * d4 > 0.0:
                continue
            if d1 == d2:  # along the edge's line: where the piece reaches the edge
                ex, ey = bx - ax, by - ay
                ee = max(ex * ex + ey * ey, 1e-300)
                u0 = ((px - ax) * ex + (py - ay) * ey) / ee
                u1 = ((qx - ax) * ex + (qy - ay) * ey) / ee
                if max(u0, u1) < 0.0 or min(u0, u1) > 1.0:
                    continue
                u = min(max(u0, 0.0), 1.0)
                at[i, 0], at[i, 1] = ax + u * ex, ay + u * ey
            else:
                t = d1 / (d1 - d2)
                at[i, 0], at[i, 1] = px + t * (qx - px), py + t * (qy - py)
            hit[i] = True
            j0 = j
            break
    return at, hit
