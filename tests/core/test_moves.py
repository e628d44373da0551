"""The processor moves on their own: replace, pull and retire, each with its guarantee.

A move may only sweep the processor's own closed triangle (a, b, c), must keep
every obstacle in it on the far side of the new string, and must not lengthen
a-b-c (Theorems 1 and 2).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from ston_core import ObstacleIndex
from ston_core._moves import pull, replace
from ston_core._predicates import in_closed_triangle, orient
from ston_core._sweep import SweepState, _half_sweep

A, B, C = np.array([0.0, 0.0]), np.array([1.0, 2.0]), np.array([2.0, 0.0])


def _length(*pts):
    return sum(math.dist(pts[i], pts[i + 1]) for i in range(len(pts) - 1))


def test_replace_wraps_the_facing_arc_and_shortens():
    S = np.array([[0.5, 0.8], [1.0, 1.0], [1.5, 0.8], [1.0, 0.3]])
    new, holds = replace(A, B, C, S, np.arange(4), 1e-9)
    # The arc of conv({a, c} | S) facing b runs through the first three; (1.0, 0.3) is behind it.
    assert holds.tolist() == [0, 1, 2]
    assert _length(A, *new, C) <= _length(A, B, C)
    assert np.all(
        in_closed_triangle(
            np.repeat(A[None], len(new), 0),
            np.repeat(B[None], len(new), 0),
            np.repeat(C[None], len(new), 0),
            new,
        )
    )
    # Each new processor sits just outside its obstacle.
    assert np.max(np.hypot(*(new - S[holds]).T)) < 1e-8
    chain = np.vstack([A, new, C])
    for p in S:  # no obstacle is crossed: each is below (on the far side of) the new chain
        assert all(
            orient(chain[i][None], chain[i + 1][None], p[None])[0] < 0
            for i in range(len(chain) - 1)
            if min(chain[i][0], chain[i + 1][0]) <= p[0] <= max(chain[i][0], chain[i + 1][0])
        )


def test_replace_keeps_b_when_the_triangle_is_flat():
    assert replace(A, np.array([1.0, 0.0]), C, np.array([[0.5, 0.0]]), np.arange(1), 1e-9) is None


def test_pull_moves_toward_the_single_obstacle_by_alpha():
    p = np.array([1.0, 0.5])
    new, holds = pull(A, B, C, p, 7, 0.25, 1e-9)
    assert holds.tolist() == [-1]  # moved freely, not yet holding the obstacle
    assert np.allclose(new[0], B + 0.25 * (p - B))
    assert _length(A, new[0], C) <= _length(A, B, C)
    assert orient(A[None], new, p[None])[0] == orient(A[None], B[None], p[None])[0]


def test_pull_with_alpha_one_stops_at_the_standoff():
    p = np.array([1.0, 0.5])
    new, holds = pull(A, B, C, p, 7, 1.0, 1e-6)
    assert holds.tolist() == [7]
    d = math.dist(new[0], p)
    assert 0 < d <= 1e-6 * 1.01
    # Still on b's side: the obstacle stays inside the string's bend.
    assert orient(A[None], new, C[None])[0] == orient(A[None], B[None], C[None])[0]


@pytest.mark.parametrize("fast", [True, False])
def test_an_empty_triangle_retires_its_processor_or_takes_the_midpoint(fast):
    pts = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, 1.0], [4.0, 0.0]])
    state = SweepState(points=pts.copy(), holds=np.full(5, -1, dtype=np.intp), closed=False)
    index = ObstacleIndex(np.array([[10.0, 10.0]]))
    out = _half_sweep(state, np.array([1, 3]), index, fast=fast, alpha=0.01, standoff=1e-9, min_k=2)
    assert out.created == 2 and not out.cut
    if fast:
        assert out.deleted == 2 and out.counts.tolist() == [1, 0, 1, 0, 1]
        assert state.points.tolist() == [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]
    else:
        assert out.deleted == 0 and out.counts is None
        assert state.points[[1, 3]].tolist() == [[1.0, 0.0], [3.0, 0.0]]  # the neighbours' midpoints


def test_a_pass_stops_when_its_limit_strikes():
    rng = np.random.default_rng(1)
    obs = rng.random((4000, 2))  # a dozen in each triangle: arcs of several obstacles, placed one by one
    k = 200
    pts = np.c_[np.linspace(-0.1, 1.1, k), 0.5 + 0.45 * np.sin(np.arange(k))]
    state = SweepState(points=pts.copy(), holds=np.full(k, -1, dtype=np.intp), closed=False)
    calls = []
    out = _half_sweep(
        state,
        np.arange(1, k - 1, 2),
        ObstacleIndex(obs),
        fast=True,
        alpha=0.01,
        standoff=1e-9,
        min_k=2,
        expired=lambda: calls.append(1) is None,
    )
    assert out.cut and calls  # it looked at the limit and stopped early
    assert out.selected < len(np.arange(1, k - 1, 2))


def test_processor_counts_add_up_in_every_mode():
    import ston_core

    rng = np.random.default_rng(4)
    obstacles = rng.random((300, 2))
    route = np.c_[np.linspace(0, 1, 40), 0.5 + 0.3 * np.sin(np.linspace(0, 12, 40))]
    for r in (
        ston_core.tighten(route, obstacles),
        ston_core.tighten(route, obstacles, schedule="paper", max_sweeps=200),
        ston_core.smooth(route, obstacles, max_sweeps=200),
    ):
        p = r.processors
        assert p.final == p.initial + p.inserted - p.deleted, p
    h = ston_core.hull(rng.random((500, 2)))
    p = h.processors
    assert p.final == p.initial + p.inserted - p.deleted, p


def _arc_by_full_hull(a, c, S, side):
    """The facing arc from the hull of every point: what the culls must not change."""
    from ston_core._geometry import monotone_chain

    P = np.vstack([a[None], c[None], S])
    H = monotone_chain(P)
    ia, n = H.index(0), len(H)
    step = -1 if side > 0 else 1
    arc, i = [], ia
    while True:
        i = (i + step) % n
        if H[i] == 1:
            return P[arc]
        arc.append(H[i])


@given(st.integers(0, 2**32 - 1), st.integers(2, 140), st.sampled_from(["inside", "edges", "grid"]))
def test_the_facing_arc_is_that_of_the_whole_hull(seed, n, kind):
    # Sizes on both sides of the two culls (the scalar one from 9 points, the
    # Akl-Toussaint one from 64), with points on the edges and repeated.
    from ston_core._moves import facing_arc

    rng = np.random.default_rng(seed)
    a, b, c = rng.standard_normal((3, 2))
    side = int(orient(a[None], c[None], b[None])[0])
    assume(side != 0)
    w = rng.dirichlet([1, 1, 1], n)
    if kind == "edges":
        w[rng.random(n) < 0.5, rng.integers(0, 3)] = 0.0
        w /= w.sum(axis=1, keepdims=True)
    S = w @ np.vstack([a, b, c])
    if kind == "grid":
        S = np.round(S * 4) / 4
    S = S[np.all(in_closed_triangle(*(np.repeat(p[None], len(S), 0) for p in (a, b, c)), S)[:, None], axis=1)]
    assume(len(S) >= 2)
    got = S[facing_arc(a, b, c, S, side)]
    assert got.tolist() == _arc_by_full_hull(a, c, S, side).tolist()


@given(st.integers(0, 2**32 - 1), st.sampled_from(["apex", "any", "grid"]))
def test_the_batched_moves_agree_with_replace(seed, kind):
    # Rows whose facing arc is one apex (the settled string's usual case) and
    # rows of any arc: what the batched moves settle, replace settles the same way.
    from ston_core._vectorised import around_apex, replace_each

    rng = np.random.default_rng(seed)
    n = 40
    a, b, c = (rng.standard_normal((n, 2)) for _ in range(3))
    counts = rng.integers(1, 12, n)
    tri = np.repeat(np.arange(n), counts)
    w = rng.dirichlet([1, 1, 1], len(tri))
    if kind == "apex":
        # The first obstacle of a row is its apex, the others lie in (a, apex, c).
        first = np.searchsorted(tri, np.arange(n))
        wa = w[first]
        apex = (wa[:, :1] * a + wa[:, 1:2] * b + wa[:, 2:] * c)[tri]
        S = w[:, :1] * a[tri] + w[:, 1:2] * apex + w[:, 2:] * c[tri]
        S[first] = apex[first]
    else:
        S = w[:, :1] * a[tri] + w[:, 1:2] * b[tri] + w[:, 2:] * c[tri]
    if kind == "grid":  # obstacles on the triangles' edges and corners, and repeated
        S = np.round(S * 2) / 2
        a, b, c = np.round(a * 2) / 2, np.round(b * 2) / 2, np.round(c * 2) / 2
    inside = in_closed_triangle(a[tri], b[tri], c[tri], S)
    rows = np.unique(tri[inside])
    assume(len(rows) > 0)
    keep = inside & np.isin(tri, rows)
    S, tri = S[keep], np.searchsorted(rows, tri[keep])
    a, b, c = a[rows], b[rows], c[rows]
    ids = np.arange(len(S))
    decided, moves, q, apex, maybe = around_apex(a, b, c, tri, S, 1e-6)
    if kind == "apex":
        assert decided.mean() > 0.5  # most of them are settled here
    settled = replace_each(a, b, c, tri, S, ids, 1e-6, maybe=maybe)
    if kind == "any":
        assert len(settled) > 0.5 * len(a)
    for j in range(len(a)):
        mine = np.nonzero(tri == j)[0]
        got = replace(a[j], b[j], c[j], S[mine], mine, 1e-6)
        if j in settled:  # the same processors at the same obstacles
            if got is None or settled[j] is None:
                assert got is None and settled[j] is None
            else:
                assert np.allclose(settled[j][0], got[0], rtol=0, atol=1e-12)
                assert S[settled[j][1]].tolist() == S[got[1]].tolist()
        if not decided[j]:
            continue
        if not moves[j]:
            assert got is None
            continue
        assert got is not None and len(got[0]) == 1
        assert np.allclose(got[0][0], q[j], rtol=0, atol=1e-12)
        assert S[got[1][0]].tolist() == S[apex[j]].tolist()
        # Its own guarantees: in the triangle, no longer, and the apex kept on b's side.
        assert in_closed_triangle(a[j][None], b[j][None], c[j][None], q[j][None])[0]
        assert _length(a[j], q[j], c[j]) <= _length(a[j], b[j], c[j])
        side = orient(a[j][None], c[j][None], b[j][None])[0]
        assert orient(a[j][None], c[j][None], S[apex[j]][None])[0] == side
        assert orient(a[j][None], q[j][None], c[j][None])[0] == orient(a[j][None], b[j][None], c[j][None])[0]


def test_a_barely_convex_vertex_is_dropped_in_a_batch_as_alone():
    # The middle obstacle is a hull vertex by 1e-12; its processor lands
    # below the chord of its neighbours, its triangle is empty, and the next
    # sweep would retire it: both forms drop it at once.
    from ston_core._vectorised import replace_each

    a, b, c = np.array([0.0, 0.0]), np.array([1.0, 2.0]), np.array([2.0, 0.0])
    S = np.array([[0.5, 0.5], [1.0, 0.5 + 1e-12], [1.5, 0.5]])
    alone = replace(a, b, c, S, np.arange(3), 1e-6)
    batch = replace_each(a[None], b[None], c[None], np.zeros(3, dtype=np.intp), S, np.arange(3), 1e-6)
    assert alone is not None and alone[1].tolist() == [0, 2]
    assert batch[0] is not None and batch[0][1].tolist() == [0, 2]
    assert batch[0][0].tolist() == alone[0].tolist()
