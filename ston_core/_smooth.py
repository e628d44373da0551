"""smooth: the paper's dynamics stopped early, optionally kept a clearance from every obstacle (sec. 5, fig. 10)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ._index import ObstacleIndex
from ._results import TightenResult
from ._tighten import check_route_clear, dedupe_consecutive, index_of, path_params, solve_path
from ._types import Callback, Limit, Measure
from ._validate import as_points, check_options
from .errors import ClearanceError, StonError

__all__ = ["smooth"]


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
    callback: Callback | None = None,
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
    check_options(beta, T, epsilon, "paper", max_sweeps)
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
        owner = np.repeat(orig, n_s)
    else:
        index = index_of(obstacles)
        owner = None
    check_route_clear(r, index, owner)
    dense = _densify(dedupe_consecutive(r), int(processors))
    asked = (beta, T, epsilon, max_sweeps, standoff, deadline, stop, snapshots, callback, measure)
    params = path_params(dedupe_consecutive(dense), index, "paper", *asked)
    return solve_path(dense, index, params, verify=verify, input_route=r)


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
