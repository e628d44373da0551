"""The navigation mesh: the constrained triangulation of a free space, with its neighbours and a
grid that finds the triangle holding a point.

The free space's polygons are triangulated with their edges as constraints
(``shapely.constrained_delaunay_triangles``: GEOS's, exact on the obstacles'
own vertices, which are the only places a shortest path bends; in strips when
it holds many holes, see :func:`triangulate`).  A :class:`Mesh` keeps the
triangles as plain arrays, so it is built once (for a stored layer's whole
map, or a corridor's free space) and searched many times.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from numba import njit
from numpy.typing import NDArray

from .errors import Stopped

# The grid's cells hold about this many triangles each, on average over the mesh's box.
CELL_TRIANGLES = 2.0
# A triangle is listed in every cell its box meets; the cells are made larger until the lists hold
# at most this many entries a triangle (long thin triangles meet many cells).
MAX_ENTRIES = 6.0


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangulated free space.

    ``verts`` (n x 2) are the corners; ``tris`` (m x 3) each triangle's
    corners, counter-clockwise; ``across[t, e]`` the triangle beyond side
    ``e`` of ``t`` (from its corner ``e`` to the next), -1 where that side is
    a wall.  The grid lists, for each of its ``shape`` cells of side ``cell``
    from ``origin``, the triangles whose boxes meet it: ``items[starts[c] :
    starts[c + 1]]``, in triangle order."""

    verts: NDArray[np.float64]
    tris: NDArray[np.intp]
    across: NDArray[np.intp]
    origin: tuple[float, float]
    cell: float
    shape: tuple[int, int]  # columns, rows
    starts: NDArray[np.int64]
    items: NDArray[np.int32]

    def __len__(self) -> int:
        return len(self.tris)

    @property
    def nbytes(self) -> int:
        """The memory its arrays hold, with those the interval search reads."""
        held = (self.verts, self.tris, self.across, self.starts, self.items, self.back)
        return sum(a.nbytes for a in held) + self.wedges.nbytes

    @cached_property
    def back(self) -> NDArray[np.int8]:
        """``back[t, e]``: which side of ``across[t, e]`` is side ``e`` of ``t`` (-1 at a wall)."""
        nb = self.across[np.maximum(self.across, 0)]  # the neighbours' own neighbours
        own = np.arange(len(self.tris))[:, None, None]
        out = np.argmax(nb == own, axis=2).astype(np.int8)
        out[self.across < 0] = -1
        return out

    @cached_property
    def span(self) -> float:
        """The larger side of the box round its vertices."""
        return float(np.ptp(self.verts, axis=0).max()) if len(self.verts) else 0.0

    @cached_property
    def everywhere(self) -> NDArray[np.bool_]:
        """Every triangle, as a search's mask of the triangles it may enter."""
        return np.ones(len(self.tris), dtype=bool)

    @cached_property
    def wedges(self) -> Wedges:
        """The mesh's wedges: about each vertex, the runs of its triangles joined by the sides
        that meet there (one about a vertex in the open, one each side where obstacles touch at
        a point: a pinch no path goes through)."""
        return _wedges(self)

    def locate(self, point: NDArray[np.float64] | tuple[float, float]) -> int | None:
        """The first triangle that holds ``point``, its sides included; None when none does."""
        px, py = float(point[0]), float(point[1])
        cx = math.floor((px - self.origin[0]) / self.cell)
        cy = math.floor((py - self.origin[1]) / self.cell)
        nx, ny = self.shape
        if not (0 <= cx < nx and 0 <= cy < ny):
            return None
        c = cy * nx + cx
        cand = self.items[self.starts[c] : self.starts[c + 1]]
        if not len(cand):
            return None
        p = self.verts[self.tris[cand]]
        a, b, q = p[:, 0], p[:, 1], p[:, 2]

        def side(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
            return (v[:, 0] - u[:, 0]) * (py - u[:, 1]) - (v[:, 1] - u[:, 1]) * (px - u[:, 0])

        s1, s2, s3 = side(a, b), side(b, q), side(q, a)
        inside = ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))
        hit = np.flatnonzero(inside)
        return int(cand[hit[0]]) if len(hit) else None


