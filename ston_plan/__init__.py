"""ston_plan: the planner engine, the shortest path between two points among polygons.

A free space (a stored layer's whole map, or a corridor round the two
points) is triangulated once into a :class:`Mesh`; :func:`channels` searches
it best first for the shortest channel and alternatives in other homotopy
classes, exactly, and gives each a guide route inside it for the STON core to
tighten.  One path is searched by intervals (Polyanya's search), or, on a
mesh searched many times, over its tangent :func:`graph`, built once.  It
depends on numpy, shapely and numba only, and on nothing of the service
above it.

>>> import numpy as np, shapely
>>> import ston_plan
>>> free = ston_plan.free_space(shapely.box(0, 0, 10, 4), [shapely.box(4, 1, 6, 4)])
>>> m = ston_plan.mesh(free)
>>> found = ston_plan.channels(m, np.array([1.0, 3.0]), np.array([9.0, 3.0])).found
>>> round(found[0].length, 6)  # under the wall, round its two lower corners
9.211103
>>> g = ston_plan.graph(m)  # the mesh's tangent graph: once, then every query over it
>>> round(ston_plan.channels(m, np.array([1.0, 3.0]), np.array([9.0, 3.0]), graph=g).found[0].length, 6)
9.211103
"""

from ._corridor import ELLIPSE_SIDES, POINT_WALL, corridor, exit_bound, free_space, wall
from ._graph import Graph
from ._graph import build as graph
from ._mesh import Mesh, mesh, of_triangles, walled_in
from ._search import (
    BUDGET,
    RULE,
    STOP_EVERY,
    Channel,
    Rule,
    Search,
    channels,
)
from .errors import OffMesh, PlanError, Stopped


def warm() -> float:
    """Compile the search's kernels (or load them from numba's cache) by planning once on a tiny
    mesh, for one path and for alternatives, so that no request pays for it; its seconds."""
    import time

    import numpy as np
    import shapely

    t = time.perf_counter()
    free = free_space(shapely.box(0, 0, 10, 10), [shapely.box(4, 2, 6, 8)])
    m = mesh(free)
    a, b = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    for k in (1, 3):
        channels(m, a, b, k, stop=lambda: False)
    channels(m, a, b, graph=graph(m), stop=lambda: False)
    # Where a graph's path is not walked into its channel, the interval search finds the channel.
    from . import _graph, _search

    t0, t1 = m.locate(a), m.locate(b)
    assert t0 is not None and t1 is not None
    _search.shortest(m, a, b, t0, t1, allowed=_graph.along(m, np.array([a, b])))
    return time.perf_counter() - t


__all__ = [
    "BUDGET",
    "ELLIPSE_SIDES",
    "POINT_WALL",
    "RULE",
    "STOP_EVERY",
    "Channel",
    "Graph",
    "Mesh",
    "OffMesh",
    "PlanError",
    "Rule",
    "Search",
    "Stopped",
    "channels",
    "corridor",
    "exit_bound",
    "free_space",
    "graph",
    "mesh",
    "of_triangles",
    "wall",
    "walled_in",
    "warm",
]
