"""The exact orientation predicate against rational arithmetic, near lines where floats fail."""

from fractions import Fraction

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ston_core._predicates import _CHUNK, in_closed_triangle, orient, orients


def _exact(a, b, c):
    ax, ay, bx, by, cx, cy = (Fraction(float(v)) for v in (*a, *b, *c))
    d = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    return (d > 0) - (d < 0)


def _near_line(seed, n=2000, ulps=128):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1e3, 1e3, (n, 2))
    b = rng.uniform(-1e3, 1e3, (n, 2))
    t = rng.random((n, 1))
    c = a + t * (b - a)
    steps = rng.integers(-ulps, ulps + 1, (n, 2))
    for _ in range(2):  # nudge each coordinate by up to `ulps` ulps
        c = c + steps * np.spacing(c)
        steps = steps * 0
    return a, b, c


@given(st.integers(0, 2**32 - 1))
def test_orient_matches_rationals_near_lines(seed):
    a, b, c = _near_line(seed, n=300)
    got = orient(a, b, c)
    want = np.array([_exact(a[i], b[i], c[i]) for i in range(len(a))])
    assert np.array_equal(got, want)


def test_long_arrays_are_decided_in_chunks_as_a_whole_and_several_triples_as_one():
    a, b, c = _near_line(7, n=2 * _CHUNK + 7)
    want = np.array([_exact(a[i], b[i], c[i]) for i in range(len(a))])
    assert np.array_equal(orient(a, b, c), want)
    assert np.array_equal(orient(a[:1], b[:1], c), [_exact(a[0], b[0], p) for p in c])  # broadcast
    short, long_ = (a[:50], b[:50], c[:50]), (a, b, c)
    for triples in ((short, short[::-1]), (short, long_)):  # stacked, and one by one
        got = orients(*triples)
        assert [g.tolist() for g in got] == [orient(*t).tolist() for t in triples]


def test_naive_cross_products_misjudge_points_near_a_line():
    # Why the exact predicate exists: a 256 x 256 grid of points one ulp apart
    # around (0.5, 0.5), against the line y = x through (12, 12) and (24, 24).
    u = 2.0**-53
    i, j = np.meshgrid(np.arange(256), np.arange(256))
    c = np.c_[0.5 + i.ravel() * u, 0.5 + j.ravel() * u]
    a, b = np.full_like(c, 12.0), np.full_like(c, 24.0)
    want = np.sign(c[:, 1] - c[:, 0]).astype(np.int8)  # exact for y = x
    naive = np.sign((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    assert np.mean(naive != want) > 0.05  # about 9% are misjudged
    assert np.array_equal(orient(a, b, c), want)


def test_in_closed_triangle_edges_vertices_and_degenerate():
    a, b, c = np.array([[0.0, 0.0]]), np.array([[2.0, 0.0]]), np.array([[0.0, 2.0]])
    pts = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0], [1.0, 1.0 + 2**-50], [0.5, 0.5]])
    k = len(pts)
    got = in_closed_triangle(np.repeat(a, k, 0), np.repeat(b, k, 0), np.repeat(c, k, 0), pts)
    assert got.tolist() == [True, True, True, False, True]
    # A degenerate triangle is the segment spanning its vertices.
    a2, b2, c2 = np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]]), np.array([[3.0, 3.0]])
    pts2 = np.array([[2.0, 2.0], [4.0, 4.0], [2.0, 2.0 + 2**-51]])
    k = len(pts2)
    got2 = in_closed_triangle(np.repeat(a2, k, 0), np.repeat(b2, k, 0), np.repeat(c2, k, 0), pts2)
    assert got2.tolist() == [True, False, False]


def test_scalar_triangle_test_agrees_with_the_vectorised_one_flat_triangles_included():
    from ston_core._moves import _any_in_triangle

    rng = np.random.default_rng(12)
    for _ in range(300):
        a, b = rng.integers(-3, 4, (2, 2)).astype(float)
        # Flat half the time: c on the line a-b.
        c = a + rng.integers(-2, 3) * (b - a) if rng.random() < 0.5 else rng.integers(-3, 4, 2).astype(float)
        S = rng.integers(-3, 4, (int(rng.integers(1, 6)), 2)).astype(float)
        k = len(S)
        want = in_closed_triangle(
            np.repeat(a[None], k, 0), np.repeat(b[None], k, 0), np.repeat(c[None], k, 0), S
        )
        assert _any_in_triangle(a, b, c, S) == bool(want.any())
