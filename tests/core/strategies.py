"""Hypothesis strategies for obstacle sets and routes of every kind."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st


@st.composite
def obstacle_sets(draw, min_n: int = 0, max_n: int = 40):
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(min_n, max_n))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["uniform", "clustered", "grid"]))
    if kind == "uniform" or n == 0:
        return rng.random((n, 2))
    if kind == "clustered":
        centres = rng.random((3, 2))
        return centres[rng.integers(0, 3, n)] + 0.05 * rng.standard_normal((n, 2))
    side = max(2, int(np.sqrt(n)))
    g = np.linspace(0.1, 0.9, side)
    return np.array([(x, y) for x in g for y in g])


@st.composite
def routes(draw):
    """Simple, self-crossing and winding routes over the unit square."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["wiggle", "random", "winding", "closed"]))
    if kind == "wiggle":
        k = draw(st.integers(2, 30))
        x = np.linspace(-0.1, 1.1, k)
        return np.c_[x, 0.5 + 0.4 * np.sin(x * rng.uniform(2, 20)) + 0.01 * rng.standard_normal(k)]
    if kind == "random":
        k = draw(st.integers(2, 15))
        return rng.uniform(-0.2, 1.2, (k, 2))
    turns = draw(st.integers(1, 3))
    k = 8 * turns + 1
    th = np.linspace(0, 2 * np.pi * turns, k)
    c = rng.uniform(0.3, 0.7, 2)
    r = rng.uniform(0.1, 0.5)
    ring = c + r * np.c_[np.cos(th), np.sin(th)] * (1 + 0.2 * rng.standard_normal((k, 1)))
    if kind == "closed":
        ring[-1] = ring[0]
        return ring
    return np.vstack([[-0.2, -0.2], ring, [1.2, 1.2]])
