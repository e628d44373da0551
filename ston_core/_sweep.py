"""The sweep loop of STON, vectorised in passes of non-adjacent processors.

Processors that share no segment can move at once (their neighbours stay
fixed while they do), so a sweep updates every other processor, then the
rest: the paper's sequential (Gauss-Seidel) sweep reordered, with the same
per-move guarantees.  Each move keeps its own triangle's obstacles on the
same side (Theorem 1) and does not lengthen its two segments (Theorem 2).

What each move of processor b, between a and c, sweeps, all decided with
the exact predicates of :mod:`._predicates` on the floats themselves:

- a retirement (fast schedule) replaces a-b-c by a-c, and is made only when
  the closed triangle (a, b, c) holds no obstacle;
- a midpoint move (paper schedule, empty triangle) puts b at the midpoint of
  a-c, nudged toward b until it lies in the closed triangle, so the new
  string stays in it;
- a replacement (:func:`._moves.replace`) puts new processors in the closed
  triangle, each strictly inside the wedge of its hull vertex of {a, c} and
  the obstacles in the triangle, so the new string misses that hull except
  at a and c;
- a pull (:func:`._moves.pull`) moves b to a point of the closed triangle
  that keeps its one obstacle strictly on the far side of the new string.

So every new segment lies in the closed triangle (a, b, c) and meets the
hull of {a, c} and the triangle's obstacles only at a and c.  A caller whose
obstacles are the vertices of polygons relies on exactly this: see the
service's ``obstacles`` module for why such a string never enters a polygon.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import _batch, _moves
from ._geometry import polyline_length
from ._index import ObstacleIndex
from ._predicates import in_closed_triangle
from ._types import CHECK_EVERY, Callback, Limit, Measure, Schedule, StopReason


@dataclass
class SweepState:
    """Mutable state of one run, turned into a result by the public API."""

    points: NDArray[np.float64]
    holds: NDArray[np.intp]
    closed: bool
    sweeps: int = 0
    inserted: int = 0
    deleted: int = 0
    stop_reason: StopReason = "max_sweeps"
    length_history: list[float] = field(default_factory=list)
    created_history: list[int] = field(default_factory=list)
    selected_history: list[int] = field(default_factory=list)
    snapshots: dict[int, NDArray[np.float64]] = field(default_factory=dict)


@dataclass(frozen=True)
class Params:
    """How one run sweeps and when it stops.

    ``move_tol`` is eq. 6's tolerance in the plane's units, ``standoff`` the
    distance a processor keeps from an obstacle it holds, ``min_k`` the
    fewest processors the string keeps (2 for a path, 3 for a band).
    ``measure`` gives the lengths recorded, ``callback(sweep, length,
    string)`` follows the run; neither steers it.
    """

    schedule: Schedule
    beta: float
    T: float
    move_tol: float
    max_sweeps: int
    standoff: float
    min_k: int
    deadline: float | None = None
    stop: Limit | None = None
    snapshots: frozenset[int] = frozenset()
    callback: Callback | None = None
    measure: Measure | None = None


def standoff_for(rel: float, extent: float, magnitude: float) -> float:
    """The standoff ``rel`` times the data's extent, and never below a few ulps of its largest coordinate."""
    return max(rel * extent, 4.0 * math.ulp(max(magnitude, 1e-300)), 1e-300)


def string_length(points: NDArray[np.float64], closed: bool, measure: Measure | None) -> float:
    """Length of the string: Euclidean, or by ``measure`` of the polyline (closed bands repeat their start)."""
    if measure is None:
        return polyline_length(points, closed)
    return float(measure(np.vstack([points, points[:1]]) if closed and len(points) else points))


def _pick(todo: NDArray[np.bool_], closed: bool) -> NDArray[np.intp]:
    """Pairwise non-adjacent processors among those still ``todo`` this sweep.

    Within each run of consecutive waiting processors every other one is
    taken, so a pass updates at least half of those waiting and a sweep
    needs at most about log2(k) passes (two in the usual case).
    """
    u = np.nonzero(todo)[0]
    if len(u) == 0:
        return u
    pos = np.arange(len(u))
    run_start = np.concatenate(([True], np.diff(u) != 1))
    first = np.maximum.accumulate(np.where(run_start, pos, 0))
    sel = u[(pos - first) % 2 == 0]
    k = len(todo)
    if closed and len(sel) > 1 and sel[0] == 0 and sel[-1] == k - 1:
        sel = sel[:-1]  # the band wraps: the last and the first are neighbours
    return sel


