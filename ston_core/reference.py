"""The exact reference: shortest homotopic path and a homotopy invariant.

This is Hershberger and Snoeyink's method ("Computing minimum length paths of
a given homotopy class", 1994) on a Delaunay triangulation:

1. triangulate the obstacles, together with the corners of a box far outside
   the data, with :class:`scipy.spatial.Delaunay`;
2. walk the route through the triangles, recording each edge it crosses;
3. cancel back-tracking (an edge crossed twice in a row);
4. run the funnel algorithm over the sleeve of the remaining edges.

The punctured box retracts onto the dual graph of the triangulation, so the
reduced edge sequence (with the start triangle) is a complete homotopy
invariant: two routes with the same end points are homotopic exactly when
their reduced sequences are equal.  All orientation tests are exact.

Examples
--------
>>> import numpy as np
>>> from ston_core.reference import Reference
>>> ref = Reference([[0.0, 0.0]], [[-1.0, -1.0], [1.0, 1.0]])
>>> path, length = ref.shortest([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0]])
>>> round(length, 6), path.tolist()
(2.828427, [[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0]])
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import Delaunay

from ._geometry import polyline_length
from ._predicates import orient, orient1
from ._validate import as_points
from .errors import ReferenceError_, ReferenceFailure, RouteTouchesObstacleError

__all__ = ["Reference", "WalkStopped", "homotopy_signature", "shortest_homotopic_path"]


class WalkStopped(RuntimeError):
    """The walk through the triangulation was stopped by its caller's limit."""


_CHECK_STEPS = 256  # triangles walked between limit checks


