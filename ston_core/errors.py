"""Exceptions raised by :mod:`ston_core` for input it cannot honour.

Every class derives from :class:`StonError`, itself a :class:`ValueError`, so
callers may catch either.  Messages name the offending array and index.
"""

from __future__ import annotations

__all__ = [
    "ClearanceError",
    "DegenerateInputError",
    "InvalidShapeError",
    "NonFiniteError",
    "ReferenceError_",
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
    """The exact reference could not triangulate the obstacles."""
