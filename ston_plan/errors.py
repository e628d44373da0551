"""The planner's errors: types with fields, for the caller to word in its own terms."""

from __future__ import annotations


class PlanError(Exception):
    """Any error of the planner."""


class OffMesh(PlanError):
    """An end of the search lies in no triangle of the mesh (inside an obstacle, or beyond the mesh).

    ``end`` is ``"start"`` or ``"goal"``."""

    def __init__(self, end: str) -> None:
        super().__init__(f"the {end} lies in no triangle of the mesh")
        self.end = end


class Stopped(PlanError):
    """``stop()`` said to stop (a deadline passed, a client left) before the work was done."""
