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
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import _moves, _vectorised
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
    # Several open strings swept as one (:func:`ston_core.tighten_many`): each processor's string;
    # per string its insertions and retirements; per sweep (0 the start) each string's length;
    # per sweep, each string's processors that saw an empty triangle and that moved for
    # obstacles.  The strings' ends are never moved, so no processor's neighbour is another's.
    parts: NDArray[np.intp] | None = None
    part_changes: NDArray[np.intp] | None = None
    part_lengths: list[NDArray[np.float64]] = field(default_factory=list)
    part_counts: list[NDArray[np.intp]] = field(default_factory=list)
    part_snapshots: dict[int, NDArray[np.intp]] = field(default_factory=dict)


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


def _each_length(state: SweepState, measure: Measure | None) -> NDArray[np.float64]:
    """Each string's length, of a run of several (``state.parts``)."""
    assert state.parts is not None
    cuts = np.flatnonzero(np.diff(state.parts)) + 1
    return np.array([string_length(p, False, measure) for p in np.split(state.points, cuts)])


def _length(state: SweepState, measure: Measure | None) -> float:
    """The string's length; of several, the sum of theirs (the ends that join them are no segment)."""
    if state.parts is None:
        return string_length(state.points, state.closed, measure)
    each = _each_length(state, measure)
    state.part_lengths.append(each)
    return float(each.sum())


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
    empty: NDArray[np.bool_]  # per candidate, whether it saw an empty triangle
    seen: NDArray[np.bool_]  # per candidate, whether it moved for obstacles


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


# Each processor's triangle: its previous neighbours, itself and its next neighbours, row by row.
Triangles = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


@dataclass
class _Edit:
    """A pass's changes to the string, made on copies: each processor's new place and
    hold, how many processors it becomes (0 retired, 1 kept, more replaced by a
    chain), the chains, and the largest move so far."""

    points: NDArray[np.float64]
    holds: NDArray[np.intp]
    keep: NDArray[np.intp]
    chains: dict[int, _moves.Move] = field(default_factory=dict)
    moved: float = 0.0

    def move(
        self, at: NDArray[np.intp], to: NDArray[np.float64], holds: Any, frm: NDArray[np.float64]
    ) -> None:
        self.moved = max(self.moved, float(np.max(np.hypot(*(to - frm).T))))
        self.points[at] = to
        self.holds[at] = holds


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
    """Update processors ``cand``: those whose triangle is empty first, then those that see obstacles.

    ``expired`` is polled every few processors of the per-processor loop;
    when it says so the pass stops there, applying the moves made so far
    (each is valid on its own, as the processors are non-adjacent).  Once
    the pass has moved the string by ``enough``, the displacement of a
    replacement by several processors (the costly one to measure) is not
    measured: ``Pass.moved`` is then at least ``enough``, not the largest move.
    """
    P = state.points
    k = len(P)
    a, b, c = P[(cand - 1) % k], P[cand], P[(cand + 1) % k]
    tri, obs = index.query_triangles(a, b, c)
    counts = np.bincount(tri, minlength=len(cand))
    empty = counts == 0
    edit = _Edit(P.copy(), state.holds.copy(), np.ones(k, dtype=np.intp))
    abc = (a, b, c)
    deletions = _empty_triangles(edit, cand, empty, abc, fast, max(0, k - min_k))
    seen, cut = _seeing_obstacles(
        edit, cand, ~empty, counts, obs, abc, index, fast, alpha, standoff, expired, enough
    )
    inserted = sum(len(v[0]) - 1 for v in edit.chains.values())
    changed = bool(deletions or edit.chains)
    state.points, state.holds = _splice(edit) if changed else (edit.points, edit.holds)
    created, selected = int(np.count_nonzero(empty)), int(np.count_nonzero(seen))
    keep = edit.keep if changed else None
    return Pass(edit.moved, created, selected, inserted, deletions, keep, cut, empty, seen)


def _empty_triangles(
    edit: _Edit,
    cand: NDArray[np.intp],
    empty: NDArray[np.bool_],
    abc: Triangles,
    fast: bool,
    room: int,
) -> int:
    """The processors whose triangle holds no obstacle: retired (fast, while the string
    keeps ``room`` to spare) or moved to their neighbours' midpoint.  Returns how many retired."""
    a, b, c = abc
    deletions = 0
    if fast:
        # An empty triangle may be swept away: the processor is useless and
        # retires (its neighbours' segment replaces it).  A band keeps min_k.
        dele = cand[empty]
        dele_now, mid_idx = dele[:room], dele[room:]
        edit.keep[dele_now] = 0
        deletions = len(dele_now)
        if deletions:
            # A retirement moves the string from b to the base a-c.
            d = np.searchsorted(cand, dele_now)
            edit.moved = max(edit.moved, float(np.max(_to_segment(b[d], a[d], c[d]))))
    else:
        mid_idx = cand[empty]
    if len(mid_idx):
        pos = np.searchsorted(cand, mid_idx)
        # The rounded midpoint can land a few ulps across the base a-c.  It is
        # nudged toward b until the exact test puts it in the closed triangle,
        # so the new string a-m-c lies in (a, b, c), whose emptiness is what
        # was checked; a processor whose midpoint never gets there waits.
        mids, inside = _into_triangle(a[pos], b[pos], c[pos], 0.5 * (a[pos] + c[pos]))
        if inside.any():
            edit.move(mid_idx[inside], mids[inside], -1, b[pos[inside]])
    return deletions