@dataclass(frozen=True, eq=False)
class Wedges:
    """A mesh's wedges.  ``of[t, k]`` is the wedge that corner ``k`` of triangle ``t`` lies in;
    wedge ``w`` is about vertex ``vertex[w]``, ``angle[w]`` radians of free ground wide, with
    ``walls[w]`` walls (2 at an obstacle's corner, 0 in the open).  ``w1[w]`` and ``w2[w]`` are
    the directions its two walls leave the vertex in (zero in the open); ``turns[w]`` whether a
    shortest path may bend there: at a wall, and where the wedge is wider than a half-turn (or
    within rounding of one, a wall's straight run, which costs a search nodes, never a path)."""

    of: NDArray[np.int64]
    vertex: NDArray[np.int64]
    angle: NDArray[np.float64]
    walls: NDArray[np.int64]
    w1: NDArray[np.float64]
    w2: NDArray[np.float64]
    turns: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.vertex)

    @property
    def nbytes(self) -> int:
        return sum(
            a.nbytes for a in (self.of, self.vertex, self.angle, self.walls, self.w1, self.w2, self.turns)
        )


def _wedges(m: Mesh) -> Wedges:
    """The wedges of ``m``: its triangles' corners joined across every side that is no wall."""
    n = len(m.tris)
    parent = _join(m.tris, m.across, m.back.astype(np.int64))
    roots, of = np.unique(parent, return_inverse=True)
    of = of.reshape(n, 3).astype(np.int64)
    vertex = m.tris.ravel()[np.unique(of.ravel(), return_index=True)[1]].astype(np.int64)
    p = m.verts[m.tris]
    angle = np.zeros(len(roots))
    for k in range(3):
        u, v = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
        np.add.at(angle, of[:, k], np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], (u * v).sum(axis=1)))
    # A wall side k of t (from corner k to k + 1) bounds the wedge of each of its two ends.
    t, side = np.nonzero(m.across < 0)
    a, b = m.tris[t, side], m.tris[t, (side + 1) % 3]
    slot = np.concatenate([of[t, side], of[t, (side + 1) % 3]])
    d = np.concatenate([m.verts[b] - m.verts[a], m.verts[a] - m.verts[b]])
    order = np.argsort(slot, kind="stable")
    slot, d = slot[order], d[order]
    walls = np.bincount(slot, minlength=len(roots)).astype(np.int64)
    at = np.searchsorted(slot, np.arange(len(roots)))
    two = (walls == 2)[:, None]
    w1 = np.where(two, d[np.minimum(at, max(len(d) - 1, 0))] if len(d) else 0.0, 0.0)
    w2 = np.where(two, d[np.minimum(at + 1, max(len(d) - 1, 0))] if len(d) else 0.0, 0.0)
    turns = (walls > 0) & (angle > math.pi * (1 - 1e-9))
    return Wedges(of, vertex, angle, walls, w1, w2, turns)


@njit(cache=True)
def _join(tris, across, back):
    """Union-find over the triangles' corners (``3 * t + k``): each corner joined to the same
    vertex's corner in the triangle across either side that meets it.  Answers each corner's
    representative."""
    n = len(tris)
    parent = np.arange(3 * n)
    for t in range(n):
        for k in range(3):
            o = across[t, k]
            if o < 0:
                continue
            j = back[t, k]  # side j of o is side k of t, the other way round
            for a, b in ((3 * t + k, 3 * o + (j + 1) % 3), (3 * t + (k + 1) % 3, 3 * o + j)):
                while parent[a] != a:
                    parent[a] = parent[parent[a]]
                    a = parent[a]
                while parent[b] != b:
                    parent[b] = parent[parent[b]]
                    b = parent[b]
                if a != b:
                    parent[max(a, b)] = min(a, b)
    for i in range(3 * n):
        r = i
        while parent[r] != r:
            r = parent[r]
        parent[i] = r
    return parent


def mesh(free: Any, *, strips: bool = True, stop: Callable[[], bool] | None = None) -> Mesh:
    """The mesh of the free space ``free`` (a polygon or multipolygon), with its grid.

    ``stop()`` is asked before each strip is triangulated (a strip holds about
    :data:`STRIP_HOLES` holes) and after the last: :class:`~.errors.Stopped` when it says so."""
    verts, tris, across = _triangulate(free, strips=strips, stop=stop)
    return of_triangles(verts, tris, across)


