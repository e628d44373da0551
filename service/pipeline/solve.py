"""The solve stage: the request in the working plane, through the core, and checked.

Everything here runs in a worker thread, never on the event loop.  The
solver's own deadline check inside the sweep loop is what stops the work.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

import ston_core
from ston_core.errors import StonError

from ..errors import Deadline
from ..geo import certify, clearance, detour, mistakes, obstacles
from ..geo.plane import Plane, place_of
from ..geo.projection import Working
from ..geo.repair import REQUEST_CROSSINGS, Budget
from ..problems import (
    CANCELLED,
    Obstacle,
    Problem,
    crosses,
    from_core,
    invalid,
    problem,
    touches,
    uncertified,
)
from ..settings import Settings
from . import refs
from .parse import HullRecord, PathRecord

# ``progress(sweep, length_m, coordinates)``: ``coordinates()`` gives the
# string after that sweep in the request's CRS, computed only when called.
Progress = Callable[[int, float, Callable[[], list[Any]]], None]
Stop = Callable[[], bool]
# ston_core.tighten or ston_core.smooth, with the endpoint's own options bound.
Solver = Callable[..., ston_core.TightenResult]


@dataclass(frozen=True)
class SolvedPath:
    """The core's result, with what the service did to get it."""

    result: ston_core.TightenResult
    obstacle_points: int  # distinct point obstacles (vertices and point features) the solver saw
    warnings: list[str]
    # With on_crossing "detour": each run of the route through obstacles and its way round.
    detours: list[dict[str, Any]] = field(default_factory=list)


def _frames(
    progress: Progress | None, w: Working
) -> Callable[[int, float, NDArray[np.float64]], None] | None:
    """The core's per-sweep callback, for ``progress``: the string's coordinates on demand."""
    if progress is None:
        return None
    report = progress

    def callback(sweep: int, length: float, pts: NDArray[np.float64]) -> None:
        report(sweep, length, lambda: w.inverse(pts).tolist())

    return callback


def _solver_shapes(
    req: PathRecord, pl: Plane, outlines: obstacles.Outlines, limit: int, routes: list[NDArray[np.float64]]
) -> tuple[obstacles.Outlines | None, list[NDArray[np.float64]], list[str]]:
    """What the strings keep out of, and the routes (``pl.route``, or its detour; or a plan's
    guides, all between the same two ends) they start from.

    Without a clearance these are the features themselves (None).  With one
    they are the features grown by it, and each route is first pushed out of
    them on its own side.
    """
    layer, w, clearance_m = pl.layer, pl.w, req.clearance_m
    if clearance_m <= 0:
        return None, routes, []
    # A part per million more, so that no rounding between planes puts the
    # path a nanometre inside the clearance on the ground.
    r = clearance_m * w.stretch * (1 + 1e-6)
    at = req.option_at("clearance_m")
    grown = obstacles.grow(layer, pl.xy, outlines, r, limit, at)  # first: it refuses too many vertices
    plain = clearance.originals(layer, pl.xy, outlines.pairs())
    geoms = clearance.by_feature(plain)
    names = ("from", "to") if req.subject == mistakes.ENDS else ("the route's start", "the route's end")
    grown, warnings, exits = clearance.open_ends(grown, routes[0], r, layer.describe, geoms, names)
    routes = [clearance.leave_by(route, exits) for route in routes]

    def explain(fa: int, fb: int, p: NDArray[np.float64]) -> Problem:
        width = float(geoms[fa].distance(geoms[fb])) / w.stretch if fa != fb else 0.0
        return clearance.gap_problem(fa, fb, width, clearance_m, layer.describe, place_of(w, p), at)

    starts = []
    for route in routes:
        pushed, moved = clearance.push_out(route, grown, plain, r, explain)
        if moved:
            warnings.append(
                f"the route passed closer than clearance_m to obstacles; {moved} of its points were pushed out to it"
            )
        starts.append(pushed)
    return obstacles.Outlines.of(grown), starts, warnings