class Reference:
    """A triangulation of ``obstacles`` inside a box that holds ``extent_points``.

    Parameters
    ----------
    obstacles : array_like, shape (n, 2)
    extent_points : array_like, shape (m, 2)
        Every route later walked must lie inside the box built around these
        and the obstacles (a route's tightened path stays in the convex hull
        of the route and the obstacles, so the input route suffices).
    """

    def __init__(self, obstacles: ArrayLike, extent_points: ArrayLike) -> None:
        obs = as_points(obstacles, "obstacles")
        ext = as_points(extent_points, "route")
        self.obstacles = np.unique(obs, axis=0) if len(obs) else obs
        allp = np.vstack([self.obstacles, ext])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        span = float(np.max(hi - lo)) or 1.0
        pad = 4.0 * span
        box = np.array(
            [
                [lo[0] - pad, lo[1] - pad],
                [hi[0] + pad, lo[1] - pad],
                [hi[0] + pad, hi[1] + pad],
                [lo[0] - pad, hi[1] + pad],
            ]
        )
        self.n_obstacles = len(self.obstacles)
        self.vertices = np.vstack([self.obstacles, box])
        # Qhull works in absolute tolerances, so triangulate centred
        # coordinates; every predicate below still uses the exact originals.
        self._centre = (lo + hi) / 2.0
        tri = Delaunay(self.vertices - self._centre)
        # Qhull merges points that coincide at its precision (the two copies
        # of a shared wall's corner, say) and leaves them out of every
        # triangle.  Each lies within rounding of a vertex that stayed, so
        # the reference treats the pair as one obstacle; a path cannot pass
        # between two points that close.
        self.merged = len(tri.coplanar)
        simp = tri.simplices.copy()
        nbr = tri.neighbors.copy()
        # The walk needs counter-clockwise triangles; neighbours[i] is opposite vertex i.
        V = self.vertices[simp]
        cw = orient(V[:, 0], V[:, 1], V[:, 2]) < 0
        simp[cw, 1], simp[cw, 2] = tri.simplices[cw, 2], tri.simplices[cw, 1]
        nbr[cw, 1], nbr[cw, 2] = tri.neighbors[cw, 2], tri.neighbors[cw, 1]
        # Qhull's triangulated output may hold triangles that are flat in the
        # exact coordinates (a collinear run along a wall); flip them away.
        _flip_flat(self.vertices, simp, nbr)
        self.simplices = simp
        self.neighbors = nbr
        self._tri = tri

    # -- walking -----------------------------------------------------------
    def _locate(self, p: NDArray[np.float64]) -> int:
        t = int(self._tri.find_simplex(p - self._centre))
        if t >= 0 and self._contains(t, p):
            return t
        V = self.vertices[self.simplices]
        o0 = orient(V[:, 0], V[:, 1], p[None])
        o1 = orient(V[:, 1], V[:, 2], p[None])
        o2 = orient(V[:, 2], V[:, 0], p[None])
        hit = np.nonzero((o0 >= 0) & (o1 >= 0) & (o2 >= 0))[0]
        if len(hit) == 0:
            raise ReferenceFailure(f"point {p.tolist()} is outside the reference box")
        return int(hit[0])

    def _contains(self, t: int, p: NDArray[np.float64]) -> bool:
        u, v, w = self.vertices[self.simplices[t]]
        return orient1(u, v, p) >= 0 and orient1(v, w, p) >= 0 and orient1(w, u, p) >= 0

    def crossings(
        self, route: ArrayLike, expired: Callable[[], bool] | None = None
    ) -> tuple[int, list[tuple[int, int, int]]]:
        """The start triangle and the reduced crossing sequence of ``route``.

        Each crossing is ``(edge_u, edge_v, triangle_entered)`` with
        ``edge_u < edge_v`` vertex indices.  ``expired()`` is polled as the
        walk goes; when it is true the walk raises :class:`WalkStopped`.
        """
        r = as_points(route, "route", min_points=1)
        t0 = self._locate(r[0])
        t = t0
        stack: list[tuple[int, int, int]] = []
        V = self.vertices
        for s in range(len(r) - 1):
            p, q = r[s], r[s + 1]
            if p[0] == q[0] and p[1] == q[1]:
                continue
            steps = 0
            while not self._contains(t, q):
                steps += 1
                if expired is not None and steps % _CHECK_STEPS == 0 and expired():
                    raise WalkStopped("stopped by the caller's limit")
                if steps > 4 * len(self.simplices) + 16:
                    raise ReferenceFailure("walk did not terminate")
                tri = self.simplices[t]
                nxt = -1
                for e in range(3):
                    u, v = tri[(e + 1) % 3], tri[(e + 2) % 3]
                    if orient1(V[u], V[v], q) >= 0:
                        continue  # q is on this edge's inner side
                    su, sv = orient1(p, q, V[u]), orient1(p, q, V[v])
                    for vert, sg in ((u, su), (v, sv)):
                        if sg == 0 and _between(p, q, V[vert]) and vert < self.n_obstacles:
                            raise RouteTouchesObstacleError(
                                f"route segment {s} passes through obstacle {vert}", vert, s
                            )
                    if su * sv < 0:
                        nxt = e
                        break
                if nxt < 0:
                    raise ReferenceFailure(f"lost the route at segment {s}")
                u, v = tri[(nxt + 1) % 3], tri[(nxt + 2) % 3]
                t_new = int(self.neighbors[t][nxt])
                self._push(stack, (min(u, v), max(u, v), t_new))
                t = t_new
        # A route whose last point lies on a triangle edge stops in whichever
        # triangle the walk reached first; step into the canonical one so
        # routes with the same end point agree.
        t_end = self._locate(r[-1])
        if t != t_end:
            hit = np.nonzero(self.neighbors[t] == t_end)[0]
            if len(hit) == 0:
                raise ReferenceError_(f"end point {r[-1].tolist()} lies on an obstacle")
            e = int(hit[0])
            tri = self.simplices[t]
            u, v = tri[(e + 1) % 3], tri[(e + 2) % 3]
            self._push(stack, (min(u, v), max(u, v), t_end))
        return t0, stack

    @staticmethod
    def _push(stack: list[tuple[int, int, int]], key: tuple[int, int, int]) -> None:
        if stack and stack[-1][0] == key[0] and stack[-1][1] == key[1] and stack[-1][2] != key[2]:
            stack.pop()
        else:
            stack.append(key)

    def signature(
        self, route: ArrayLike, expired: Callable[[], bool] | None = None
    ) -> tuple[int, tuple[tuple[int, int], ...]]:
        """Hashable homotopy invariant of ``route`` (start triangle, reduced edges)."""
        t0, seq = self.crossings(route, expired)
        return t0, tuple((u, v) for u, v, _ in seq)

    # -- funnel ------------------------------------------------------------
    def shortest(
        self, route: ArrayLike, expired: Callable[[], bool] | None = None
    ) -> tuple[NDArray[np.float64], float]:
        """The shortest path homotopic to ``route`` and its length."""
        r = as_points(route, "route", min_points=2)
        start, end = r[0], r[-1]
        t0, seq = self.crossings(r, expired)
        V = self.vertices
        portals: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = [(start, start)]
        t = t0
        for u, v, t_new in seq:
            tri = list(self.simplices[t])
            w = next(x for x in tri if x != u and x != v)
            if orient1(V[u], V[v], V[w]) > 0:
                portals.append((V[v], V[u]))
            else:
                portals.append((V[u], V[v]))
            t = t_new
        portals.append((end, end))
        path = _funnel(portals)
        return path, polyline_length(path)


