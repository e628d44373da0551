"""The solver endpoints' work, stage by stage: parse, project, solve, serialise.

Each function takes a parsed JSON body and gives the GeoJSON Feature that
answers it, or raises a :class:`~service.problems.Problem`.  ``progress``
follows the solve and ``stop()`` turning true (the client hung up) ends it.
They run in a worker thread, never on the event loop.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import ston_core

from . import output, parse, plane, solve
from .layers import Layers
from .layers.local import Local
from .observability import Clock
from .schemas import SmoothOptions, TightenOptions
from .settings import Settings
from .solve import Progress, Stop


def tighten(
    doc: Any,
    settings: Settings,
    clock: Clock,
    progress: Progress | None = None,
    *,
    stop: Stop | None = None,
    layers: Layers | None = None,
    shared: dict[str, Local] | None = None,
    route_ptr: str = "/route",
) -> dict[str, Any]:
    """``POST /v1/tighten``: the shortest path homotopic to the route.  ``layers``
    resolves stored obstacle layers; ``shared`` and ``route_ptr`` serve a batch."""
    req = parse.path(doc, TightenOptions, settings, layers=layers, shared=shared, route_ptr=route_ptr)
    clock.lap("parse")
    pl = plane.place(req.crs_text, req.route, req.layer)
    clock.lap("project")
    solver = partial(ston_core.tighten, schedule=req.opts.schedule)
    solved = solve.path(req, pl, settings, solver, progress, stop)
    clock.lap("solve")
    return output.path_feature(req, pl, solved, settings)


def smooth(
    doc: Any,
    settings: Settings,
    clock: Clock,
    progress: Progress | None = None,
    *,
    stop: Stop | None = None,
    layers: Layers | None = None,
    shared: dict[str, Local] | None = None,
    route_ptr: str = "/route",
) -> dict[str, Any]:
    """``POST /v1/smooth``: a smooth shorter path, kept ``clearance_m`` from
    every obstacle on the ground.  Arguments as in :func:`tighten`."""
    req = parse.path(doc, SmoothOptions, settings, layers=layers, shared=shared, route_ptr=route_ptr)
    clock.lap("parse")
    pl = plane.place(req.crs_text, req.route, req.layer)
    clock.lap("project")
    # The service grows the obstacles by the clearance on the ground itself,
    # so the core smooths among the grown outlines with no clearance of its own.
    solved = solve.path(req, pl, settings, ston_core.smooth, progress, stop)
    clock.lap("solve")
    return output.path_feature(req, pl, solved, settings)


def hull(
    doc: Any, settings: Settings, clock: Clock, progress: Progress | None = None, *, stop: Stop | None = None
) -> dict[str, Any]:
    """``POST /v1/hull``: the convex hull of every vertex; ``progress`` follows the band's perimeter."""
    req = parse.hull(doc, settings)
    clock.lap("parse")
    w, pts_w, _ = plane.project(req.crs_text, req.layer.sources)
    clock.lap("project")
    solved = solve.hull(req, w, pts_w, settings, progress, stop)
    clock.lap("solve")
    return output.hull_feature(req, w, solved)


PATHS = {"tighten": tighten, "smooth": smooth}  # the path endpoints by name, for batches and the CLI