def of_triangles(verts: NDArray[np.float64], tris: NDArray[np.intp], across: NDArray[np.intp]) -> Mesh:
    """A mesh of triangles already made (as :func:`mesh` makes them, or as stored), with its grid."""
    if not len(tris):
        empty = np.zeros(1, dtype=np.int64)
        return Mesh(verts, tris, across, (0.0, 0.0), 1.0, (0, 0), empty, np.zeros(0, dtype=np.int32))
    corners = verts[tris]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    x0, y0 = lo.min(axis=0)
    x1, y1 = hi.max(axis=0)
    span = max(x1 - x0, y1 - y0, 1e-9)
    cell = max(math.sqrt(max((x1 - x0) * (y1 - y0), span * span * 1e-6) * CELL_TRIANGLES / len(tris)), 1e-9)
    while True:
        i0 = np.floor((lo - (x0, y0)) / cell).astype(np.int64)
        i1 = np.floor((hi - (x0, y0)) / cell).astype(np.int64)
        w = i1[:, 0] - i0[:, 0] + 1
        counts = w * (i1[:, 1] - i0[:, 1] + 1)
        if counts.sum() <= MAX_ENTRIES * len(tris):
            break
        cell *= 1.5
    nx, ny = int(i1[:, 0].max()) + 1, int(i1[:, 1].max()) + 1
    tri = np.repeat(np.arange(len(tris), dtype=np.int32), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    k = np.arange(len(tri), dtype=np.int64) - first
    ww = w[tri]
    cells = (i0[tri, 1] + k // ww) * nx + i0[tri, 0] + k % ww
    order = np.argsort(cells, kind="stable")  # within a cell, in triangle order
    starts = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(cells, minlength=nx * ny), out=starts[1:])
    return Mesh(verts, tris, across, (float(x0), float(y0)), float(cell), (nx, ny), starts, tri[order])


STRIP_HOLES = 1024


def _triangulate(
    free: Any, *, strips: bool = True, stop: Callable[[], bool] | None = None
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
    if stop is None:
        tris = shapely.get_parts(shapely.constrained_delaunay_triangles(pieces))
    else:  # a strip at a time, asking between them
        done = []
        for piece in pieces:
            if stop():
                raise Stopped
            done.append(shapely.constrained_delaunay_triangles(piece))
        if stop():  # and once more before the triangles are joined into the mesh
            raise Stopped
        tris = shapely.get_parts(np.array(done, dtype=object))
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
            return _triangulate(free, strips=False, stop=stop)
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


def walled_in(mesh: Mesh, t0: int, t1: int) -> tuple[bool, bool]:
    """Whether the free ground holding triangle ``t0`` (the start's), and that holding ``t1`` (the
    goal's), is walled in: a piece of the mesh that never reaches its outer box.

    The mesh of a whole layer is a box less the obstacles: the ground round a
    point in a courtyard, or in a yard closed by touching houses, is a piece of
    its own, away from the box.  The two pieces are walked a triangle at a
    time by turns, each until it reaches a side on the box (open ground) or
    has no triangle left (walled in), and the walks end when one end is found
    walled in: the cost is about twice the smaller piece's.  The other end is
    then said to be open, though it may be walled in too.  ``(False, False)``
    when the two ends are on one piece."""
    if t0 == t1:
        return False, False
    edge = _box_sides(mesh, mesh.verts.min(axis=0), mesh.verts.max(axis=0))
    seen = [{t0}, {t1}]
    todo = [[t0], [t1]]
    state: list[bool | None] = [None, None]  # True: walled in; False: reaches the box
    while (state[0] is None or state[1] is None) and True not in state:
        for i in (0, 1):
            if state[i] is not None:
                continue
            if not todo[i]:
                state[i] = True
                continue
            t = todo[i].pop()
            if edge[t]:
                state[i] = False
                continue
            for n in mesh.across[t].tolist():
                if n >= 0 and n not in seen[i]:
                    if n in seen[1 - i]:
                        return False, False  # one piece after all
                    seen[i].add(n)
                    todo[i].append(n)
    return bool(state[0]), bool(state[1])


def _box_sides(mesh: Mesh, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Each triangle: whether one of its walls lies on the mesh's outer box."""
    a = mesh.verts[mesh.tris]
    b = mesh.verts[np.roll(mesh.tris, -1, axis=1)]
    side = np.zeros(mesh.across.shape, dtype=bool)
    for k in (0, 1):
        for v in (lo[k], hi[k]):
            side |= (a[..., k] == v) & (b[..., k] == v)
    return np.asarray((side & (mesh.across < 0)).any(axis=1), dtype=bool)
