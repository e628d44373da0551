"""Invalid polygons mended within a budget, for a request or for a whole layer import.

GEOS's ``make_valid`` grows far faster than the self-crossings it must node
(the default "linework" method took 22 s on a 151-point star; "structure",
used here, 0.14 s), and it cannot be interrupted.  So its input is bounded
first: each polygon by its vertices and crossings, and all the polygons of a
request, or of an import, by the crossings they hold together.  A client
that hangs up stops the repairs at the next polygon.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import shapely
from shapely.strtree import STRtree

from ..problems import CANCELLED, invalid

MAX_VERTICES = 10_000  # of one invalid polygon
MAX_CROSSINGS = 1000  # in one invalid polygon; a real footprint that is invalid crosses itself a few times
REQUEST_CROSSINGS = 2000  # in all the invalid polygons of one request
IMPORT_CROSSINGS = 50_000  # in all the invalid polygons of one layer import


def crossings(poly: Any, stop_at: int) -> int:
    """How many pairs of ring edges cross, counting no further than ``stop_at``."""
    parts = shapely.get_parts(poly)
    rings = shapely.get_rings(parts[shapely.get_type_id(parts) == 3])
    lines = parts[np.isin(shapely.get_type_id(parts), [1, 2])]
    pts = [shapely.get_coordinates(r) for r in (*rings, *lines)]
    pieces = [shapely.linestrings(np.stack([p[:-1], p[1:]], axis=1)) for p in pts if len(p) > 1]
    if not pieces:
        return 0
    segs = np.concatenate(pieces)
    tree = STRtree(segs)
    found = 0
    for start in range(0, len(segs), 64):  # in chunks, so a star stops early
        found += len(tree.query(segs[start : start + 64], predicate="crosses")[0])
        if found // 2 > stop_at:
            break
    return found // 2


class Budget:
    """The repairs one request (or one import) may still make.

    ``mend(poly, name, pointer)`` returns the repaired polygon, or raises 422
    at ``pointer`` when the polygon, or the total so far, is over the bound;
    ``stop()`` (the client hung up) ends the work with 499."""

    def __init__(self, total_crossings: int, stop: Callable[[], bool] | None = None) -> None:
        self.left = total_crossings
        self.total = total_crossings
        self.stop = stop

    def mend(self, poly: Any, name: str, pointer: str) -> Any:
        if self.stop is not None and self.stop():
            raise CANCELLED
        n = int(shapely.get_num_coordinates(poly))
        if n > MAX_VERTICES:
            raise invalid(
                pointer,
                f"{name} is an invalid polygon of {n} vertices; the service repairs invalid polygons of at "
                f"most {MAX_VERTICES}: repair it before sending",
                "Polygon too complex to repair",
            )
        k = crossings(poly, min(MAX_CROSSINGS, self.left))
        if k > MAX_CROSSINGS:
            raise invalid(
                pointer,
                f"{name} crosses itself more than {MAX_CROSSINGS} times; the service repairs polygons with "
                "fewer self-intersections: repair it before sending",
                "Polygon too complex to repair",
            )
        if k > self.left:
            raise invalid(
                pointer,
                f"repairing {name} would take the repairs of this request past {self.total} self-crossings "
                "in all; repair the polygons before sending",
                "Too many polygons to repair",
            )
        self.left -= k
        return shapely.make_valid(poly, method="structure")
