"""Planning: the shortest path between two points among polygons, and alternatives around them.

The free space of a corridor (an ellipse around the two points, less
every obstacle in it) is triangulated with its obstacles' edges as
constraints (``shapely.constrained_delaunay_triangles``: GEOS's, kept by
shapely, and exact on the obstacles' own vertices, which are the only
places a shortest path bends; in strips when it holds many footprints, see
:func:`_triangulate`).  A path from one point to the other crosses a
sequence of triangles, a *channel*; the shortest path inside a channel is
its funnel, and channels are homotopy classes: two different simple
channels between the same triangles enclose an obstacle between them.

:func:`channels` searches the channels best first (A* over channel
prefixes, as TRA* does).  A prefix is valued by the exact length to the
apex of its funnel plus the straight way on from there through its last
edge to the goal, a lower bound of every channel that extends it; the first
complete channel taken is the shortest of all.  The search goes on for the
alternatives, taking each next complete channel in order of length that
shares at most :data:`MAX_SHARED` of its length with every one taken before
(alternatives, not the best path nudged past one more obstacle), up to
:data:`MAX_STRETCH` times the best length, and within :data:`ALT_BUDGET`
times the work the best path took (a grid of streets has many channels of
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

:func:`corridor` is an ellipse round the two points, and :func:`exit_bound`
what proves it big enough: no path that leaves it can be shorter.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

MAX_SHARED = 0.5  # of an alternative's length, within SHARE_WIDTH of a shorter one
SHARE_WIDTH = 0.02  # of the straight distance between the ends (at least 1 m)
MAX_STRETCH = 2.0  # alternatives are at most this many times the best length
# Prefixes kept per (triangle, entry edge) once the best path is found: bounds the search for
# alternatives.  Before, every prefix the prunings keep is searched: a cap there could drop the best.
VISITS = 8
BUDGET = 200_000  # prefixes expanded per search
CHECKPOINT = 32  # a node in so many keeps the set of triangles its channel has passed
# A prefix is dropped only when it is longer by more than rounding could make it: two ways of one
# length found through different channels, a few units in the last place apart, both stay.
TIE = 1 + 1e-12
ALT_BUDGET = 4  # the alternatives may expand this many times what the best path took (and 500 more)
STOP_EVERY = 256  # prefixes expanded between two askings whether to stop (a few milliseconds)


@dataclass(frozen=True)
class Channel:
    """A channel: its triangles, its funnel (the shortest path within it) and that path's length,
    and a guide route inside it, off every obstacle, close to the funnel."""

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


ELLIPSE_SIDES = 64  # of the polygon a corridor is drawn as, its corners on the ellipse


def corridor(s: NDArray[np.float64], g: NDArray[np.float64], reach: float) -> Any:
    """The ellipse of the points whose ways from ``s`` and to ``g`` add up to ``reach``, drawn as
    a polygon with its corners on it: no path of length ``reach`` or less leaves the ellipse, so
    it holds every path worth searching with far less ground than a box round the two points."""
    c = (s + g) / 2
    half = float(np.hypot(*(g - s))) / 2
    major = max(reach / 2, half * (1 + 1e-9))
    minor = math.sqrt(major * major - half * half)
    u = (g - s) / (2 * half) if half > 0 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    t = np.linspace(0.0, 2 * math.pi, ELLIPSE_SIDES, endpoint=False)
    ring = c + np.outer(major * np.cos(t), u) + np.outer(minor * np.sin(t), v)
    return shapely.Polygon(ring)


def exit_bound(s: NDArray[np.float64], g: NDArray[np.float64], cor: Any) -> float:
    """A lower bound on any path from ``s`` to ``g`` that leaves the convex corridor ``cor``: it
    reaches one of its sides, so it is no shorter than the shortest way via that side."""
    ring = shapely.get_coordinates(cor.exterior)
    sp, gp = (float(s[0]), float(s[1])), (float(g[0]), float(g[1]))
    return min(
        _via_segment(sp, (float(p[0]), float(p[1])), (float(q[0]), float(q[1])), gp)
        for p, q in itertools.pairwise(ring)
    )


def wall(geom: Any, size: float) -> Any:
    """An obstacle as a wall of the free space: polygons as they are, points and lines as
    squares and strips ``size`` wide (the tightening sees the points themselves)."""
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return geom
    return shapely.buffer(geom, size, cap_style="square", join_style="mitre", quad_segs=1)


def free_space(box: Any, obstacles: list[Any]) -> Any:
    """The corridor less every obstacle shape (polygons; points and lines given as tiny
    polygons) that meets it.

    A valid polygon without holes, strictly inside the corridor and meeting no other
    obstacle, is a hole of the free space as it is.  Only the others (walls shared,
    courtyards, the corridor's edge crossed) go through a union and a difference, and that
    with the corridor alone: each plain hole then goes into the piece of what is left that
    holds it (a courtyard's inside is a piece of its own).  The same ground as the difference
    taken with every hole in place, in two thirds of the time at 1e4 footprints."""
    if not obstacles:
        return box
    shapes = np.asarray(obstacles, dtype=object)
    shapely.prepare(box)  # tested against every obstacle twice
    near = shapes[shapely.intersects(box, shapes)]
    if not len(near):
        return box
    i, j = shapely.STRtree(near).query(near, predicate="intersects")
    meets = np.zeros(len(near), dtype=bool)
    meets[i[i != j]] = True
    plain = (
        ~meets
        & (shapely.get_type_id(near) == shapely.GeometryType.POLYGON)
        & (shapely.get_num_interior_rings(near) == 0)
        & shapely.contains_properly(box, near)
        & shapely.is_valid(near)
    )
    holes, rest = shapely.get_exterior_ring(near[plain]), near[~plain]
    if not len(rest):
        return shapely.polygons(box.exterior, holes=holes)
    left = shapely.get_parts(shapely.difference(box, shapely.union_all(rest)))
    left = left[shapely.get_type_id(left) == shapely.GeometryType.POLYGON]
    if not len(left):
        return shapely.Polygon()
    if len(left) == 1:
        return _with_holes(left[0], holes)
    # A plain hole meets no other obstacle and not the corridor's edge: it lies inside one piece,
    # and so does each of its vertices.
    corner = shapely.points(shapely.get_coordinates(shapely.get_point(holes, 0)))
    hole, piece = shapely.STRtree(left).query(corner, predicate="within")
    return shapely.MultiPolygon([_with_holes(part, holes[hole[piece == k]]) for k, part in enumerate(left)])


def _with_holes(part: Any, holes: NDArray[Any]) -> Any:
    """A polygon with more holes, each inside it and apart from its own."""
    if not len(holes):
        return part
    return shapely.polygons(part.exterior, holes=[*part.interiors, *holes])


# GEOS's constrained triangulation of a polygon takes time growing as the square of its holes
# (round a route of 1.2 km in the 1e5 city, 4 700 holes: 0.9 s; of 2.4 km, 18 000: 12 s).  A free
# space with more holes is triangulated in strips of about this many, whose triangles are one
# triangulation of it (0.4 s and 2.5 s).  Smaller strips triangulate faster still, but their cuts
# cross more channels, and the search expands more prefixes than the triangulation saves.
STRIP_HOLES = 1024


def _triangulate(
    free: Any, *, strips: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.intp]]:
    """The free space's constrained triangles, each counter-clockwise as vertex indices, and their
    neighbours: ``across[t, e]`` is the triangle beyond side ``e`` of ``t`` (from its corner ``e``
    to the next), -1 where that side is a wall.

    A free space of many holes is cut into strips (:func:`_strips`) and each is triangulated on
    its own.  A strip's edge along a cut is the same chain of points in the two strips it parts
    (each computed on both sides alike but for the last bits, which :func:`_snap_along` makes
    one), and each triangulation keeps its polygon's edges: the triangles on the two sides meet
    along the same sides and are neighbours as any others.  The points on a cut are on the
    obstacles' edges or the corridor's (no cut passes through a vertex, so none runs along an
    edge, and the cuts run one way only, so none meet): no path bends at them, and no channel
    goes round one.  Should the two sides of a cut ever not meet (a side along a cut with
    nothing beyond it, or one side had by three triangles), the whole is triangulated at once
    instead, as ``strips=False`` does."""
    pieces, axis, cuts = _strips(free) if strips else (np.array([free], dtype=object), 0, np.zeros(0))
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(pieces))
    xy = shapely.get_coordinates(tris).reshape(len(tris), 4, 2)[:, :3].reshape(-1, 2)
    for c in cuts:
        _snap_along(xy, axis, c)
    # A point as one complex number (exactly), so the vertices are found by one sort of numbers.
    uniq, inv = np.unique(xy[:, 0] + 1j * xy[:, 1], return_inverse=True)
    verts = np.column_stack([uniq.real, uniq.imag])
    t = inv.reshape(-1, 3)
    p = verts[t]
    cw = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0]
    ) < 0
    t[cw] = t[cw][:, ::-1]
    # Each side as the pair of its ends, smaller first; a side two triangles share is a pair twice.
    a, b = t, np.roll(t, -1, axis=1)
    key = (np.minimum(a, b) * len(verts) + np.maximum(a, b)).ravel()
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    twin = np.flatnonzero(same)
    across = np.full(key.shape, -1, dtype=np.intp)
    first, second = order[twin], order[twin + 1]
    across[first], across[second] = second // 3, first // 3
    if len(cuts):
        ends = verts[np.stack([a.ravel(), b.ravel()], axis=1)][:, :, axis]
        along = (ends[:, 0] == ends[:, 1]) & np.isin(ends[:, 0], cuts)
        if (along & (across < 0)).any() or (same[1:] & same[:-1]).any():
            return _triangulate(free, strips=False)
    return verts, t, across.reshape(-1, 3)


SNAP_ULPS = 64  # two computations of one crossing of a cut lie within so many units in the last place


def _snap_along(xy: NDArray[np.float64], axis: int, cut: float) -> None:
    """The points on the cut at ``cut`` (their coordinate ``axis`` exactly it, as a clip puts
    them), each moved onto the first of those within :data:`SNAP_ULPS` of it, in place.  The
    clip of a hole crossing a cut may walk its ring the other way on the other side, and take
    the crossing from its edge's other end: the same point, but for the last few bits."""
    on = np.flatnonzero(xy[:, axis] == cut)
    if len(on) < 2:
        return
    other = 1 - axis
    v = xy[on, other]
    order = np.argsort(v, kind="stable")
    sv = v[order]
    near = np.diff(sv) <= SNAP_ULPS * np.spacing(np.maximum(np.abs(sv[:-1]), np.abs(sv[1:])))
    first = np.maximum.accumulate(np.where(np.concatenate([[True], ~near]), np.arange(len(sv)), 0))
    xy[on[order], other] = sv[first]


def _strips(free: Any) -> tuple[NDArray[Any], int, NDArray[np.float64]]:
    """The free space as strips across its longer side, each holding about :data:`STRIP_HOLES`
    holes (one strip when it has no more), the axis the cuts are across (0: x) and where they are.
    A cut lies midway between two neighbouring distinct coordinates of the vertices, so it passes
    through none, and the strips are taken by a clip to a box each."""
    whole = np.array([free], dtype=object), 0, np.zeros(0)
    k = -(-int(shapely.get_num_interior_rings(shapely.get_parts(free)).sum()) // STRIP_HOLES)
    if k < 2:
        return whole
    x0, y0, x1, y1 = free.bounds
    axis = 0 if x1 - x0 >= y1 - y0 else 1
    coord = np.unique(shapely.get_coordinates(free)[:, axis])
    at = (np.arange(1, k) * len(coord)) // k
    cuts = (coord[at - 1] + coord[at]) / 2
    cuts = np.unique(cuts[(cuts > coord[at - 1]) & (cuts < coord[at])])
    edges = [(x0, y0)[axis] - 1.0, *cuts.tolist(), (x1, y1)[axis] + 1.0]
    pieces = []
    for lo, hi in itertools.pairwise(edges):
        box = (lo, y0 - 1.0, hi, y1 + 1.0) if axis == 0 else (x0 - 1.0, lo, x1 + 1.0, hi)
        pieces.extend(shapely.get_parts(shapely.clip_by_rect(free, *box)))
    out = np.array(pieces, dtype=object)
    out = out[(shapely.get_type_id(out) == shapely.GeometryType.POLYGON) & (shapely.area(out) > 0)]
    return (out, axis, cuts) if shapely.is_valid(out).all() else whole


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


def _locate(corners: NDArray[np.float64], point: NDArray[np.float64]) -> int | None:
    """The first triangle (``corners``: n x 3 x 2) that holds ``point``, its sides included."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]

    def side(p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
        return (q[:, 0] - p[:, 0]) * (point[1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (point[0] - p[:, 0])

    u, v, w = side(a, b), side(b, c), side(c, a)
    inside = ((u >= 0) & (v >= 0) & (w >= 0)) | ((u <= 0) & (v <= 0) & (w <= 0))
    hit = np.flatnonzero(inside)
    return int(hit[0]) if len(hit) else None


def channels(
    free: Any,
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    k: int = 1,
    *,
    budget: int = BUDGET,
    prune: bool = True,
    stop: Callable[[], bool] | None = None,
) -> Search:
    """The shortest channel from ``s`` to ``g`` through ``free``, then up to ``k - 1`` alternatives.
    ``prune=False`` keeps the prefixes the long way to their apex or their last edge (to check
    the pruning).  ``stop()``, asked every :data:`STOP_EVERY` prefixes, ends the search with
    what it found so far.

    Raises ValueError when ``s`` or ``g`` is not in ``free``."""
    verts_arr, tri, across_arr = _triangulate(free)
    corners = verts_arr[tri]
    t0, t1 = _locate(corners, s), _locate(corners, g)
    verts: list[Pt] = list(map(tuple, verts_arr.tolist()))
    tris, across = tri.tolist(), across_arr.tolist()
    sp: Pt = (float(s[0]), float(s[1]))
    gp: Pt = (float(g[0]), float(g[1]))
    if t0 is None or t1 is None:
        raise ValueError("start" if t0 is None else "goal")
    width = max(1.0, SHARE_WIDTH * float(math.hypot(*(g - s))))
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
        if found and f > MAX_STRETCH * found[0].length:
            break
        t = nodes[n][0]
        if done:
            complete += 1
            portals, path = portals_of(n)
            pulled = [*_funnel([*portals, (gp, gp)]), gp]
            # The goal may be taken as the last bend too: said once.
            bends = [p for i, p in enumerate(pulled) if i == 0 or p != pulled[i - 1]]
            line = np.array(bends)
            length = _chain_length(bends[0], bends[1:])
            geom = shapely.LineString(line)
            if found:
                share = max(float(shapely.intersection(geom, z).length) for z in zones) / max(length, 1e-12)
                if share > MAX_SHARED:
                    continue
                shared.append(share)
            found.append(Channel(tuple(path), line, length, _guide(portals, gp, line)))
            if len(found) < k:  # the ground within SHARE_WIDTH of it, for the alternatives' shares
                zones.append(geom.buffer(width))
            if len(found) == 1:  # the alternatives get a share of the work the best path took
                budget = min(budget, expanded * (1 + ALT_BUDGET) + 500)
                for entry in waiting:
                    heapq.heappush(queue, entry)
                waiting.clear()
            continue
        apex, to_apex = state[n][0], state[n][3]
        if prune and to_apex > roots.get(apex, math.inf) * TIE:
            continue  # a shorter way to its apex was found after it was queued
        expanded += 1
        if expanded > budget:
            return Search(found, expanded, complete, True, len(tri), shared)
        if stop is not None and expanded % STOP_EVERY == 0 and stop():
            return Search(found, expanded, complete, True, len(tri), shared, stopped=True)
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
            if found and visits.get(seen, 0) >= VISITS:  # the alternatives only: see VISITS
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
    return Search(found, expanded, complete, False, len(tri), shared)


HUG = 0.05  # a guide point's share of the way from the funnel's crossing of an edge to its middle


def _guide(portals: list[tuple[Pt, Pt]], g: Pt, funnel: NDArray[np.float64]) -> NDArray[np.float64]:
    """The start, a point inside every edge the channel crosses, the goal: a route inside it.

    Each point is where the funnel (the shortest path in the channel) crosses
    the edge, moved :data:`HUG` of the way to the edge's middle: strictly
    inside the edge, so each step lies inside the triangle the two edges
    share, and the route runs off every obstacle but close to the taut path."""
    edges = np.array(portals[1:], dtype=float).reshape(-1, 2, 2)
    if not len(edges):
        return np.array([portals[0][0], g])
    mids = edges.mean(axis=1)
    hits = shapely.intersection(shapely.LineString(funnel), shapely.linestrings(edges))
    at = mids.copy()
    for k, h in enumerate(hits.tolist()):
        c = shapely.get_coordinates(h)
        if len(c):
            at[k] = c[0] + HUG * (mids[k] - c[0])
    return np.vstack([portals[0][0], at, g])