def _detour(
    pl: Plane,
    outlines: obstacles.Outlines,
    named: Callable[[int, NDArray[np.float64]], Obstacle],
    budget: Any,
    stop: Stop | None,
) -> tuple[NDArray[np.float64], list[dict[str, Any]], NDArray[np.float64]]:
    """The route taken round what it crosses (:mod:`service.geo.detour`), each detour as the
    answer reports it (the features, where the route entered, the lengths on the ground), and
    the corners of the corridors the ways round were searched in.  The search ends at the
    request's deadline (503) or when its client leaves, as a solve does."""
    w = pl.w

    def halt() -> bool:
        return budget.expired() or (stop is not None and stop())

    try:
        bad = certify.entered(w, pl.route, outlines)
        route, found = detour.around(
            pl.route, outlines, DETOUR_MARGIN_M * w.stretch, DETOUR_WALL_M * w.stretch, halt, bad
        )
    except detour.Stopped:
        if stop is not None and stop():
            raise CANCELLED from None
        raise Deadline(
            f"the deadline of {budget.ms} ms passed while the ways round the obstacles the route "
            "crosses were searched; send a longer options.deadline_ms, or a route that crosses less"
        ) from None
    except detour.EndInside as e:
        raise crosses(named(e.fid, e.at), "cannot be taken round, as an end of it lies in") from None
    except detour.NoWayRound as e:
        ob = named(e.fid, e.at)
        message = f"the route crosses {ob.name} at {ob.at}, and no way round it was found near the crossing"
        raise problem(
            "Route crosses an obstacle", f"{ob.pointer}: {message}", errors=[ob.entry(message)]
        ) from None
    out = []
    for d in found:
        inside, around = w.ground_length(d.inside), w.ground_length(d.around)
        at = named(d.fids[0], d.entered).at
        out.append(
            {
                "features": [{"pointer": pl.layer.pointer(f), "name": pl.layer.describe(f)} for f in d.fids],
                **(at.entry() if at is not None else {}),
                "inside_m": inside,
                "around_m": around,
                "added_m": around - inside,
            }
        )
    searched = np.vstack([d.searched for d in found]) if found else np.zeros((0, 2))
    return route, out, searched


@dataclass(frozen=True)
class Reaches:
    """What :func:`path` gives for a detour that runs beyond the area the obstacles were taken
    for: the lon/lat points (``ll``) to take them for too, before it is solved again."""

    ll: NDArray[np.float64]


DETOUR_MARGIN_M = 0.5  # how far before and after its crossings a detour leaves and rejoins the route
DETOUR_WALL_M = 1e-6  # point and line obstacles are walls this wide to the way round


DENSIFY_IGNORED = (
    "options.densify_m is ignored and will be removed: lines and polygons are solved exactly on their "
    "vertices, with no samples between them"
)


def path(
    req: PathRecord,
    pl: Plane,
    settings: Settings,
    solver: Solver,
    progress: Progress | None = None,
    stop: Stop | None = None,
    outlines: obstacles.Outlines | None = None,
) -> SolvedPath | Reaches:
    """The path among the obstacles: the core on the vertices of their outlines,
    and the answer checked against the outlines themselves; or :class:`Reaches`, when a detour
    runs beyond the obstacles taken.  ``outlines``: the layer's, when the caller built them
    already (and said their warnings)."""
    layer = pl.layer
    found: list[str] = []
    if outlines is None:
        outlines, found = obstacles.features(layer, pl.xy, Budget(REQUEST_CROSSINGS, stop))
    warnings = [*req.warnings, *found]

    def named(fid: int, at: NDArray[np.float64]) -> Obstacle:
        return Obstacle(layer.pointer(fid), layer.describe(fid), place_of(pl.w, at))

    route_w = pl.route
    detours: list[dict[str, Any]] = []
    if req.opts.on_crossing == "detour":
        route_w, detours, searched = _detour(pl, outlines, named, req.budget, stop)
        if detours:
            # The obstacles must be known wherever a way round was searched, not only where it
            # runs; and not cut to the cap where it runs (a path that keeps off the cut is as
            # short among the whole obstacles as among the cut ones).
            ll = pl.w.lonlat(np.vstack([route_w, searched]))
            if not refs.covers(req.reach_ll, ll) or pl.beyond_cap(ll[: len(route_w)]):
                return Reaches(ll)
            n = len(detours)
            warnings.append(
                f"the route crossed obstacles: {n} run{'s' if n > 1 else ''} of it through them "
                f"{'were' if n > 1 else 'was'} replaced by the shortest way round before tightening "
                "(diagnostics.detours)"
            )
    callback = _frames(progress, pl.w)

    def one(starts: list[NDArray[np.float64]], index: ston_core.ObstacleIndex, **kw: Any) -> list[Any]:
        return [solver(starts[0], index, callback=callback, **kw)]

    return _solve(req, pl, [route_w], settings, one, stop, outlines, warnings, detours)[0]


def paths(
    req: PathRecord,
    pl: Plane,
    routes: list[NDArray[np.float64]],
    settings: Settings,
    stop: Stop | None,
    outlines: obstacles.Outlines,
) -> list[SolvedPath]:
    """Several routes between the same two ends (a plan's guides, in the plane) among the same
    obstacles, each tightened by the core and checked as :func:`path` checks its answer: one
    set of vertices and one index for all, and one sweep loop (:func:`ston_core.tighten_many`)."""
    schedule = req.opts.schedule

    def many(starts: list[NDArray[np.float64]], index: ston_core.ObstacleIndex, **kw: Any) -> list[Any]:
        return ston_core.tighten_many(starts, index, schedule=schedule, **kw)

    return _solve(req, pl, routes, settings, many, stop, outlines, list(req.warnings), [])


