"""hull() against scipy's Qhull on the sets the issue names."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from ston_core import hull
from ston_core._predicates import orient
from ston_core.errors import DegenerateInputError, NonFiniteError, TooFewPointsError


def _qhull_vertices(points):
    """Strict hull vertices: Qhull with collinear points dropped exactly."""
    u = np.unique(np.asarray(points, float), axis=0)
    h = ConvexHull(u)
    ring = u[h.vertices]
    keep = orient(np.roll(ring, 1, axis=0), ring, np.roll(ring, -1, axis=0)) != 0
    return ring[keep]


def _as_set(v):
    return {tuple(p) for p in np.asarray(v).tolist()}


def _check(points):
    h = hull(points)
    v = h.vertices
    assert _as_set(v) == _as_set(_qhull_vertices(points))
    assert len(_as_set(v)) == len(v), "a vertex repeats"
    turns = orient(np.roll(v, 1, axis=0), v, np.roll(v, -1, axis=0))
    assert np.all(turns > 0), "not strictly convex and counter-clockwise"
    assert not np.array_equal(v[0], v[-1])
    assert h.converged and h.stop_reason == "converged"
    assert np.all(np.diff(h.length_history) <= 1e-12 * h.length_history[0])
    return h


@given(st.integers(0, 2**32 - 1), st.integers(3, 400), st.sampled_from(["uniform", "gauss", "disc"]))
def test_random_sets_match_qhull(seed, n, kind):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        p = rng.random((n, 2))
    elif kind == "gauss":
        p = rng.standard_normal((n, 2)) * [3.0, 0.5]
    else:
        r, t = np.sqrt(rng.random(n)), rng.random(n) * 2 * np.pi
        p = np.c_[r * np.cos(t), r * np.sin(t)]
    if len(np.unique(p, axis=0)) >= 3:
        _check(p)


def test_duplicate_heavy():
    rng = np.random.default_rng(1)
    base = rng.random((7, 2))
    p = base[rng.integers(0, 7, 5000)]
    _check(p)


def test_collinear_edges():
    t = np.linspace(0, 1, 11)
    square = np.vstack([np.c_[t, 0 * t], np.c_[1 + 0 * t, t], np.c_[t, 1 + 0 * t], np.c_[0 * t, t]])
    h = _check(np.vstack([square, [[0.5, 0.5], [0.2, 0.7]]]))
    assert _as_set(h.vertices) == {(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)}


def test_all_points_on_a_circle():
    t = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    p = np.c_[np.cos(t), np.sin(t)] * 1e3 + [5e5, 4e6]
    h = _check(p)
    assert len(h.vertices) == len(_qhull_vertices(p))


def test_twenty_by_twenty_grid():
    g = np.arange(20.0)
    p = np.array([(x, y) for x in g for y in g])
    h = _check(p)
    assert h.vertices.tolist() == [[0.0, 0.0], [19.0, 0.0], [19.0, 19.0], [0.0, 19.0]]


def test_triangle_and_snapshots():
    h = hull([[0, 0], [4, 0], [0, 3], [1, 1]], snapshots=[1])
    assert _as_set(h.vertices) == {(0.0, 0.0), (4.0, 0.0), (0.0, 3.0)}
    assert 1 in h.snapshots and h.snapshots[1].shape[1] == 2


@pytest.mark.parametrize(
    ("points", "exc", "message"),
    [
        ([[0, 0], [1, 1]], TooFewPointsError, "need at least 3 distinct hull points, got 2"),
        ([[0, 0], [1, 1], [1, 1], [0, 0]], TooFewPointsError, "got 2"),
        ([[0, 0], [1, 1], [2, 2], [3, 3]], DegenerateInputError, "collinear"),
        ([[0, 0], [1, np.nan], [2, 0]], NonFiniteError, r"points\[1\] is NaN"),
    ],
)
def test_bad_hull_input(points, exc, message):
    with pytest.raises(exc, match=message):
        hull(points)


def test_measure_closes_the_band():
    pts = np.random.default_rng(8).random((200, 2))
    plain = hull(pts)
    doubled = hull(pts, measure=lambda p: 2.0 * float(np.sum(np.hypot(*np.diff(p, axis=0).T))))
    assert doubled.length_history[-1] == pytest.approx(2 * plain.length_history[-1], rel=1e-12)


def test_indices_area_and_perimeter_agree_with_qhull():
    pts = np.vstack([np.random.default_rng(9).random((500, 2)), [[0.5, 0.5]] * 3])
    h = hull(pts)
    q = ConvexHull(pts)
    assert set(h.indices.tolist()) == set(q.vertices.tolist())
    assert np.array_equal(pts[h.indices], h.vertices)
    assert h.area == pytest.approx(q.volume, rel=1e-12)
    assert h.perimeter == pytest.approx(q.area, rel=1e-12)
