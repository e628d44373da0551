"""The convex hull by STON run as a closed elastic band (paper sec. 5, fig. 11)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._geometry import cull_interior, polyline_length
from ._index import ObstacleIndex
from ._predicates import orient
from ._results import HullResult, ProcessorCounts
from ._sweep import Params, SweepState, run, standoff_for
from ._types import Callback, Limit, Measure
from ._validate import as_points, extent_and_magnitude
from .errors import DegenerateInputError, StonError, TooFewPointsError

__all__ = ["hull"]


def hull(
    points: ArrayLike,
    *,
    max_sweeps: int = 1000,
    deadline: float | None = None,
    callback: Callback | None = None,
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
    # Points inside the polygon of the extreme ones are inside the hull of the
    # rest: the converged band is the same, it just never has to look at them.
    kept = cull_interior(pts)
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
    ext, mag = extent_and_magnitude(u)
    R = 2.0 * rad / math.cos(math.pi / band) + ext
    ang = np.arange(band) * (2 * math.pi / band)
    ring = centre + R * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    state = SweepState(points=ring, holds=np.full(band, -1, dtype=np.intp), closed=True)
    # Held processors only re-centre within their standoff once the band is taut.
    params = Params(
        schedule="fast",
        beta=0.01,
        T=5000.0,
        move_tol=1e-6 * ext,
        max_sweeps=int(max_sweeps),
        standoff=standoff_for(1e-10, ext, mag),
        min_k=3,
        deadline=deadline,
        stop=stop,
        snapshots=frozenset(int(s) for s in snapshots),
        callback=callback,
        measure=measure,
    )
    run(state, index, params)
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
