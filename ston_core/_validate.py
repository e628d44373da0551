"""Coercion and checking of caller arrays."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InvalidShapeError, NonFiniteError, TooFewPointsError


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
