"""A route that crosses obstacles, taken round them: ``options.on_crossing: "detour"``.

Routes drawn by another tool, on other data, often cut a corner of a
building or a coast.  Each run of the route through obstacles (from where
it enters the first to where it leaves the last, its pieces between them
counted in when they are shorter than ``margin``, and runs into a
courtyard the crossed features wall in taken with the next) is replaced by the
shortest way round from just before the run to just after it: the best
channel of the planner (:mod:`ston_plan`) through the free space among all
the obstacles near it, not only those crossed, so the way round one never
runs through its neighbour.  The string then tightens from there as from
any route.  The way round fixes the homotopy class the answer is the
shortest path of: the shortest class that agrees with the route outside
its crossings.

A route with an end inside an obstacle cannot be taken round it and is
refused, as without the option.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
import shapely.ops
from numpy.typing import NDArray

import ston_plan

from .obstacles import Outlines, Violation, violations

GROWTHS = 4  # times a run's corridor may double when no way round is found in it
WIDE = 8.0  # features crossed wider than this many times their run: the search starts round the run


@dataclass(frozen=True)
class Detour:
    """One run of the route through obstacles and the way round that replaced it, in the plane."""

    fids: list[int]  # the features the run crossed, in the order it met them
    entered: NDArray[np.float64]  # where the run entered the first
    inside: NDArray[np.float64]  # the route's piece that was replaced, from just before to just after
    around: NDArray[np.float64]  # the way round that replaced it
    searched: NDArray[np.float64]  # the corners of the corridor the way round was searched in


class EndInside(Exception):
    """An end of the route lies in an obstacle: no way round starts there."""

    def __init__(self, fid: int, at: NDArray[np.float64]) -> None:
        super().__init__(fid)
        self.fid, self.at = fid, at


class NoWayRound(Exception):
    """No way round a run was found in a corridor grown :data:`GROWTHS` times."""

    def __init__(self, fid: int, at: NDArray[np.float64]) -> None:
        super().__init__(fid)
        self.fid, self.at = fid, at


class Stopped(Exception):
    """``stop()`` said to stop (the deadline passed, or the client left) before a way round was found."""


def around(
    route: NDArray[np.float64],
    outlines: Outlines,
    margin: float,
    wall: float,
    stop: Callable[[], bool] | None = None,
    bad: list[Violation] | None = None,
) -> tuple[NDArray[np.float64], list[Detour]]:
    """``route`` with every run through obstacles replaced by the shortest way round it.

    ``margin`` (plane units) is how far before and after a run the way round
    starts and ends, and ``wall`` how wide points and lines are made to be
    walls of the free space.  Returns the new route, whose vertices outside
    the runs are the route's own, bit for bit, and the detours in order along
    it; the route itself and no detours when it crosses nothing.  Raises
    :class:`EndInside` and :class:`NoWayRound`, and :class:`Stopped` when
    ``stop()`` says so, between runs, between growths and within a search.

    The walls are the features' parts (a city sent as one MultiPolygon is its
    houses), and a run's corridor is grown round the parts it crosses, not
    round the whole of every feature it enters.  ``bad``: what the route enters, when the caller
    judged it already (on the geodesics); else it is judged in the plane."""
    if bad is None:
        bad = violations(route, outlines, ends=True)
    if not bad:
        return route, []
    for v in bad:
        if v.how == "has an end point inside":
            raise EndInside(v.fid, v.at)
    line = shapely.LineString(route)
    runs = _runs(line, outlines, {v.fid for v in bad}, margin, wall)
    pieces, owner = shapely.get_parts(outlines.geoms, return_index=True)
    walls = [ston_plan.wall(g, wall) for g in pieces]
    part_fid = outlines.fids[owner]
    tree = shapely.STRtree(walls)

    asked: Callable[[], bool] = stop if stop is not None else (lambda: False)

    def halt() -> None:
        if asked():
            raise Stopped

    along = np.r_[0.0, np.cumsum(np.hypot(*np.diff(route, axis=0).T))]
    parts: list[NDArray[np.float64]] = [route[:1]]
    at, detours = 0.0, []
    i = 0
    while i < len(runs):
        a, fids = runs[i][0], list(runs[i][2])
        # A run that ends in a courtyard (a space the crossed features wall in) has no way round
        # of its own: it is taken with the next runs, until the way round reaches open ground.
        for j in range(i, len(runs)):
            halt()
            b = runs[j][1]
            fids += [f for f in runs[j][2] if f not in fids]
            s, g = (np.asarray(line.interpolate(d).coords[0]) for d in (a, b))
            run = shapely.ops.substring(line, a, b)
            crossed = [k for k in tree.query(run, predicate="intersects").tolist() if part_fid[k] in fids]
            near, whole = _bounds([s, g, run]), _bounds([s, g, *(walls[k] for k in crossed)])
            way, box = _way_round(s, g, near, whole, walls, tree, asked)
            if way is not None:
                break
        if way is None:
            raise NoWayRound(fids[0], np.asarray(line.interpolate(a + margin).coords[0]))
        parts += [route[(along > at) & (along < a)], way]
        inside = np.asarray(shapely.ops.substring(line, a, b).coords)
        corners = shapely.get_coordinates(box)[:4]
        detours.append(Detour(fids, np.asarray(line.interpolate(a + margin).coords[0]), inside, way, corners))
        at, i = b, j + 1
    parts += [route[along > at], route[-1:]]
    pts = np.vstack(parts)
    same = np.r_[False, np.all(np.diff(pts, axis=0) == 0, axis=1)]
    return pts[~same], detours


def _runs(
    line: shapely.LineString, outlines: Outlines, fids: set[int], margin: float, wall: float
) -> list[tuple[float, float, list[int]]]:
    """The runs through the features ``fids``: from ``margin`` before the first entry to
    ``margin`` after the last exit (distances along ``line``), with the features each crossed."""
    rows = np.nonzero(np.isin(outlines.fids, list(fids)))[0]
    pieces: list[tuple[float, float, int]] = []
    for r in rows.tolist():
        shape = ston_plan.wall(outlines.geoms[r], wall)
        for piece in shapely.get_parts(shapely.intersection(line, shape)):
            if piece.is_empty:
                continue
            ends = shapely.get_coordinates(piece)[[0, -1]]
            a, b = sorted(float(line.project(shapely.Point(p))) for p in ends)
            pieces.append((a, b, int(outlines.fids[r])))
    pieces.sort()
    merged: list[tuple[float, float, list[int]]] = []
    for a, b, fid in pieces:
        if merged and a - merged[-1][1] <= 2 * margin:
            a0, b0, fs = merged[-1]
            merged[-1] = (a0, max(b0, b), fs if fid in fs else [*fs, fid])
        else:
            merged.append((a, b, [fid]))
    n = line.length
    return [(max(0.0, a - margin), min(n, b + margin), fs) for a, b, fs in merged]


def _bounds(things: list[Any]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    xy = np.vstack(
        [np.reshape(t, (1, 2)) if isinstance(t, np.ndarray) else shapely.get_coordinates(t) for t in things]
    )
    return xy.min(axis=0), xy.max(axis=0)


def _way_round(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    near: tuple[NDArray[np.float64], NDArray[np.float64]],
    whole: tuple[NDArray[np.float64], NDArray[np.float64]],
    walls: list[Any],
    tree: shapely.STRtree,
    stop: Callable[[], bool],
) -> tuple[NDArray[np.float64] | None, Any]:
    """The guide route of the best channel from ``s`` to ``g`` among ``walls``, and the box it
    was found in; None for the route when none is.

    The box starts round ``whole`` (the run's ends and the features it crossed, as lo and hi),
    a quarter of its diagonal wider, and doubles until a way round is found.  Where those
    features are more than :data:`WIDE` times the run's own extent ``near``, it starts round
    ``near`` instead and takes in ``whole`` by the time it is as large: a route that cuts the
    tip of a cape is taken round the tip, not searched round the continent.  A way of length L
    found so is the shortest once the box holds the ellipse of every way from ``s`` to ``g`` no
    longer than L; until it does, the box grows to hold it and is searched once more.
    :class:`Stopped` when ``stop()`` says so, between growths or within the search."""
    lo, hi = near
    local = np.hypot(*(whole[1] - whole[0])) > WIDE * np.hypot(*(hi - lo))
    if not local:
        lo, hi = whole  # the features crossed are about the run's size: the box starts round them
    reach = max(float(np.hypot(*(hi - lo))) / 4, 1e-9)
    far = max(float(np.max(np.r_[lo - whole[0], whole[1] - hi])), 0.0)  # how much wider whole is
    box_lo, box_hi = lo - reach, hi + reach
    for _ in range(GROWTHS + 1 + _doublings(reach, far)):
        if stop():
            raise Stopped
        box = shapely.box(*box_lo, *box_hi)
        way = _in_box(s, g, box, walls, tree, stop)
        if way is _OFF:
            return None, box  # s or g is on no free ground: a run's end in an obstacle it does not cross
        if isinstance(way, ston_plan.Channel):
            e_lo, e_hi = _ellipse_box(s, g, way.length)
            if not local or (np.all(e_lo >= box_lo) and np.all(e_hi <= box_hi)):
                return np.asarray(way.guide, dtype=float), box
            # A shorter way may leave the box: search once more in one that holds every way
            # no longer than this one, where the best way is the shortest.
            box = shapely.box(*np.minimum(box_lo, e_lo), *np.maximum(box_hi, e_hi))
            again = _in_box(s, g, box, walls, tree, stop)
            best = again if isinstance(again, ston_plan.Channel) and again.length <= way.length else way
            return np.asarray(best.guide, dtype=float), box
        reach *= 2
        box_lo, box_hi = lo - reach, hi + reach
    return None, box


_OFF = object()  # an end on no free ground in the box


def _doublings(reach: float, far: float) -> int:
    """How many doublings of ``reach`` take it past ``far``."""
    return max(0, math.ceil(math.log2(far / reach))) if far > reach else 0


def _ellipse_box(
    s: NDArray[np.float64], g: NDArray[np.float64], length: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The box round every point p with |sp| + |pg| <= ``length`` (an ellipse of foci s and g)."""
    c, d = (s + g) / 2, g - s
    a = length / 2
    b = math.sqrt(max(a * a - float(d @ d) / 4, 0.0))
    cos, sin = (d / max(float(np.hypot(*d)), 1e-300)).tolist()
    half = np.array([math.hypot(a * cos, b * sin), math.hypot(a * sin, b * cos)]) * (1 + 1e-9)
    return c - half, c + half


def _in_box(
    s: NDArray[np.float64],
    g: NDArray[np.float64],
    box: Any,
    walls: list[Any],
    tree: shapely.STRtree,
    stop: Callable[[], bool],
) -> Any:
    """The best channel from ``s`` to ``g`` in the free space of ``box``; None when the two are on
    different pieces of it (a courtyard's wall between them) or the search finds none;
    :data:`_OFF` when one is on no free ground."""
    near = [walls[i] for i in tree.query(box).tolist()]
    # Only the piece of free ground both ends are on is searched.
    pieces = shapely.get_parts(ston_plan.free_space(box, near))
    on = [[k for k, p in enumerate(pieces) if p.covers(shapely.Point(e))] for e in (s, g)]
    if not on[0] or not on[1]:
        return _OFF
    common = sorted(set(on[0]) & set(on[1]))
    if not common:
        return None
    try:
        search = ston_plan.channels(ston_plan.mesh(pieces[common[0]], stop=stop), s, g, 1, stop=stop)
    except ston_plan.Stopped:
        raise Stopped from None
    if search.found:
        return search.found[0]
    if search.stopped:
        raise Stopped
    return None