def _flip_flat(V: NDArray[np.float64], simp: NDArray[np.intp], nbr: NDArray[np.intp]) -> None:
    """Remove triangles whose three vertices are exactly collinear, in place.

    In a flat triangle one vertex ``p`` lies strictly between the other two,
    ``q`` and ``r``.  Flipping the edge ``qr`` with the triangle across it,
    ``(q, r, d)``, gives ``(p, q, d)`` and ``(p, r, d)``, both proper since
    ``d`` is off the line.  Every flip removes one flat triangle and makes
    none, unless the triangle across is flat too; that one waits for a later
    round, after its other neighbours have been flipped.
    """
    for _ in range(len(simp) + 1):
        o = orient(V[simp[:, 0]], V[simp[:, 1]], V[simp[:, 2]])
        flat = np.nonzero(o == 0)[0]
        if len(flat) == 0:
            return
        flipped = 0
        for t in flat:
            flipped += _flip_one(V, simp, nbr, int(t))
        if not flipped:
            break
    raise ReferenceFailure("the triangulation has a flat triangle in the original coordinates")


def _flip_one(V: NDArray[np.float64], simp: NDArray[np.intp], nbr: NDArray[np.intp], t: int) -> int:
    tri = simp[t]
    if orient1(V[tri[0]], V[tri[1]], V[tri[2]]) != 0:
        return 0  # already mended by an earlier flip this round
    # The middle vertex: the other two lie on opposite sides of it.
    i = next(
        k for k in range(3) if np.dot(V[tri[(k + 1) % 3]] - V[tri[k]], V[tri[(k + 2) % 3]] - V[tri[k]]) < 0
    )
    p, q, r = int(tri[i]), int(tri[(i + 1) % 3]), int(tri[(i + 2) % 3])
    u = int(nbr[t][i])
    if u < 0:
        return 0
    j = int(np.nonzero(nbr[u] == t)[0][0])
    d = int(simp[u][j])
    if orient1(V[q], V[r], V[d]) == 0:
        return 0  # the triangle across is flat too
    t_nbr = {int(v): int(n) for v, n in zip(simp[t], nbr[t], strict=True)}
    u_nbr = {int(v): int(n) for v, n in zip(simp[u], nbr[u], strict=True)}
    # (p, q, d) takes slot t and (p, r, d) slot u; each entry is (vertex,
    # neighbour across the edge opposite it).
    _set(V, simp, nbr, t, [(p, u_nbr[r]), (q, u), (d, t_nbr[r])])
    _set(V, simp, nbr, u, [(p, u_nbr[q]), (r, t), (d, t_nbr[q])])
    for x, old, new in ((u_nbr[r], u, t), (t_nbr[q], t, u)):
        if x >= 0:
            nbr[x][nbr[x] == old] = new
    return 1