def _seeing_obstacles(
    edit: _Edit,
    cand: NDArray[np.intp],
    seeing: NDArray[np.bool_],
    counts: NDArray[np.intp],
    obs: NDArray[np.intp],
    abc: Triangles,
    index: ObstacleIndex,
    fast: bool,
    alpha: float,
    standoff: float,
    expired: Limit | None,
    enough: float,
) -> tuple[NDArray[np.bool_], bool]:
    """The processors whose triangle holds obstacles: pulled toward a lone one (the paper's
    schedule) or replaced by processors at the obstacles' hull on their side (sec. 4), many
    at once where numpy can take them together.  Returns which of ``cand`` moved, and whether
    the limit cut the pass short."""
    a, b, c = abc
    starts = np.concatenate(([0], np.cumsum(counts)))
    pts = index.points

    def count(A: NDArray[np.float64], B: NDArray[np.float64], C: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.bincount(index.query_triangles(A, B, C)[0], minlength=len(A))

    moved = np.zeros(len(cand), dtype=bool)
    rows = np.nonzero(seeing)[0]
    settled: dict[int, _moves.Move | None] = {}
    if fast and (len(rows) >= _BATCH or len(obs) >= _BATCH_PAIRS):
        # Settle what can be settled for all at once; the rest go through the
        # loop below, one processor at a time.
        done = _vectorised.settle(a, b, c, rows, counts, obs, pts[obs], standoff, count, expired)
        if len(done.rows):
            edit.move(cand[done.rows], done.points, done.holds, b[done.rows])
            moved[done.rows] = True
        settled, rows = done.moves, done.left
    for n_done, j in enumerate(rows.tolist()):
        if j in settled:
            mv = settled[j]
        else:
            if expired is not None and n_done % CHECK_EVERY == CHECK_EVERY - 1 and expired():
                return moved, True
            ids = obs[starts[j] : starts[j + 1]]
            S = pts[ids]
            if not fast and len(ids) == 1:
                mv = _moves.pull(a[j], b[j], c[j], S[0], int(ids[0]), alpha, standoff)
            else:
                mv = _moves.replace(a[j], b[j], c[j], S, ids, standoff, count, expired)
        if mv is None:
            continue
        m = int(cand[j])
        moved[j] = True
        new_pts, new_holds = mv
        if len(new_pts) == 1:
            edit.moved = max(edit.moved, math.dist(new_pts[0], b[j]))
            edit.points[m] = new_pts[0]
            edit.holds[m] = new_holds[0]
        else:
            edit.chains[m] = mv
            edit.keep[m] = len(new_pts)
            if edit.moved < enough:  # past it the exact size of this move changes nothing
                edit.moved = max(edit.moved, _displacement(a[j], b[j], c[j], new_pts))
    return moved, False


def _splice(edit: _Edit) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The new string: retired processors left out, chains put in their processor's place."""
    keep = edit.keep
    total = int(keep.sum())
    offs = np.cumsum(keep) - keep
    out_P = np.empty((total, 2))
    out_H = np.empty(total, dtype=np.intp)
    single = keep == 1
    out_P[offs[single]] = edit.points[single]
    out_H[offs[single]] = edit.holds[single]
    for m, (q, hq) in edit.chains.items():
        o = offs[m]
        out_P[o : o + len(q)] = q
        out_H[o : o + len(q)] = hq
    return out_P, out_H


def run(state: SweepState, index: ObstacleIndex, params: Params) -> SweepState:
    """Sweep until the largest move is below ``params.move_tol`` or a limit is hit.

    The deadline, and ``stop()`` (the caller no longer wants the answer),
    are checked before every pass and every few processors within one;
    ``stop`` ends the run with ``stop_reason == "cancelled"``."""
    expired = limit(params.deadline, params.stop)
    state.length_history.append(_length(state, params.measure))
    if 0 in params.snapshots:
        _snapshot(state, 0)
    churn = 0  # sweeps running of steady churn
    while state.sweeps < params.max_sweeps:
        if expired is not None and expired():
            state.stop_reason = _why(params.stop)
            return state
        sweep = _sweep(state, index, params, expired)
        _record(state, params, sweep)
        if sweep.cut_short:
            # Processors not reached this sweep did not move because they were
            # never looked at; a partial sweep says nothing about eq. 6.
            state.stop_reason = _why(params.stop)
            return state
        churn = _churn(state, sweep, params.move_tol, churn)
        if sweep.moved < params.move_tol and (not sweep.changed or churn >= CHURN_SWEEPS):
            state.stop_reason = "converged"
            return state
    state.stop_reason = "max_sweeps"
    return state


class Sweep(NamedTuple):
    """What one sweep did: the largest move, the processors that saw an empty triangle and
    those that moved for obstacles, whether any was inserted or retired, and whether a limit
    cut it short."""

    moved: float
    created: int
    selected: int
    changed: bool
    cut_short: bool
    by_part: NDArray[np.intp] | None = None  # of several strings: per string, created and selected


def _sweep(state: SweepState, index: ObstacleIndex, params: Params, expired: Limit | None) -> Sweep:
    """Every processor updated once, in passes of non-adjacent ones.

    Processors created by a replacement count as updated; the others keep
    their place in the queue however the indices shift, so churn at one end
    never starves the rest of the string."""
    alpha = min(1.0, params.beta * (1.0 + state.sweeps / params.T))
    k = len(state.points)
    todo = np.ones(k, dtype=bool)
    parts = state.parts
    by_part = None if parts is None else np.zeros((int(parts[-1]) + 1, 2), dtype=np.intp)
    if not state.closed:
        todo[[0, -1]] = False
        if parts is not None:
            joins = np.flatnonzero(np.diff(parts))
            todo[joins] = todo[joins + 1] = False
    elif k < 3:
        todo[:] = False
    moved, created, selected, passes = 0.0, 0, 0, 0
    changed = cut_short = False
    while todo.any():
        if expired is not None and passes and expired():
            cut_short = True
            break
        cand = _pick(todo, state.closed)
        done = _half_sweep(
            state,
            cand,
            index,
            fast=params.schedule == "fast",
            alpha=alpha,
            standoff=params.standoff,
            min_k=params.min_k,
            expired=expired,
            # Once this sweep moved the string by the tolerance, how much
            # more it moved it cannot change eq. 6's verdict.
            enough=params.move_tol if moved < params.move_tol else 0.0,
        )
        cut_short |= done.cut
        passes += 1
        todo[cand] = False
        if parts is not None and by_part is not None:
            _tally(state, parts, cand, done, by_part)
            parts = state.parts
        if done.counts is not None:
            todo = np.repeat(todo, done.counts)
        if state.closed and len(state.points) < 3:
            todo[:] = False
        moved = max(moved, done.moved)
        created += done.created
        selected += done.selected
        state.inserted += done.inserted
        state.deleted += done.deleted
        changed |= bool(done.inserted or done.deleted)
        if done.cut:
            break
    return Sweep(moved, created, selected, changed, cut_short, by_part)


def _tally(
    state: SweepState, parts: NDArray[np.intp], cand: NDArray[np.intp], done: Pass, by_part: NDArray[np.intp]
) -> None:
    """A pass over several strings counted string by string (``parts``: each old processor's)."""
    n = len(by_part)
    owner = parts[cand]
    by_part[:, 0] += np.bincount(owner[done.empty], minlength=n)
    by_part[:, 1] += np.bincount(owner[done.seen], minlength=n)
    if done.counts is not None:
        c = done.counts
        assert state.part_changes is not None
        state.part_changes[:, 0] += np.bincount(parts, weights=np.maximum(c - 1, 0), minlength=n).astype(
            np.intp
        )
        state.part_changes[:, 1] += np.bincount(parts, weights=c == 0, minlength=n).astype(np.intp)
        state.parts = np.repeat(parts, c)


def _snapshot(state: SweepState, sweep: int) -> None:
    state.snapshots[sweep] = state.points.copy()
    if state.parts is not None:
        state.part_snapshots[sweep] = state.parts.copy()


def _record(state: SweepState, params: Params, sweep: Sweep) -> None:
    """The sweep counted, its length and counts kept, its snapshot taken, the caller told."""
    state.sweeps += 1
    state.length_history.append(_length(state, params.measure))
    if params.callback is not None:
        params.callback(state.sweeps, state.length_history[-1], state.points.copy())
    state.created_history.append(sweep.created)
    state.selected_history.append(sweep.selected)
    if sweep.by_part is not None:
        state.part_counts.append(sweep.by_part)
    if state.sweeps in params.snapshots:
        _snapshot(state, state.sweeps)


def _churn(state: SweepState, sweep: Sweep, move_tol: float, churn: int) -> int:
    """Sweeps running of churn that moves nothing, after this one.

    Eq. 6: no processor inserted or retired, and the largest movement below
    the tolerance.  Churn that moves nothing (a processor retired and put
    back at collinear corners sweep after sweep, each moving the string by
    less than the tolerance) with the length steady for CHURN_SWEEPS sweeps
    running is converged too; otherwise it would run to the deadline."""
    length = state.length_history[-1]
    steady = abs(state.length_history[-2] - length) <= _STEADY * max(length, 1e-300)
    return churn + 1 if sweep.moved < move_tol and sweep.changed and steady else 0
