"""Public entry points: tighten, smooth and hull."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ._index import ObstacleIndex
from ._predicates import ERRBOUND, orient
from ._results import HullResult, ProcessorCounts, TightenResult
from ._sweep import Limit, Measure, SweepState, limit, polyline_length, run, string_length
from ._validate import as_points
from .errors import (
    ClearanceError,
    DegenerateInputError,
    RouteTouchesObstacleError,
    StonError,
    TooFewPointsError,
)

__all__ = ["hull", "smooth", "tighten"]

_SCHEDULES = ("fast", "paper")
_TRIANGULATE_S = 1.5e-5  # seconds per obstacle to build the exact reference, with room to spare
_ZERO = np.zeros(2)


def _index_of(obstacles: ArrayLike | ObstacleIndex) -> ObstacleIndex:
    return obstacles if isinstance(obstacles, ObstacleIndex) else ObstacleIndex(obstacles)


def _check_options(beta: float, T: float, epsilon: float, schedule: str, max_sweeps: int | None) -> None:
    if not (math.isfinite(beta) and 0.0 < beta <= 1.0):
        raise StonError(f"beta must be in (0, 1], got {beta}")
    if not (math.isfinite(T) and T > 0):
        raise StonError(f"T must be positive, got {T}")
    if not (math.isfinite(epsilon) and epsilon > 0):
        raise StonError(f"epsilon must be positive, got {epsilon}")
    if schedule not in _SCHEDULES:
        raise StonError(f"schedule must be one of {_SCHEDULES}, got {schedule!r}")
    if max_sweeps is not None and (int(max_sweeps) != max_sweeps or max_sweeps < 0):
        raise StonError(f"max_sweeps must be a non-negative integer, got {max_sweeps}")


def _check_route_clear(route: NDArray[np.float64], index: ObstacleIndex) -> None:
    """Raise if an obstacle lies exactly on the route (its homotopy class is undefined)."""
    a, b = route[:-1], route[1:]
    tri, obs = index.query_triangles(a, b, b)
    if len(tri):
        s, o = int(tri[0]), int(obs[0])
        orig = int(index.original_index[o])
        raise RouteTouchesObstacleError(
            f"obstacle {orig} {index.points[o].tolist()} lies on route segment {s}; "
            "a route through an obstacle has no homotopy class",
            orig,
            s,
        )


def _dedupe_consecutive(route: NDArray[np.float64]) -> NDArray[np.float64]:
    same = np.all(route[1:] == route[:-1], axis=1)
    keep = np.concatenate(([True], ~same))
    out = route[keep]
    if len(out) >= 2 and not np.array_equal(out[-1], route[-1]):
        out = np.vstack([out, route[-1:]])
    return out


def _scale(*arrays: NDArray[np.float64]) -> tuple[float, float]:
    pts = np.vstack([a for a in arrays if len(a)])
    ext = float(np.max(pts.max(axis=0) - pts.min(axis=0)))
    mag = float(np.max(np.abs(pts)))
    return ext, mag


def _standoff(rel: float, ext: float, mag: float) -> float:
    return max(rel * ext, 4.0 * math.ulp(max(mag, 1e-300)), 1e-300)


def _solve(
    route: NDArray[np.float64],
    index: ObstacleIndex,
    *,
    schedule: str,
    beta: float,
    T: float,
    epsilon: float,
    max_sweeps: int | None,
    deadline: float | None,
    callback: Callable[[int, float, NDArray[np.float64]], None] | None,
    snapshots: Iterable[int],
    verify: bool,
    standoff: float,
    input_route: NDArray[np.float64],
    measure: Measure | None,
    stop: Limit | None,
) -> TightenResult:
    snaps = frozenset(int(s) for s in snapshots)
    start, end = input_route[0].copy(), input_route[-1].copy()
    work = _dedupe_consecutive(route)
    ext, mag = _scale(work, index.points)
    D = index.extent if index.extent > 0 else ext
    move_tol = epsilon * (D if D > 0 else 1.0)
    if max_sweeps is None:
        max_sweeps = 10_000 if schedule == "fast" else int(10 * T)
    state = SweepState(points=work.copy(), holds=np.full(len(work), -1, dtype=np.intp), closed=False)
    if len(work) < 2:
        state.points = np.vstack([start, end])
        state.holds = np.full(2, -1, dtype=np.intp)
    run(
        state,
        index,
        schedule=schedule,
        beta=beta,
        T=T,
        move_tol=move_tol,
        max_sweeps=int(max_sweeps),
        deadline=deadline,
        callback=callback,
        snapshots=snaps,
        standoff=_standoff(standoff, ext, mag),
        min_k=2,
        origin=_ZERO,
        measure=measure,
        stop=stop,
    )
    path = state.points.copy()
    path[0], path[-1] = start, end
    length = string_length(path, False, measure)
    exact = gap = None
    verified = None
    expired = limit(deadline, stop)
    # The triangulation cannot be interrupted: start verify only when it
    # should fit before the deadline (about 11 us per obstacle, measured).
    fits = deadline is None or time.monotonic() + _TRIANGULATE_S * len(index.points) < deadline
    if verify and fits and (expired is None or not expired()):
        # Under the same limits as the solve: past them verify is left undone.
        from .reference import Reference, WalkStopped

        try:
            ref = Reference(index.points, input_route)
            exact_path, exact = ref.shortest(input_route, expired)
            if measure is not None:  # compare like with like: both paths by the caller's measure
                exact = string_length(exact_path, False, measure)
            verified = ref.signature(input_route, expired) == ref.signature(path, expired)
            gap = (length / exact - 1.0) if exact > 0 else (0.0 if length == 0 else math.inf)
        except WalkStopped:
            exact = gap = verified = None
    return TightenResult(
        path=path,
        length=length,
        input_length=string_length(input_route, False, measure),
        sweeps=state.sweeps,
        converged=state.stop_reason == "converged",
        stop_reason=state.stop_reason,
        processors=ProcessorCounts(len(route), len(path), state.inserted, state.deleted),
        length_history=np.asarray(state.length_history),
        created_history=np.asarray(state.created_history, dtype=np.intp),
        selected_history=np.asarray(state.selected_history, dtype=np.intp),
        snapshots=dict(state.snapshots),
        exact_length=exact,
        optimality_gap=gap,
        homotopy_verified=verified,
    )


def tighten(
    route: ArrayLike,
    obstacles: ArrayLike | ObstacleIndex,
    *,
    beta: float = 0.01,
    T: float = 5000,
    epsilon: float = 1e-5,
    max_sweeps: int | None = None,
    deadline: float | None = None,
    callback: Callable[[int, float, NDArray[np.float64]], None] | None = None,
    schedule: str = "fast",
    snapshots: Iterable[int] = (),
    verify: bool = False,
    standoff: float = 1e-10,
    measure: Measure | None = None,
    stop: Limit | None = None,
) -> TightenResult:
    """Shortest path homotopic to ``route`` among point ``obstacles``, by STON.

    The route is a string of processors; each sweep every interior processor
    looks at the triangle it forms with its neighbours.  Empty, it takes the
    neighbours' midpoint (``schedule="paper"``) or retires as useless
    (``"fast"``).  With one obstacle it is pulled toward it with
    ``alpha = beta (1 + t / T)`` (paper) or placed at it (fast).  With more,
    the extension of sec. 4 replaces it by processors at the vertices of the
    obstacles' hull on its side.  A processor never sits on an obstacle: it
    stops at a standoff of ``standoff`` times the data's extent, outside the
    obstacle, so an obstacle it holds always stays strictly inside its
    triangle and cannot slip away in floating point.

    Convergence (eq. 6) is read as: in one sweep the largest movement of the
    string is below ``epsilon * D``, counting a processor retired, or replaced
    by several, as moving the string by its distance from the string before.
    ``D`` is the largest extent of the obstacles along one axis (the route's
    extent when there are fewer than two obstacles).

    Parameters
    ----------
    route : array_like, shape (k, 2)
        The initial string, k >= 2.  It may cross itself, wind around
        obstacles, repeat vertices, or start where it ends.
    obstacles : array_like, shape (n, 2), or ObstacleIndex
        Point obstacles; pass an :class:`ObstacleIndex` to reuse one index.
    beta, T : float
        The paper's learning constant and expected sweep count (eq. 7).
    epsilon : float
        Relative convergence tolerance (see above).
    max_sweeps : int, optional
        Sweep limit (default 10 000 for ``"fast"``, ``10 T`` for ``"paper"``).
    deadline : float, optional
        A :func:`time.monotonic` instant.  STON is anytime: at the deadline
        the current string, valid and homotopic, is returned.
    callback : callable, optional
        Called as ``callback(sweep, length, string)`` after every sweep (the
        string is a copy of its vertices), for progress and live display; it
        must be quick.
    schedule : {"fast", "paper"}
    snapshots : iterable of int
        Sweeps whose string should be kept (0 is the input).
    verify : bool
        Also compute the exact reference length, the optimality gap and
        whether the homotopy class was kept.
    standoff : float
        Distance kept from held obstacles, relative to the data's extent.
    measure : callable, optional
        ``measure(points) -> float``, the length of a polyline given as an
        (m, 2) array.  It gives ``length``, ``input_length`` and
        ``length_history`` (Euclidean by default), so a caller working in a
        projected plane can report lengths on the ground.  It never steers
        the sweep.
    stop : callable, optional
        ``stop() -> bool``, polled with the deadline: when it turns true (the
        caller no longer wants the answer) the run ends with
        ``stop_reason == "cancelled"``.  ``verify`` runs under the deadline
        and ``stop`` too, and past them is left undone (its fields None).

    Returns
    -------
    TightenResult

    Raises
    ------
    StonError
        For non-finite values, wrong shapes, fewer than 2 route points, bad
        options, or an obstacle lying exactly on the route.

    Examples
    --------
    >>> from ston_core import tighten
    >>> r = tighten([[0, 0], [1, 2], [2, 0]], [[1, 0.5]], verify=True)
    >>> r.converged, r.homotopy_verified, abs(r.optimality_gap) < 1e-6
    (True, True, True)
    """
    r = as_points(route, "route", min_points=2)
    index = _index_of(obstacles)
    _check_options(beta, T, epsilon, schedule, max_sweeps)
    _check_route_clear(r, index)
    return _solve(
        r,
        index,
        schedule=schedule,
        beta=beta,
        T=T,
        epsilon=epsilon,
        max_sweeps=max_sweeps,
        deadline=deadline,
        callback=callback,
        snapshots=snapshots,
        verify=verify,
        standoff=standoff,
        input_route=r,
        measure=measure,
        stop=stop,
    )


def _disc_samples(clearance: float, tol: float = 1e-3) -> tuple[int, float]:
    """Samples per disc and their radius so the sample polygon contains the disc."""
    n = max(8, math.ceil(math.pi / math.acos(1.0 / (1.0 + tol))))
    return n, clearance / math.cos(math.pi / n)


def _densify(route: NDArray[np.float64], pieces: int) -> NDArray[np.float64]:
    seg = np.hypot(*np.diff(route, axis=0).T)
    total = float(seg.sum())
    if total == 0.0:
        return route
    step = total / max(pieces, 1)
    out = [route[:1]]
    for i, L in enumerate(seg):
        n = max(1, math.ceil(L / step))
        t = np.arange(1, n + 1)[:, None] / n
        chunk = route[i] + t * (route[i + 1] - route[i])
        chunk[-1] = route[i + 1]
        out.append(chunk)
    return np.vstack(out)


def smooth(
    route: ArrayLike,
    obstacles: ArrayLike | ObstacleIndex,
    *,
    epsilon: float = 1e-3,
    clearance: float = 0.0,
    processors: int = 100,
    beta: float = 0.01,
    T: float = 5000,
    max_sweeps: int | None = None,
    deadline: float | None = None,
    callback: Callable[[int, float, NDArray[np.float64]], None] | None = None,
    snapshots: Iterable[int] = (),
    verify: bool = False,
    standoff: float = 1e-10,
    measure: Measure | None = None,
    stop: Limit | None = None,
) -> TightenResult:
    """A smooth, shorter path homotopic to ``route`` (sec. 5, fig. 10).

    The route is resampled to about ``processors`` evenly spaced processors
    and run with the paper's dynamics, stopped at the coarser ``epsilon``: the
    midpoint updates spread the processors out and round the corners before
    the string is taut.

    ``clearance=r`` keeps the whole path at least ``r`` from every obstacle:
    each obstacle becomes a disc of radius ``r`` sampled as point obstacles on
    a circle just large enough that the sample polygon contains the disc.  The
    string never enters such a convex polygon (it can only cross between two
    samples by sweeping a triangle that holds one), so it never comes within
    ``r`` of the centre.

    Parameters
    ----------
    route, obstacles, beta, T, max_sweeps, deadline, snapshots, verify, standoff, measure, stop
        As in :func:`tighten`.  ``verify`` compares with the exact path among
        the sampled discs when ``clearance > 0``.
    epsilon : float
        Relative convergence tolerance; larger is smoother.
    clearance : float
        Minimum distance from the path to every obstacle.
    processors : int
        Approximate number of processors after resampling.

    Raises
    ------
    ClearanceError
        When the route itself comes within the clearance of an obstacle; the
        message and ``obstacle_index`` name it.
    StonError
        As in :func:`tighten`.

    Examples
    --------
    >>> from ston_core import smooth
    >>> s = smooth([[0, 0], [1, 2], [2, 0]], [[1, 0.5]], clearance=0.2)
    >>> bool(s.length < s.input_length)
    True
    """
    r = as_points(route, "route", min_points=2)
    _check_options(beta, T, epsilon, "paper", max_sweeps)
    if not (math.isfinite(clearance) and clearance >= 0):
        raise StonError(f"clearance must be a non-negative number, got {clearance}")
    if int(processors) != processors or processors < 1:
        raise StonError(f"processors must be a positive integer, got {processors}")
    if clearance > 0:
        centres = (
            obstacles.points if isinstance(obstacles, ObstacleIndex) else as_points(obstacles, "obstacles")
        )
        orig = obstacles.original_index if isinstance(obstacles, ObstacleIndex) else np.arange(len(centres))
        n_s, radius = _disc_samples(clearance)
        _check_clearance(r, centres, radius, clearance, orig)
        ang = np.arange(n_s) * (2 * math.pi / n_s)
        ring = np.stack([np.cos(ang), np.sin(ang)], axis=1) * radius
        index = ObstacleIndex((centres[:, None, :] + ring[None]).reshape(-1, 2))
    else:
        index = _index_of(obstacles)
    _check_route_clear(r, index)
    dense = _densify(_dedupe_consecutive(r), int(processors))
    return _solve(
        dense,
        index,
        schedule="paper",
        beta=beta,
        T=T,
        epsilon=epsilon,
        max_sweeps=max_sweeps,
        deadline=deadline,
        callback=callback,
        snapshots=snapshots,
        verify=verify,
        standoff=standoff,
        input_route=r,
        measure=measure,
        stop=stop,
    )


def _check_clearance(
    route: NDArray[np.float64],
    centres: NDArray[np.float64],
    radius: float,
    clearance: float,
    orig: NDArray[np.intp],
) -> None:
    if len(centres) == 0:
        return
    tree = cKDTree(centres)
    a, b = route[:-1], route[1:] if len(route) > 1 else route
    mid = 0.5 * (a + b)
    half = 0.5 * np.hypot(*(b - a).T)
    hits = tree.query_ball_point(mid, half + radius)
    for s, cand in enumerate(hits):
        if not cand:
            continue
        c = centres[cand]
        d = b[s] - a[s]
        dd = float(d @ d)
        t = np.clip(((c - a[s]) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(c))
        dist = np.hypot(*(a[s] + t[:, None] * d - c).T)
        bad = np.nonzero(dist < radius)[0]
        if len(bad):
            j = int(bad[np.argmin(dist[bad])])
            o = int(orig[cand[j]])
            raise ClearanceError(
                f"route segment {s} passes {dist[j]:.6g} from obstacle {o}, "
                f"inside the clearance {clearance:.6g}",
                o,
            )


def hull(
    points: ArrayLike,
    *,
    max_sweeps: int = 1000,
    deadline: float | None = None,
    callback: Callable[[int, float, NDArray[np.float64]], None] | None = None,
    snapshots: Iterable[int] = (),
    band: int = 8,
    measure: Measure | None = None,
    stop: Limit | None = None,
) -> HullResult:
    """Convex hull of ``points`` by STON run as a closed elastic band (fig. 11).

    The band starts as a regular polygon of ``band`` processors around all the
    points, with no fixed processors, and tightens until it is taut around
    them.  The hull vertices are the obstacles the converged band holds, with
    collinear ones dropped by exact orientation tests.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        At least 3 distinct, not all collinear.
    max_sweeps : int
    deadline : float, optional
        :func:`time.monotonic` instant.
    callback : callable, optional
        Called as ``callback(sweep, length, string)`` after every sweep (the
        string is a copy of its vertices), for progress and live display; it
        must be quick.
    snapshots : iterable of int
    band : int
        Processors in the initial band.
    measure : callable, optional
        As in :func:`tighten`, for ``length_history`` (the band's perimeter,
        measured over the band closed by repeating its first point).
    stop : callable, optional
        As in :func:`tighten`.

    Returns
    -------
    HullResult

    Raises
    ------
    TooFewPointsError
        Fewer than 3 distinct points.
    DegenerateInputError
        All points collinear.

    Examples
    --------
    >>> from ston_core import hull
    >>> hull([[0, 0], [2, 0], [1, 1], [2, 2], [0, 2]]).vertices.tolist()
    [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    """
    pts = as_points(points, "points")
    kept = _cull_interior(pts)
    index = ObstacleIndex(pts[kept])
    u = index.points
    if len(u) < 3:
        raise TooFewPointsError(f"need at least 3 distinct hull points, got {len(u)}")
    far = int(np.argmax(np.hypot(*(u - u[0]).T)))
    if not np.any(orient(u[0][None], u[far][None], u) != 0):
        raise DegenerateInputError("all hull points are collinear; the hull has no area")
    if int(band) != band or band < 3:
        raise StonError(f"band must be an integer >= 3, got {band}")
    centre = 0.5 * (u.min(axis=0) + u.max(axis=0))
    rad = float(np.max(np.hypot(*(u - centre).T)))
    ext, mag = _scale(u)
    R = 2.0 * rad / math.cos(math.pi / band) + ext
    ang = np.arange(band) * (2 * math.pi / band)
    ring = centre + R * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    state = SweepState(points=ring, holds=np.full(band, -1, dtype=np.intp), closed=True)
    snaps = frozenset(int(s) for s in snapshots)
    # Held processors only re-centre within their standoff once the band is taut.
    run(
        state,
        index,
        schedule="fast",
        beta=0.01,
        T=5000.0,
        move_tol=1e-6 * ext,
        max_sweeps=int(max_sweeps),
        deadline=deadline,
        callback=callback,
        snapshots=snaps,
        standoff=_standoff(1e-10, ext, mag),
        min_k=3,
        origin=_ZERO,
        measure=measure,
        stop=stop,
    )
    seq = _strictly_convex(u, state.holds)
    verts = u[seq]
    x, y = verts[:, 0], verts[:, 1]
    return HullResult(
        vertices=verts,
        indices=kept[index.original_index[seq]],
        area=float(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) if len(seq) >= 3 else 0.0,
        perimeter=polyline_length(verts, closed=True),
        sweeps=state.sweeps,
        converged=state.stop_reason == "converged",
        stop_reason=state.stop_reason,
        processors=ProcessorCounts(band, len(state.points), state.inserted, state.deleted),
        length_history=np.asarray(state.length_history),
        snapshots=dict(state.snapshots),
        band=state.points.copy(),
    )


def _cull_interior(pts: NDArray[np.float64]) -> NDArray[np.intp]:
    """Drop points strictly inside the polygon of the extreme points in eight
    directions (Akl and Toussaint).  They lie inside the hull of the rest, so
    the converged band is the same; the band just never has to look at them.
    With fewer than three distinct extreme points nothing is dropped, so the
    degenerate-input checks still see every point.  Returns the indices kept."""
    everything = np.arange(len(pts))
    if len(pts) < 64:
        return everything
    dirs = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]], dtype=float)
    ext = pts[np.argmax(pts @ dirs.T, axis=0)]
    keep = np.ones(len(ext), dtype=bool)
    keep[1:] = np.any(ext[1:] != ext[:-1], axis=1)
    poly = ext[keep]
    if len(poly) > 1 and np.array_equal(poly[0], poly[-1]):
        poly = poly[:-1]
    if len(poly) < 3:
        return everything
    # Only points certainly inside are dropped: the plain floating-point test
    # with Shewchuk's error bound decides; a point it cannot decide is kept,
    # which costs the band a look and never changes the hull.
    x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    inside = np.ones(len(pts), dtype=bool)
    left, right, det = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    for i in range(len(poly)):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % len(poly)]
        np.multiply(bx - ax, y - ay, out=left)
        np.multiply(by - ay, x - ax, out=right)
        np.subtract(left, right, out=det)
        np.abs(left, out=left)
        np.abs(right, out=right)
        left += right
        left *= ERRBOUND
        inside &= det > left
    return np.flatnonzero(~inside)


def _strictly_convex(pts: NDArray[np.float64], holds: NDArray[np.intp]) -> NDArray[np.intp]:
    """Indices of the held obstacles in band order, without repeats or non-convex turns, CCW."""
    ids = [int(h) for h in holds if h >= 0]
    seq: list[int] = []
    for h in ids:
        if not seq or seq[-1] != h:
            seq.append(h)
    while len(seq) > 1 and seq[0] == seq[-1]:
        seq.pop()
    changed = True
    while changed and len(seq) >= 3:
        changed = False
        P = pts[seq]
        o = orient(np.roll(P, 1, axis=0), P, np.roll(P, -1, axis=0))
        if np.any(o <= 0):
            keep = o > 0
            if not keep.any():
                break
            seq = [s for s, k in zip(seq, keep, strict=True) if k]
            changed = True
    # Start at the lowest-leftmost vertex, as scipy and shapely users expect.
    P = pts[seq]
    first = int(np.lexsort((P[:, 0], P[:, 1]))[0]) if len(P) else 0
    return np.roll(np.asarray(seq, dtype=np.intp), -first)
