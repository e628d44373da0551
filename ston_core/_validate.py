"""Coercion and checking of caller arrays and options."""

from __future__ import annotations

import math
from typing import get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._types import Schedule
from .errors import InvalidShapeError, NonFiniteError, StonError, TooFewPointsError

_SCHEDULES = get_args(Schedule)


def as_points(x: ArrayLike, name: str, *, min_points: int = 0) -> NDArray[np.float64]:
    """Return ``x`` as a C-contiguous float (k, 2) array, or raise a precise error."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidShapeError(f"{name} must be an array of (x, y) pairs: {exc}") from None
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidShapeError(f"{name} must have shape (k, 2), got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        kind = "NaN" if np.isnan(arr[i, j]) else "infinite"
        raise NonFiniteError(f"{name}[{i}] is {kind} (coordinate {j})")
    if arr.shape[0] < min_points:
        raise TooFewPointsError(f"need at least {min_points} {name} points, got {arr.shape[0]}")
    return np.ascontiguousarray(arr)


def check_options(beta: float, T: float, epsilon: float, schedule: str, max_sweeps: int | None) -> None:
    """Raise :class:`StonError` naming the first option out of its range."""
    if not (math.isfinite(beta) and 0.0 < beta <= 1.0):
        raise StonError(f"beta must be in (0, 1], got {beta}")
    if not (math.isfinite(T) and T > 0):
        raise StonError(f"T must be positive, got {T}")
    if not (math.isfinite(epsilon) and epsilon > 0):
        raise StonError(f"epsilon must be positive, got {epsilon}")
    if schedule not in _SCHEDULES:
        raise StonError(f"schedule must be one of {_SCHEDULES}, got {schedule!r}")
    if max_sweeps is not None and (int(max_sweeps) != max_sweeps or max_sweeps < 0):
        raise StonError(f"max_sweeps must be a non-negative integer, got {max_sweeps}")


def extent_and_magnitude(*arrays: NDArray[np.float64]) -> tuple[float, float]:
    """The largest extent along one axis of all the points, and their largest absolute coordinate."""
    pts = np.vstack([a for a in arrays if len(a)])
    return float(np.max(pts.max(axis=0) - pts.min(axis=0))), float(np.max(np.abs(pts)))
