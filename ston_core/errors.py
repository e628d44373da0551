"""Exceptions raised by :mod:`ston_core` for input it cannot honour.

Input errors derive from :class:`StonError`, itself a :class:`ValueError`, so
callers may catch either.  Messages name the offending array and index.

A failure of the engine itself on input it should handle (a walk of the exact
reference that does not terminate) is an :class:`EngineError`, a
:class:`RuntimeError`: a bug to report, not something the caller can fix.
"""

from __future__ import annotations

__all__ = [
    "ClearanceError",
    "DegenerateInputError",
    "EngineError",
    "InvalidShapeError",
    "NonFiniteError",
    "ReferenceError_",
    "ReferenceFailure",
    "RouteTouchesObstacleError",
    "StonError",
    "TooFewPointsError",
]


class StonError(ValueError):
    """Base class of every input error raised by ston_core."""


class InvalidShapeError(StonError):
    """An array does not have the shape (k, 2)."""


class NonFiniteError(StonError):
    """An array holds NaN or an infinity."""


class TooFewPointsError(StonError):
    """Fewer points than the operation needs."""


class DegenerateInputError(StonError):
    """The input has no well-defined answer (for example collinear hull points)."""


class RouteTouchesObstacleError(StonError):
    """The route passes exactly through an obstacle, so its homotopy class is undefined."""

    def __init__(self, message: str, obstacle_index: int, segment_index: int) -> None:
        super().__init__(message)
        self.obstacle_index = obstacle_index
        self.segment_index = segment_index


class ClearanceError(StonError):
    """The route already comes closer to an obstacle than the requested clearance."""

    def __init__(self, message: str, obstacle_index: int) -> None:
        super().__init__(message)
        self.obstacle_index = obstacle_index


class ReferenceError_(StonError):
    """The exact reference was given input it cannot take (an end point on an obstacle)."""


class EngineError(RuntimeError):
    """The engine failed on input it should have handled."""


class ReferenceFailure(EngineError):
    """The exact reference lost its way: its walk did not terminate or left the triangulation."""
