"""STON: string tightening as a self-organising network.

Shortest homotopic paths, smooth paths and convex hulls by the String
Tightening Self-Organizing Neural Network of Banerjee.  Depends on numpy,
scipy and numba (the index's query is compiled: :func:`warm` compiles it).

>>> from ston_core import tighten
>>> tighten([[0, 0], [1, 1], [2, 0]], []).path.tolist()
[[0.0, 0.0], [2.0, 0.0]]
"""

from __future__ import annotations

from . import errors, reference
from ._hull import hull
from ._index import ObstacleIndex, warm
from ._results import HullResult, ProcessorCounts, TightenResult
from ._smooth import smooth
from ._tighten import tighten, tighten_many
from ._types import Schedule

__all__ = [
    "HullResult",
    "ObstacleIndex",
    "ProcessorCounts",
    "Schedule",
    "TightenResult",
    "errors",
    "hull",
    "reference",
    "smooth",
    "tighten",
    "tighten_many",
    "warm",
]

__version__ = "0.1.0"