def _set(
    V: NDArray[np.float64], simp: NDArray[np.intp], nbr: NDArray[np.intp], k: int, rows: list[tuple[int, int]]
) -> None:
    """Write triangle ``k`` counter-clockwise from (vertex, opposite neighbour) pairs."""
    if orient1(V[rows[0][0]], V[rows[1][0]], V[rows[2][0]]) < 0:
        rows = [rows[0], rows[2], rows[1]]
    simp[k] = [v for v, _ in rows]
    nbr[k] = [n for _, n in rows]


def _between(p: NDArray[np.float64], q: NDArray[np.float64], x: NDArray[np.float64]) -> bool:
    return bool(min(p[0], q[0]) <= x[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= x[1] <= max(p[1], q[1]))


def _same(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    return bool(a[0] == b[0] and a[1] == b[1])


def _side(apex: NDArray[np.float64], ray: NDArray[np.float64], p: NDArray[np.float64]) -> int:
    """Side of ``p`` from the ray apex->ray; a point straight behind the apex
    is on neither ray, so it counts as inside the funnel on either side."""
    o = orient1(apex, ray, p)
    if o != 0:
        return o
    if float(np.dot(ray - apex, p - apex)) < 0:
        return 2  # sentinel: passes both "< 0" and "> 0" tests below as inside
    return 0


def _inside(apex: NDArray[np.float64], ray: NDArray[np.float64], p: NDArray[np.float64], want: int) -> bool:
    s = _side(apex, ray, p)
    return s == want or s == 2


def _funnel(portals: list[tuple[NDArray[np.float64], NDArray[np.float64]]]) -> NDArray[np.float64]:
    """Funnel ("string pulling") over portals given as (left, right) pairs."""
    apex = portals[0][0]
    left = right = apex
    apex_i = left_i = right_i = 0
    path = [apex]
    i = 1
    n = len(portals)
    while i < n:
        L, R = portals[i]
        # Right boundary: tighten when R is inward of (left of or on) apex->right.
        if orient1(apex, right, R) >= 0:
            if _same(apex, right) or _inside(apex, left, R, -1):
                right, right_i = R, i
            else:
                path.append(left)
                apex, apex_i = left, left_i
                left = right = apex
                left_i = right_i = apex_i
                i = apex_i + 1
                continue
        if orient1(apex, left, L) <= 0:
            if _same(apex, left) or _inside(apex, right, L, 1):
                left, left_i = L, i
            else:
                path.append(right)
                apex, apex_i = right, right_i
                left = right = apex
                left_i = right_i = apex_i
                i = apex_i + 1
                continue
        i += 1
    end = portals[-1][0]
    out = [path[0]]
    for p in path[1:]:
        if not _same(p, out[-1]):
            out.append(p)
    if len(out) == 1 or not _same(out[-1], end):
        out.append(end)
    return np.array(out, dtype=float)


def shortest_homotopic_path(route: ArrayLike, obstacles: ArrayLike) -> tuple[NDArray[np.float64], float]:
    """Exact shortest path homotopic to ``route`` among point ``obstacles``."""
    return Reference(obstacles, route).shortest(route)


def homotopy_signature(
    route: ArrayLike, obstacles: ArrayLike, extent_points: ArrayLike | None = None
) -> tuple[int, tuple[tuple[int, int], ...]]:
    """Homotopy invariant of ``route``; compare only signatures from one ``extent_points``."""
    ext = route if extent_points is None else extent_points
    return Reference(obstacles, ext).signature(route)