class Pass(NamedTuple):
    """What one pass over non-adjacent processors did."""

    moved: float  # the largest move (or at least the caller's ``enough``)
    created: int  # processors that saw an empty triangle
    selected: int  # processors that saw obstacles and moved
    inserted: int
    deleted: int
    counts: NDArray[np.intp] | None  # per old processor, how many it became; None when none changed
    cut: bool  # the limit struck before every processor of the pass was looked at


_BATCH = 16  # from this many processors seeing obstacles, moving them at once beats a loop
_BATCH_PAIRS = 128  # or from this many (processor, obstacle) pairs, when the vectorised culls pay


def limit(deadline: float | None, stop: Limit | None) -> Limit | None:
    """One check for a :func:`time.monotonic` deadline and a caller's ``stop()``."""
    if deadline is None and stop is None:
        return None

    def expired() -> bool:
        return (deadline is not None and time.monotonic() >= deadline) or (stop is not None and stop())

    return expired


def _why(stop: Limit | None) -> StopReason:
    return "cancelled" if stop is not None and stop() else "deadline"


CHURN_SWEEPS = 3
_STEADY = 1e-12  # relative length change of a sweep that moved nothing


def _to_segment(
    p: NDArray[np.float64], a: NDArray[np.float64], c: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance from each point p to its segment a-c."""
    ac = c - a
    den = np.einsum("ij,ij->i", ac, ac)
    t = np.clip(np.einsum("ij,ij->i", p - a, ac) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * ac).T)


def _displacement(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], q: NDArray[np.float64]
) -> float:
    """How far replacing b by the chain q moved the string a-b-c: the larger of
    the farthest new point from the old string and of b from the new one."""
    old_a, old_c = np.array([a, b]), np.array([b, c])
    far_new = np.minimum(
        _to_segment(q, np.repeat(old_a[:1], len(q), 0), np.repeat(old_a[1:], len(q), 0)),
        _to_segment(q, np.repeat(old_c[:1], len(q), 0), np.repeat(old_c[1:], len(q), 0)),
    )
    chain = np.vstack([a, q, c])
    far_b = _to_segment(np.repeat(b[None], len(chain) - 1, 0), chain[:-1], chain[1:]).min()
    return float(max(far_new.max(), far_b))


def _into_triangle(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], m: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Each ``m`` moved toward its ``b`` by as few ulps as it takes to lie in the
    closed triangle ``(a, b, c)``, and which of them got there."""
    out = m.copy()
    inside = in_closed_triangle(a, b, c, m)
    t = 2.0**-52
    for _ in range(_NUDGES):
        if inside.all():
            break
        i = np.nonzero(~inside)[0]
        out[i] = m[i] + t * (b[i] - m[i])
        inside[i] = in_closed_triangle(a[i], b[i], c[i], out[i])
        t *= 4.0
    return out, inside


_NUDGES = 16  # up to 2**-22 of the way to b: far beyond any rounding of a midpoint


def _half_sweep(
    state: SweepState,
    cand: NDArray[np.intp],
    index: ObstacleIndex,
    *,
    fast: bool,
    alpha: float,
    standoff: float,
    min_k: int,
    expired: Limit | None = None,
    enough: float = math.inf,
) -> Pass:
    """Update processors ``cand``.

    ``expired`` is polled every few processors of the per-processor loop;
    when it says so the pass stops there, applying the moves made so far
    (each is valid on its own, as the processors are non-adjacent).  Once
    the pass has moved the string by ``enough``, the displacement of a
    replacement by several processors (the costly one to measure) is not
    measured: ``Pass.moved`` is then at least ``enough``, not the largest move.
    """
    P, H = state.points, state.holds
    k = len(P)
    prev = (cand - 1) % k
    nxt = (cand + 1) % k
    a, b, c = P[prev], P[cand], P[nxt]
    tri, obs = index.query_triangles(a, b, c)
    counts = np.bincount(tri, minlength=len(cand))
    starts = np.concatenate(([0], np.cumsum(counts)))
    empty = counts == 0
    keep_count = np.ones(k, dtype=np.intp)
    new_P = P.copy()
    new_H = H.copy()
    moved = 0.0
    deletions = 0
    if fast:
        # An empty triangle may be swept away: the processor is useless and
        # retires (its neighbours' segment replaces it).  A band keeps min_k.
        dele = cand[empty]
        room = max(0, k - min_k)
        if len(dele) > room:
            dele_now, rest = dele[:room], dele[room:]
        else:
            dele_now, rest = dele, dele[:0]
        keep_count[dele_now] = 0
        deletions = len(dele_now)
        if deletions:
            # A retirement moves the string from b to the base a-c.
            d = np.searchsorted(cand, dele_now)
            moved = float(np.max(_to_segment(b[d], a[d], c[d])))
        mid_idx = rest
    else:
        mid_idx = cand[empty]
    if len(mid_idx):
        pos = np.searchsorted(cand, mid_idx)
        # The rounded midpoint can land a few ulps across the base a-c.  It is
        # nudged toward b until the exact test puts it in the closed triangle,
        # so the new string a-m-c lies in (a, b, c), whose emptiness is what
        # was checked; a processor whose midpoint never gets there waits.
        mids, inside = _into_triangle(a[pos], b[pos], c[pos], 0.5 * (a[pos] + c[pos]))
        pos, mid_idx, mids = pos[inside], mid_idx[inside], mids[inside]
    if len(mid_idx):
        moved = max(moved, float(np.max(np.hypot(*(mids - b[pos]).T))))
        new_P[mid_idx] = mids
        new_H[mid_idx] = -1
    inserts: dict[int, _moves.Move] = {}
    pts = index.points

    def count(A: NDArray[np.float64], B: NDArray[np.float64], C: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.bincount(index.query_triangles(A, B, C)[0], minlength=len(A))

    selected = 0
    rows = np.nonzero(~empty)[0]
    settled: dict[int, _moves.Move | None] = {}
    if fast and (len(rows) >= _BATCH or len(obs) >= _BATCH_PAIRS):
        # Settle what can be settled for all at once; the rest go through the
        # loop below, one processor at a time.
        done = _batch.settle(a, b, c, rows, counts, obs, pts[obs], standoff, count, expired)
        if len(done.rows):
            moved = max(moved, float(np.max(np.hypot(*(done.points - b[done.rows]).T))))
            new_P[cand[done.rows]] = done.points
            new_H[cand[done.rows]] = done.holds
            selected += len(done.rows)
        settled, rows = done.moves, done.left
    cut = False
    for n_done, j in enumerate(rows.tolist()):
        if j in settled:
            mv = settled[j]
        else:
            if expired is not None and n_done % CHECK_EVERY == CHECK_EVERY - 1 and expired():
                cut = True
                break
            ids = obs[starts[j] : starts[j + 1]]
            S = pts[ids]
            if not fast and len(ids) == 1:
                mv = _moves.pull(a[j], b[j], c[j], S[0], int(ids[0]), alpha, standoff)
            else:
                mv = _moves.replace(a[j], b[j], c[j], S, ids, standoff, count, expired)
        m = int(cand[j])
        if mv is None:
            continue
        selected += 1
        new_pts, new_holds = mv
        if len(new_pts) == 1:
            moved = max(moved, math.dist(new_pts[0], b[j]))
            new_P[m] = new_pts[0]
            new_H[m] = new_holds[0]
        else:
            inserts[m] = mv
            keep_count[m] = len(new_pts)
            if moved < enough:  # past it the exact size of this move changes nothing
                moved = max(moved, _displacement(a[j], b[j], c[j], new_pts))
    created = int(np.count_nonzero(empty))
    inserted = sum(len(v[0]) - 1 for v in inserts.values())
    if deletions or inserts:
        total = int(keep_count.sum())
        offs = np.cumsum(keep_count) - keep_count
        out_P = np.empty((total, 2))
        out_H = np.empty(total, dtype=np.intp)
        single = keep_count == 1
        out_P[offs[single]] = new_P[single]
        out_H[offs[single]] = new_H[single]
        for m, (q, hq) in inserts.items():
            o = offs[m]
            out_P[o : o + len(q)] = q
            out_H[o : o + len(q)] = hq
        state.points, state.holds = out_P, out_H
        return Pass(moved, created, selected, inserted, deletions, keep_count, cut)
    state.points, state.holds = new_P, new_H
    return Pass(moved, created, selected, inserted, deletions, None, cut)


def run(state: SweepState, index: ObstacleIndex, params: Params) -> SweepState:
    """Sweep until the largest move is below ``params.move_tol`` or a limit is hit.

    The deadline, and ``stop()`` (the caller no longer wants the answer),
    are checked before every pass and every few processors within one;
    ``stop`` ends the run with ``stop_reason == "cancelled"``."""
    schedule, beta, T, move_tol = params.schedule, params.beta, params.T, params.move_tol
    max_sweeps, snapshots, callback, measure = (
        params.max_sweeps,
        params.snapshots,
        params.callback,
        params.measure,
    )
    standoff, min_k, stop = params.standoff, params.min_k, params.stop
    fast = schedule == "fast"
    expired = limit(params.deadline, stop)
    state.length_history.append(string_length(state.points, state.closed, measure))
    if 0 in snapshots:
        state.snapshots[0] = state.points.copy()
    churn = 0  # sweeps running of steady churn
    while state.sweeps < max_sweeps:
        if expired is not None and expired():
            state.stop_reason = _why(stop)
            return state
        t = state.sweeps
        alpha = min(1.0, beta * (1.0 + t / T))
        moved = 0.0
        created = selected = 0
        # Every processor is updated once a sweep, in passes of non-adjacent
        # ones.  Processors created by a replacement count as updated; the
        # others keep their place in the queue however the indices shift, so
        # churn at one end never starves the rest of the string.
        k = len(state.points)
        todo = np.ones(k, dtype=bool)
        if not state.closed:
            todo[[0, -1]] = False
        elif k < 3:
            todo[:] = False
        passes = 0
        cut_short = False
        changed = False
        while todo.any():
            if expired is not None and passes and expired():
                cut_short = True
                break
            cand = _pick(todo, state.closed)
            mv, cr, se, ins, de, counts, cut = _half_sweep(
                state,
                cand,
                index,
                fast=fast,
                alpha=alpha,
                standoff=standoff,
                min_k=min_k,
                expired=expired,
                # Once this sweep moved the string by the tolerance, how much
                # more it moved it cannot change eq. 6's verdict.
                enough=move_tol if moved < move_tol else 0.0,
            )
            cut_short |= cut
            passes += 1
            todo[cand] = False
            if counts is not None:
                todo = np.repeat(todo, counts)
            if state.closed and len(state.points) < 3:
                todo[:] = False
            moved = max(moved, mv)
            created += cr
            selected += se
            state.inserted += ins
            state.deleted += de
            changed |= bool(ins or de)
            if cut:
                break
        state.sweeps += 1
        state.length_history.append(string_length(state.points, state.closed, measure))
        if callback is not None:
            callback(state.sweeps, state.length_history[-1], state.points.copy())
        state.created_history.append(created)
        state.selected_history.append(selected)
        if state.sweeps in snapshots:
            state.snapshots[state.sweeps] = state.points.copy()
        if cut_short:
            # Processors not reached this sweep did not move because they were
            # never looked at; a partial sweep says nothing about eq. 6.
            state.stop_reason = _why(stop)
            return state
        # Eq. 6: no processor inserted or retired, and the largest movement
        # below the tolerance.  Churn that moves nothing (a processor retired
        # and put back at collinear corners sweep after sweep, each moving the
        # string by less than the tolerance) with the length steady for
        # CHURN_SWEEPS sweeps running is converged too; otherwise it would run
        # to the deadline.
        length = state.length_history[-1]
        steady = abs(state.length_history[-2] - length) <= _STEADY * max(length, 1e-300)
        churn = churn + 1 if moved < move_tol and changed and steady else 0
        if moved < move_tol and (not changed or churn >= CHURN_SWEEPS):
            state.stop_reason = "converged"
            return state
    state.stop_reason = "max_sweeps"
    return state
