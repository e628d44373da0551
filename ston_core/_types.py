"""The names the core's signatures share."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

Schedule = Literal["fast", "paper"]
StopReason = Literal["converged", "max_sweeps", "deadline", "cancelled"]
Measure = Callable[[NDArray[np.float64]], float]  # the length of an (m, 2) polyline
Limit = Callable[[], bool]  # true once the run should end
Callback = Callable[[int, float, NDArray[np.float64]], None]  # (sweep, length, string)

CHECK_EVERY = 16  # processors looked at one by one between two looks at a Limit
