"""The solver endpoints' work, stage by stage: parse, project, solve, draw, serialise.

Each function takes a parsed JSON body and the :class:`Call` it runs with,
and gives the GeoJSON Feature that answers it, or raises a
:class:`~service.problems.Problem`.  They run in a worker thread, never on
the event loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from pydantic import BaseModel

import ston_core

from ..geo import plane
from ..problems import invalid
from . import output, parse, pieces, plan, solve
from .call import Call
from .options import HullOptions, RouteOptions, SmoothOptions, TightenOptions


def _path(
    read: Callable[..., parse.PathRecord],
    call: Call,
    model: type[TightenOptions],
    solver: Callable[[Any], solve.Solver],
) -> dict[str, Any]:
    """The stages of a path solve; ``read(model, settings, ...)`` reads the request (a body, or a
    batch's item: :func:`.parse.read_path`, :func:`.parse.read_item`), ``solver(options)`` is the
    core function to run.

    A detour (``on_crossing: "detour"``) that runs beyond the area the
    obstacles were taken for has them taken again for its points too, within
    the same time budget, until they cover it."""
    reach, within = None, call.within
    for _ in range(MAX_REACH):
        req = read(
            model,
            call.settings,
            layers=call.layers,
            shared=call.shared,
            stop=call.stop,
            within=within,
            since=call.clock.since if reach is None else None,
            reach_ll=reach,
        )
        call.clock.lap("parse")
        if pieces.needed(req):  # beyond one gnomonic plane: a piece at a time
            feature = pieces.path(
                req, call.settings, solver(req.opts), call.stop, smooth=model is SmoothOptions
            )
            call.clock.lap("solve")
            return feature
        pl = plane.place(req.crs, req.route, req.layer, req.clearance_m, req.reach_ll)
        call.clock.lap("project")
        solved = solve.path(req, pl, call.settings, solver(req.opts), call.progress, call.stop)
        if not isinstance(solved, solve.Reaches):
            break
        reach, within = (solved.ll if reach is None else np.vstack([reach, solved.ll])), req.budget
    else:
        raise invalid(
            req.route_at,
            f"the way round the obstacles it crosses kept reaching new ones, {MAX_REACH} times; send a route "
            "nearer the path wanted",
            "Detour too wide",
        )
    call.clock.lap("solve")
    feature = output.path_feature(req, pl, solved, call.settings)
    call.clock.lap("draw")
    return feature


def _tightener(opts: Any) -> solve.Solver:
    return partial(ston_core.tighten, schedule=opts.schedule)


def _smoother(_opts: Any) -> solve.Solver:
    return ston_core.smooth


def tighten(doc: Any, call: Call) -> dict[str, Any]:
    """``POST /v1/tighten``: the shortest path homotopic to the route."""
    return _path(partial(parse.read_path, doc), call, TightenOptions, _tightener)


def smooth(doc: Any, call: Call) -> dict[str, Any]:
    """``POST /v1/smooth``: a smooth shorter path, kept ``clearance_m`` from every obstacle on the ground.

    The service grows the obstacles by the clearance on the ground itself, so
    the core smooths among the grown outlines with no clearance of its own."""
    return _path(partial(parse.read_path, doc), call, SmoothOptions, _smoother)


def hull(doc: Any, call: Call) -> dict[str, Any]:
    """``POST /v1/hull``: the convex hull of every vertex; ``progress`` follows the band's perimeter."""
    req = parse.read_hull(doc, call.settings, call.clock.since)
    call.clock.lap("parse")
    w, pts_w, _ = plane.project(req.crs, req.layer.sources)
    call.clock.lap("project")
    solved = solve.hull(req, w, pts_w, call.settings, call.progress, call.stop)
    call.clock.lap("solve")
    return output.hull_feature(req, w, solved)


MAX_REACH = 4  # times the obstacles are taken again for a detour that runs beyond them


@dataclass(frozen=True)
class Mode:
    """A mode's options model (with its defaults), the work that answers a body of it, and the
    work that answers one route of a batch of it (None: the mode has no batches)."""

    options: type[BaseModel]
    work: Callable[[Any, Call], dict[str, Any]]
    item: Callable[[parse.Item, Call], dict[str, Any]] | None = None
    is_path: bool = True  # a path from a route (tighten, smooth); the hull has no route, batch or layer


# The one table of modes: the endpoints, batches, OGC processes and the CLI all look them up here.
MODES: dict[str, Mode] = {
    "tighten": Mode(
        TightenOptions,
        tighten,
        lambda it, call: _path(partial(parse.read_item, it), call, TightenOptions, _tightener),
    ),
    "smooth": Mode(
        SmoothOptions,
        smooth,
        lambda it, call: _path(partial(parse.read_item, it), call, SmoothOptions, _smoother),
    ),
    "hull": Mode(HullOptions, hull, is_path=False),
    # Planning: a body is /v1/route's; a batch's item has its route's first and last positions as
    # from and to.
    "route": Mode(RouteOptions, plan.route, plan.batch_item),
}
