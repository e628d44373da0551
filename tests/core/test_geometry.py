"""The hull helpers the moves and the band stand on: exact, and the cull drops no hull vertex."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ston_core._geometry import cull_interior, monotone_chain, polyline_length
from ston_core._predicates import orient


@st.composite
def point_sets(draw):
    """Random, rounded to a grid (many collinear and repeated points), or thin slivers."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(3, 300))
    kind = draw(st.sampled_from(["random", "grid", "sliver"]))
    p = rng.standard_normal((n, 2))
    if kind == "grid":
        p = np.round(p * 3) / 3
    elif kind == "sliver":
        p[:, 1] *= 1e-9
    return p


def _strictly_convex_ccw(P: np.ndarray) -> bool:
    turns = orient(np.roll(P, 1, axis=0), P, np.roll(P, -1, axis=0))
    return bool(np.all(turns > 0))


@given(point_sets())
def test_monotone_chain_is_the_strictly_convex_hull(pts):
    hull = monotone_chain(pts)
    H = pts[hull]
    if len(hull) >= 3:
        assert _strictly_convex_ccw(H)
        # Every point is inside or on the hull: never right of a hull edge.
        for i in range(len(H)):
            o = orient(
                np.repeat(H[i][None], len(pts), 0), np.repeat(H[(i + 1) % len(H)][None], len(pts), 0), pts
            )
            assert np.all(o >= 0)


@given(point_sets(), st.sampled_from([8, 16]))
def test_the_cull_keeps_every_hull_vertex(pts, directions):
    kept = cull_interior(pts, directions=directions, below=0)
    whole = {tuple(p) for p in pts[monotone_chain(pts)].tolist()}
    culled = {tuple(p) for p in pts[kept][monotone_chain(pts[kept])].tolist()} if len(kept) else set()
    assert whole == culled


def test_the_cull_drops_the_interior():
    rng = np.random.default_rng(0)
    pts = np.vstack([rng.random((1000, 2)) * 0.5 + 0.25, [[0, 0], [1, 0], [1, 1], [0, 1]]])
    kept = cull_interior(pts)
    assert set(kept.tolist()) == {1000, 1001, 1002, 1003}


def test_polyline_length_short_and_long_agree():
    rng = np.random.default_rng(1)
    for k in (2, 5, 8, 9, 40):
        p = rng.random((k, 2))
        d = np.hypot(*np.diff(p, axis=0).T).sum()
        assert abs(polyline_length(p) - d) < 1e-12
        assert abs(polyline_length(p, closed=True) - d - np.hypot(*(p[0] - p[-1]))) < 1e-12
    assert polyline_length(np.zeros((1, 2))) == 0.0
