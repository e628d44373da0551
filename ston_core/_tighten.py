"""The path entry point, tighten, and the run both path entry points share.

:func:`smooth` (in :mod:`._smooth`) starts from a resampled route among
clearance discs and ends here too."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._index import ObstacleIndex
from ._results import ProcessorCounts, TightenResult
from ._sweep import Params, SweepState, limit, run, standoff_for, string_length
from ._types import Callback, Limit, Measure, Schedule
from ._validate import as_points, check_options, extent_and_magnitude
from .errors import RouteTouchesObstacleError

__all__ = ["tighten", "tighten_many"]

_TRIANGULATE_S = 1.5e-5  # seconds per obstacle to build the exact reference, with room to spare


def index_of(obstacles: ArrayLike | ObstacleIndex) -> ObstacleIndex:
    return obstacles if isinstance(obstacles, ObstacleIndex) else ObstacleIndex(obstacles)


def check_route_clear(
    route: NDArray[np.float64],
    index: ObstacleIndex,
    owner: NDArray[np.intp] | None = None,
    name: str = "route",
) -> None:
    """Raise if an obstacle lies exactly on the route (its homotopy class is undefined).

    ``owner[i]`` is the caller's obstacle that the index's point ``i`` stands
    for (a sample of a clearance disc stands for the disc's centre); ``name``
    is what the message calls the route."""
    a, b = route[:-1], route[1:]
    tri, obs = index.query_triangles(a, b, b)
    if len(tri):
        s, o = int(tri[0]), int(obs[0])
        orig = int(index.original_index[o])
        what = f"obstacle {orig} {index.points[o].tolist()}"
        if owner is not None:
            orig = int(owner[orig])
            what = f"the clearance disc of obstacle {orig}, at {index.points[o].tolist()},"
        raise RouteTouchesObstacleError(
            f"{what} lies on {name} segment {s}; a route through an obstacle has no homotopy class",
            orig,
            s,
        )


def dedupe_consecutive(route: NDArray[np.float64]) -> NDArray[np.float64]:
    same = np.all(route[1:] == route[:-1], axis=1)
    keep = np.concatenate(([True], ~same))
    out = route[keep]
    if len(out) >= 2 and not np.array_equal(out[-1], route[-1]):
        out = np.vstack([out, route[-1:]])
    return out


def first_string(
    route: NDArray[np.float64], start: NDArray[np.float64], end: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The string a route's sweeps start from: the route less its repeated points, and never
    fewer than its two ends (a route that stays at one point is that point twice)."""
    work = dedupe_consecutive(route)
    return work if len(work) >= 2 else np.vstack([start, end])


def path_params(
    route: NDArray[np.float64],
    index: ObstacleIndex,
    schedule: Schedule,
    beta: float,
    T: float,
    epsilon: float,
    max_sweeps: int | None,
    standoff: float,
    deadline: float | None,
    stop: Limit | None,
    snapshots: Iterable[int],
    callback: Callback | None,
    measure: Measure | None,
    /,
) -> Params:
    """The run's parameters, its tolerances scaled to the data (see :func:`tighten`).

    Positional, in the order of :func:`tighten`'s options, which both path
    entry points pass on unchanged."""
    ext, mag = extent_and_magnitude(route, index.points)
    D = index.extent if index.extent > 0 else ext
    if max_sweeps is None:
        max_sweeps = 10_000 if schedule == "fast" else int(10 * T)
    return Params(
        schedule=schedule,
        beta=beta,
        T=T,
        move_tol=epsilon * (D if D > 0 else 1.0),
        max_sweeps=int(max_sweeps),
        standoff=standoff_for(standoff, ext, mag),
        min_k=2,
        deadline=deadline,
        stop=stop,
        snapshots=frozenset(int(s) for s in snapshots),
        callback=callback,
        measure=measure,
    )


def solve_path(
    route: NDArray[np.float64],
    index: ObstacleIndex,
    params: Params,
    *,
    verify: bool,
    input_route: NDArray[np.float64],
) -> TightenResult:
    measure = params.measure
    start, end = input_route[0].copy(), input_route[-1].copy()
    work = first_string(route, start, end)
    state = SweepState(points=work.copy(), holds=np.full(len(work), -1, dtype=np.intp), closed=False)
    run(state, index, params)
    path = state.points.copy()
    path[0], path[-1] = start, end
    length = string_length(path, False, measure)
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
        **(_verified(index, input_route, path, length, params) if verify else {}),
    )


def _verified(
    index: ObstacleIndex,
    input_route: NDArray[np.float64],
    path: NDArray[np.float64],
    length: float,
    params: Params,
) -> dict[str, Any]:
    """The exact reference's length, the gap to it and whether the homotopy class was kept, as
    :class:`TightenResult`'s fields; empty past the run's limits (they are then None)."""
    deadline, stop, measure = params.deadline, params.stop, params.measure
    expired = limit(deadline, stop)
    # The triangulation cannot be interrupted: start verify only when it
    # should fit before the deadline (about 11 us per obstacle, measured).
    fits = deadline is None or time.monotonic() + _TRIANGULATE_S * len(index.points) < deadline
    if not fits or (expired is not None and expired()):
        return {}
    # Under the same limits as the solve: past them verify is left undone.
    from .reference import Reference, WalkStopped

    try:
        ref = Reference(index.points, input_route)
        exact_path, exact = ref.shortest(input_route, expired)
        if measure is not None:  # compare like with like: both paths by the caller's measure
            exact = string_length(exact_path, False, measure)
        verified = ref.signature(input_route, expired) == ref.signature(path, expired)
    except WalkStopped:
        return {}
    gap = (length / exact - 1.0) if exact > 0 else (0.0 if length == 0 else math.inf)
    return {"exact_length": exact, "optimality_gap": gap, "homotopy_verified": verified}


