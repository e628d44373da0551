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
    doc: Any, call: Call, model: type[TightenOptions], solver: Callable[[Any], solve.Solver]
) -> dict[str, Any]:
    """The stages of a path solve; ``solver(options)`` is the core function to run.

    A detour (``on_crossing: "detour"``) that runs beyond the area the
    obstacles were taken for has them taken again for its points too, within
    the same time budget, until they cover it."""
    reach, within = None, call.within
    for _ in range(MAX_REACH):
        req = parse.read_path(
            doc,
            model,
            call.settings,
            layers=call.layers,
            shared=call.shared,
            route_ptr=call.route_ptr,
            stop=call.stop,
            crs=call.crs,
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
        try:
            solved = solve.path(req, pl, call.settings, solver(req.opts), call.progress, call.stop)
            break
        except solve.Reaches as e:
            reach, within = (e.ll if reach is None else np.vstack([reach, e.ll])), req.budget
    else:
        raise invalid(
            "/route",
            f"the way round the obstacles it crosses kept reaching new ones, {MAX_REACH} times; send a route "
            "nearer the path wanted",
            "Detour too wide",
        )
    call.clock.lap("solve")
    feature = output.path_feature(req, pl, solved, call.settings)
    call.clock.lap("draw")
    return feature


def tighten(doc: Any, call: Call) -> dict[str, Any]:
    """``POST /v1/tighten``: the shortest path homotopic to the route."""
    return _path(doc, call, TightenOptions, lambda opts: partial(ston_core.tighten, schedule=opts.schedule))


def smooth(doc: Any, call: Call) -> dict[str, Any]:
    """``POST /v1/smooth``: a smooth shorter path, kept ``clearance_m`` from every obstacle on the ground.

    The service grows the obstacles by the clearance on the ground itself, so
    the core smooths among the grown outlines with no clearance of its own."""
    return _path(doc, call, SmoothOptions, lambda _opts: ston_core.smooth)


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
    """A mode's options model (with its defaults) and the work that answers it."""

    options: type[BaseModel]
    work: Callable[[Any, Call], dict[str, Any]]
    is_path: bool = True  # a path from a route (tighten, smooth); the hull has no route, batch or layer


# The one table of modes: the endpoints, batches, OGC processes and the CLI all look them up here.
MODES: dict[str, Mode] = {
    "tighten": Mode(TightenOptions, tighten),
    "smooth": Mode(SmoothOptions, smooth),
    "hull": Mode(HullOptions, hull, is_path=False),
    # Planning's batch items: each route's first and last positions are from and to.
    "route": Mode(RouteOptions, plan.batch_item),
}