def _solve(
    req: PathRecord,
    pl: Plane,
    routes: list[NDArray[np.float64]],
    settings: Settings,
    run: Callable[..., list[ston_core.TightenResult]],
    stop: Stop | None,
    outlines: obstacles.Outlines,
    warnings: list[str],
    detours: list[dict[str, Any]],
) -> list[SolvedPath]:
    """The routes (in the plane, clear of every obstacle) through ``run`` (the core, with the
    request's options), each answer checked against the obstacles themselves."""
    opts, layer = req.opts, pl.layer
    deadline, deadline_ms = req.budget.deadline, req.budget.ms
    if "densify_m" in opts.model_fields_set:
        warnings = [DENSIFY_IGNORED, *warnings]

    def named(fid: int, at: NDArray[np.float64]) -> Obstacle:
        return Obstacle(layer.pointer(fid), layer.describe(fid), place_of(pl.w, at))

    for route_w in routes:
        bad = certify.entered(pl.w, route_w, outlines)
        if bad:
            raise crosses(named(bad[0].fid, bad[0].at), bad[0].how)
    grown, starts, more = _solver_shapes(req, pl, outlines, settings.max_obstacle_vertices, routes)
    warnings = [*warnings, *more]
    if grown is None:
        points = [(f, pl.xy[k]) for f, k in layer.points]
        obs = obstacles.vertices(points, outlines).without_near(routes[0][[0, -1]])
        keep_out = outlines
    else:
        obs = obstacles.vertices([], grown)
        keep_out = grown

    def locate(i: int) -> Obstacle:
        return named(int(obs.fids[i]), obs.points[i])

    index = ston_core.ObstacleIndex(obs.points)
    # An answer sent back touches the walls and corners it wraps: take it to that side.
    starts, _ = obstacles.unpin(starts, obs, keep_out, index)
    hit = obstacles.touching(starts, index)
    if hit is not None:
        raise touches(locate(hit))
    try:
        results = run(
            starts,
            index,
            beta=opts.beta,
            T=opts.T,
            epsilon=opts.epsilon,
            max_sweeps=opts.max_sweeps,
            deadline=deadline,
            snapshots=opts.snapshots,
            verify=opts.verify,
            measure=pl.w.ground_length,
            stop=stop,
        )
    except StonError as e:
        raise from_core(e, "/obstacles", locate) from None
    out = []
    for res in results:
        if res.stop_reason == "cancelled":
            raise CANCELLED
        notes = list(warnings)
        cert, note = certify.check(pl.w, res.path, keep_out)
        if cert is not None:
            raise uncertified(named(cert.fid, cert.at), cert.how)
        if note:
            notes.append(note)
        if res.stop_reason == "deadline":
            notes.append(f"stopped at the deadline of {deadline_ms} ms before converging")
        if opts.verify and res.homotopy_verified is None:
            notes.append(
                f"verify did not finish within the deadline of {deadline_ms} ms: "
                "homotopy_verified and optimality_gap are unknown"
            )
        out.append(SolvedPath(res, len(index.points), notes, detours))
    return out


@dataclass(frozen=True)
class SolvedHull:
    """The core's hull, and the ring the answer gives: the hull, or the band as it stands."""

    result: ston_core.HullResult
    ring: NDArray[np.float64]  # in the request's CRS
    area_m2: float
    perimeter_m: float
    warnings: list[str]


def hull(
    req: HullRecord,
    w: Working,
    pts_w: NDArray[np.float64],
    settings: Settings,
    progress: Progress | None = None,
    stop: Stop | None = None,
) -> SolvedHull:
    deadline = req.budget.deadline
    # Without options.max_sweeps, the core's own default.
    sweeps = {} if req.opts.max_sweeps is None else {"max_sweeps": req.opts.max_sweeps}
    try:
        h = ston_core.hull(
            pts_w,
            **sweeps,
            deadline=deadline,
            snapshots=req.opts.snapshots,
            callback=_frames(progress, w),
            measure=w.ground_length,
            stop=stop,
        )
    except StonError as e:
        raise from_core(e, "/points") from None
    if h.stop_reason == "cancelled":
        raise CANCELLED
    warnings: list[str] = []
    if h.converged or (len(h.vertices) >= 3 and h.stop_reason == "max_sweeps"):
        ring_w = h.vertices
        # Hull vertices are input points: answer with the request's own coordinates.
        ring = req.points[h.indices]
    else:
        # Stopped early: the band as it stands encloses every point.
        ring_w = h.band
        ring = w.inverse(ring_w)
        warnings.append(
            f"stopped ({h.stop_reason}) before converging: the polygon is the band as it stands, "
            "which encloses every point but is larger than the hull"
        )
    area, perimeter = w.ground_area_perimeter(ring_w)
    if 2 * area < obstacles.TOUCH_M * perimeter:
        # Collinear in the request's CRS, but not quite in the working plane.
        raise invalid(
            "/points",
            f"all hull points are collinear: the hull is {2 * area / perimeter:.2g} m wide, "
            f"under {obstacles.TOUCH_M} m; the hull has no area",
        )
    return SolvedHull(h, ring, area, perimeter, warnings)