def tighten(
    route: ArrayLike,
    obstacles: ArrayLike | ObstacleIndex,
    *,
    beta: float = 0.01,
    T: float = 5000,
    epsilon: float = 1e-5,
    max_sweeps: int | None = None,
    deadline: float | None = None,
    callback: Callback | None = None,
    schedule: Schedule = "fast",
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
    index = index_of(obstacles)
    check_options(beta, T, epsilon, schedule, max_sweeps)
    check_route_clear(r, index)
    asked = (beta, T, epsilon, max_sweeps, standoff, deadline, stop, snapshots, callback, measure)
    params = path_params(dedupe_consecutive(r), index, schedule, *asked)
    return solve_path(r, index, params, verify=verify, input_route=r)


def tighten_many(
    routes: Sequence[ArrayLike],
    obstacles: ArrayLike | ObstacleIndex,
    *,
    beta: float = 0.01,
    T: float = 5000,
    epsilon: float = 1e-5,
    max_sweeps: int | None = None,
    deadline: float | None = None,
    schedule: Schedule = "fast",
    snapshots: Iterable[int] = (),
    verify: bool = False,
    standoff: float = 1e-10,
    measure: Measure | None = None,
    stop: Limit | None = None,
) -> list[TightenResult]:
    """Shortest paths homotopic to each of ``routes`` among the same point ``obstacles``, by STON,
    the routes swept together.

    Each route is tightened as :func:`tighten` tightens it, and the moves are
    the same: the routes are laid end to end as one string whose ends, and
    every route's ends, never move, so no processor's triangle reaches into
    another route.  Each pass updates non-adjacent processors of every route
    at once, so a sweep costs about what one route's does: for a few routes
    of a few dozen processors (a planner's alternatives) the per-pass cost,
    not the processors, is most of the time.

    The run stops when every route has converged, or at a limit, so every
    result has the run's ``sweeps`` and ``stop_reason``.  The tolerances are
    scaled to the data as :func:`tighten` scales them, over all the routes
    and the obstacles.

    Parameters
    ----------
    routes : sequence of array_like, each shape (k, 2)
        The initial strings, each k >= 2.
    obstacles, beta, T, epsilon, max_sweeps, deadline, schedule, snapshots, verify, standoff, measure, stop
        As in :func:`tighten`; ``verify`` compares each route's path with its own exact reference.

    Returns
    -------
    list of TightenResult
        One per route, in their order.

    Raises
    ------
    StonError
        As :func:`tighten`; a message names the route (``routes[2]``).

    Examples
    --------
    >>> from ston_core import tighten_many
    >>> over, under = tighten_many([[[0, 0], [1, 2], [2, 0]], [[0, 0], [1, -2], [2, 0]]], [[1, 0.5]])
    >>> len(over.path), round(over.length, 6), under.path.tolist()
    (3, 2.236068, [[0.0, 0.0], [2.0, 0.0]])
    """
    rs = [as_points(r, f"routes[{i}]", min_points=2) for i, r in enumerate(routes)]
    if not rs:
        return []
    index = index_of(obstacles)
    check_options(beta, T, epsilon, schedule, max_sweeps)
    tails, heads = np.vstack([r[:-1] for r in rs]), np.vstack([r[1:] for r in rs])
    if len(index.query_triangles(tails, heads, heads)[0]):  # every route's segments at once
        for i, r in enumerate(rs):  # the first one that touches, named
            check_route_clear(r, index, name=f"routes[{i}]")
    asked = (beta, T, epsilon, max_sweeps, standoff, deadline, stop, snapshots, None, measure)
    if len(rs) == 1:  # one string: tighten's own run, with nothing to tell apart
        params = path_params(dedupe_consecutive(rs[0]), index, schedule, *asked)
        return [solve_path(rs[0], index, params, verify=verify, input_route=rs[0])]
    work = [first_string(r, r[0], r[-1]) for r in rs]
    params = path_params(np.vstack(work), index, schedule, *asked)
    n = len(work)
    parts = np.repeat(np.arange(n), [len(w) for w in work])
    state = SweepState(
        points=np.vstack(work),
        holds=np.full(len(parts), -1, dtype=np.intp),
        closed=False,
        parts=parts,
        part_changes=np.zeros((n, 2), dtype=np.intp),
    )
    run(state, index, params)
    assert state.parts is not None and state.part_changes is not None
    lengths = np.array(state.part_lengths)
    counts = np.array(state.part_counts, dtype=np.intp).reshape(-1, n, 2)
    out = []
    for i, r in enumerate(rs):
        path = state.points[state.parts == i].copy()
        path[0], path[-1] = r[0], r[-1]  # bit for bit (dedupe takes -0.0 for 0.0)
        length = float(lengths[-1, i])  # the ends never moved: the last sweep's
        inserted, deleted = (int(v) for v in state.part_changes[i])
        out.append(
            TightenResult(
                path=path,
                length=length,
                input_length=string_length(r, False, measure),
                sweeps=state.sweeps,
                converged=state.stop_reason == "converged",
                stop_reason=state.stop_reason,
                processors=ProcessorCounts(len(r), len(path), inserted, deleted),  # as tighten counts
                length_history=lengths[:, i],
                created_history=counts[:, i, 0],
                selected_history=counts[:, i, 1],
                snapshots={s: pts[state.part_snapshots[s] == i] for s, pts in state.snapshots.items()},
                **(_verified(index, r, path, length, params) if verify else {}),
            )
        )
    return out
