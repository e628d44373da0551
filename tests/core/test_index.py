"""The grid index answers triangle queries exactly like a brute-force scan."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ston_core import ObstacleIndex, _index
from ston_core._predicates import in_closed_triangle

BRUTE_DEFAULT = _index._BRUTE_PAIRS


def _brute(points, a, b, c):
    pairs = []
    for t in range(len(a)):
        k = len(points)
        rows = [np.repeat(v[t : t + 1], k, 0) for v in (a, b, c)]
        inside = in_closed_triangle(*rows, points)
        pairs += [(t, int(i)) for i in np.nonzero(inside)[0]]
    return sorted(pairs)


@pytest.mark.parametrize("path", ["grid", "all_pairs"])
@given(st.integers(0, 2**32 - 1), st.integers(1, 300), st.sampled_from(["uniform", "clustered", "lattice"]))
def test_query_matches_brute_force(path, seed, n, kind):
    # Both query paths: the grid, and the all-pairs pass for tiny queries.
    _index._BRUTE_PAIRS = 0 if path == "grid" else 10**9
    try:
        _check_query(seed, n, kind)
    finally:
        _index._BRUTE_PAIRS = BRUTE_DEFAULT


def _check_query(seed, n, kind):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        pts = rng.random((n, 2))
    elif kind == "clustered":
        pts = 0.5 + 0.01 * rng.standard_normal((n, 2))
    else:  # obstacles exactly on triangle edges and vertices
        pts = rng.integers(0, 5, (n, 2)) / 4.0
    idx = ObstacleIndex(pts)
    t = 40
    a = rng.integers(0, 5, (t, 2)) / 4.0
    b = rng.random((t, 2)) * 1.2 - 0.1
    c = np.where(rng.random((t, 1)) < 0.2, a, rng.integers(0, 5, (t, 2)) / 4.0)  # some degenerate
    tri, obs = idx.query_triangles(a, b, c)
    assert sorted(zip(tri.tolist(), obs.tolist(), strict=True)) == _brute(idx.points, a, b, c)
    assert np.all(np.diff(tri) >= 0)


def test_duplicates_are_merged_and_traced_back():
    idx = ObstacleIndex([[0, 0], [1, 1], [0, 0], [1, 1], [2, 2]])
    assert len(idx) == 3
    assert sorted(idx.points.tolist()) == [[0, 0], [1, 1], [2, 2]]
    for i, p in enumerate(idx.points):
        assert [[0, 0], [1, 1], [0, 0], [1, 1], [2, 2]][idx.original_index[i]] == p.tolist()


def test_empty_and_single_point_index():
    a = np.array([[0.0, 0.0]])
    b = np.array([[1.0, 0.0]])
    c = np.array([[0.0, 1.0]])
    assert len(ObstacleIndex(np.zeros((0, 2))).query_triangles(a, b, c)[0]) == 0
    tri, obs = ObstacleIndex([[0.2, 0.2]]).query_triangles(a, b, c)
    assert tri.tolist() == [0] and obs.tolist() == [0]


@pytest.mark.parametrize("path", ["grid", "all_pairs"])
@given(st.integers(0, 2**32 - 1), st.integers(1, 300), st.sampled_from(["lattice", "near edges"]))
def test_the_compiled_query_is_the_numpy_query_pair_for_pair_in_order(path, seed, n, kind):
    """The compiled query leaves to the exact predicate only what its filter cannot decide: the
    pairs it answers, and their order, are the numpy query's, for obstacles on the triangles'
    vertices and edges and within a few ulps of their lines, and for flat triangles."""
    rng = np.random.default_rng(seed)
    t = 40
    a = rng.integers(0, 5, (t, 2)) / 4.0
    b = rng.random((t, 2)) * 1.2 - 0.1
    c = np.where(rng.random((t, 1)) < 0.2, a, rng.integers(0, 5, (t, 2)) / 4.0)  # some flat
    if kind == "lattice":
        pts = rng.integers(0, 5, (n, 2)) / 4.0
    else:  # on the triangles' sides, nudged by up to 4 ulps
        k = rng.integers(0, t, n)
        u = rng.random((n, 1))
        pts = a[k] + u * (b[k] - a[k])
        pts = pts + rng.integers(-4, 5, (n, 2)) * np.spacing(pts)
    idx = ObstacleIndex(pts)
    _index._BRUTE_PAIRS = 0 if path == "grid" else 10**9
    try:
        got, want = idx.query_triangles(a, b, c), idx.query_triangles_numpy(a, b, c)
    finally:
        _index._BRUTE_PAIRS = BRUTE_DEFAULT
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    assert got[0].dtype == want[0].dtype == np.intp


def test_warming_compiles_the_query_a_request_makes():
    """After :func:`ston_core.warm`, a query of either kind finds its kernel compiled for the very
    types it passes: no request compiles it again."""
    import ston_core
    from ston_core import _compiled

    ston_core.warm()
    compiled = list(_compiled.query.signatures)
    assert compiled
    rng = np.random.default_rng(3)
    idx = ObstacleIndex(rng.random((500, 2)))
    a, b, c = rng.random((3, 60, 2))
    for brute in (0, 10**9):
        _index._BRUTE_PAIRS = brute
        try:
            idx.query_triangles(a, b, c)
        finally:
            _index._BRUTE_PAIRS = BRUTE_DEFAULT
    assert list(_compiled.query.signatures) == compiled
