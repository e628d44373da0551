"""Result dataclasses returned by the public functions."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ._types import StopReason

__all__ = ["HullResult", "ProcessorCounts", "TightenResult"]


@dataclass(frozen=True)
class ProcessorCounts:
    """How many processors the string had and how that changed:
    ``final == initial + inserted - deleted``.  ``initial`` counts the string
    the sweeps start from (smooth first spreads processors along the route)."""

    initial: int
    final: int
    inserted: int
    deleted: int


@dataclass(frozen=True)
class TightenResult:
    """Outcome of :func:`ston_core.tighten` or :func:`ston_core.smooth`.

    Attributes
    ----------
    path : ndarray, shape (m, 2)
        The string; ``path[0]`` and ``path[-1]`` are the route's end points, bit for bit.
    length, input_length : float
        Euclidean length of ``path`` and of the route.
    sweeps : int
        Completed sweeps.
    converged : bool
        Whether the convergence test held (``stop_reason == "converged"``).
    stop_reason : {"converged", "max_sweeps", "deadline", "cancelled"}
    processors : ProcessorCounts
    length_history : ndarray
        Length after each sweep; entry 0 is the initial string.
    created_history, selected_history : ndarray
        Per sweep, how many processors saw an empty triangle (feature created,
        eq. 2) and how many saw obstacles (feature selected, eq. 3, or the
        extension).
    snapshots : dict of int to ndarray
        The string after each requested sweep (0 is the initial string).
    exact_length, optimality_gap, homotopy_verified
        Filled when ``verify=True`` from :mod:`ston_core.reference`;
        ``optimality_gap = length / exact_length - 1``, both lengths by the
        run's ``measure`` when one was given; None when the run's limits
        struck before verify finished.
    """

    path: NDArray[np.float64]
    length: float
    input_length: float
    sweeps: int
    converged: bool
    stop_reason: StopReason
    processors: ProcessorCounts
    length_history: NDArray[np.float64]
    created_history: NDArray[np.intp]
    selected_history: NDArray[np.intp]
    snapshots: dict[int, NDArray[np.float64]] = field(default_factory=dict)
    exact_length: float | None = None
    optimality_gap: float | None = None
    homotopy_verified: bool | None = None


@dataclass(frozen=True)
class HullResult:
    """Outcome of :func:`ston_core.hull`.

    Attributes
    ----------
    vertices : ndarray, shape (h, 2)
        Convex hull vertices, counter-clockwise, first vertex not repeated,
        with no collinear or interior points.
    indices : ndarray, shape (h,)
        Where each vertex is in the input (its first occurrence), as
        ``scipy.spatial.ConvexHull.vertices``.
    area, perimeter : float
        Of the hull polygon, in the input's units (a plane's).
    sweeps, converged, stop_reason, processors
        As in :class:`TightenResult`.
    length_history : ndarray
        Perimeter of the band after each sweep.
    snapshots : dict of int to ndarray
        The band after each requested sweep.
    band : ndarray, shape (k, 2)
        The band's processors as they stand, counter-clockwise.  When the run
        stops before converging (a deadline, say) this polygon still encloses
        every point, and is the answer an anytime caller can use.
    """

    vertices: NDArray[np.float64]
    indices: NDArray[np.intp]
    area: float
    perimeter: float
    sweeps: int
    converged: bool
    stop_reason: StopReason
    processors: ProcessorCounts
    length_history: NDArray[np.float64]
    snapshots: dict[int, NDArray[np.float64]] = field(default_factory=dict)
    band: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
