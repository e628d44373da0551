"""The compiled search is the Python search: the same prefixes, the same channels, the same lengths;
and a mesh's grid finds the triangle that the brute-force test finds."""

from __future__ import annotations

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

import ston_plan
from ston_plan import _search
from tests.service import _polygons


def _case(seed: int) -> tuple[ston_plan.Mesh, np.ndarray, np.ndarray]:
    """A random city of every kind of block (courtyards, shared walls, squares touching at a
    corner) and two street points, jittered."""
    rng = np.random.default_rng(seed)
    nx, ny = 4, 3
    c = _polygons.city(rng, nx, ny)
    x0, y0 = _polygons.block_origin(0, 0)
    box = shapely.box(x0 - _polygons.STREET, y0 - _polygons.STREET, *_polygons.block_origin(nx, ny))
    m = ston_plan.mesh(ston_plan.free_space(box, c.polygons))
    ends = [
        _polygons.street_point(int(rng.integers(0, nx + 1)), int(rng.integers(0, ny + 1))) for _ in range(2)
    ]
    return m, ends[0] + rng.uniform(-1.5, 1.5, 2), ends[1] + rng.uniform(-1.5, 1.5, 2)


def _same(a: ston_plan.Search, b: ston_plan.Search) -> None:
    assert [c.triangles for c in a.found] == [c.triangles for c in b.found]
    assert [c.length for c in a.found] == [c.length for c in b.found]
    for ca, cb in zip(a.found, b.found, strict=True):
        assert np.array_equal(ca.path, cb.path) and np.array_equal(ca.guide, cb.guide)
    assert (a.expanded, a.complete, a.exhausted, a.stopped) == (
        b.expanded,
        b.complete,
        b.exhausted,
        b.stopped,
    )
    assert a.shared == b.shared


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 3), st.booleans())
def test_the_compiled_search_is_the_python_search(seed, k, prune):
    m, s, g = _case(seed)
    try:
        want = _search.channels_python(m, s, g, k, prune=prune)
    except ston_plan.OffMesh as e:  # an end jittered into a footprint: the same error, the same end
        try:
            _search.by_channels(m, s, g, k, prune=prune)
        except ston_plan.OffMesh as f:
            assert f.end == e.end
            return
        raise AssertionError("the compiled search took an end the Python search refused") from None
    _same(_search.by_channels(m, s, g, k, prune=prune), want)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40))
def test_a_budget_ends_both_searches_at_the_same_prefix(seed, budget):
    m, s, g = _case(seed)
    if m.locate(s) is None or m.locate(g) is None:
        return
    _same(_search.by_channels(m, s, g, 3, budget=budget), _search.channels_python(m, s, g, 3, budget=budget))


def test_the_compiled_search_grows_its_arrays_as_it_goes():
    """A search of more prefixes than it starts with room for (1024 nodes) grows its arrays, and
    answers as the Python search does."""
    rng = np.random.default_rng(7)
    c = _polygons.city(rng, 12, 10)
    x0, y0 = _polygons.block_origin(0, 0)
    box = shapely.box(x0 - 6, y0 - 6, *_polygons.block_origin(12, 10))
    m = ston_plan.mesh(ston_plan.free_space(box, c.polygons))
    s, g = _polygons.street_point(0, 0) + 0.5, _polygons.street_point(12, 10) - 0.5
    got = _search.by_channels(m, s, g, 3)
    assert got.expanded > 1024  # more nodes than it starts with room for
    _same(got, _search.channels_python(m, s, g, 3))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_grid_finds_the_first_triangle_that_holds_a_point(seed):
    """Random points, and points on the mesh's own corners and sides: the grid's triangle is the
    first one in order that holds the point, as a test of every triangle finds."""
    m, _, _ = _case(seed)
    rng = np.random.default_rng(seed)
    lo, hi = m.verts.min(axis=0) - 2, m.verts.max(axis=0) + 2
    corners = m.verts[rng.integers(0, len(m.verts), 20)]
    a, b = m.verts[m.tris[:, 0]], m.verts[m.tris[:, 1]]
    k = rng.integers(0, len(m.tris), 20)
    sides = a[k] + rng.uniform(0, 1, (20, 1)) * (b[k] - a[k])
    for p in np.vstack([rng.uniform(lo, hi, (40, 2)), corners, sides]):
        q = m.verts[m.tris]

        def side(u: np.ndarray, v: np.ndarray, p: np.ndarray = p) -> np.ndarray:
            return (v[:, 0] - u[:, 0]) * (p[1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (p[0] - u[:, 0])

        s1, s2, s3 = side(q[:, 0], q[:, 1]), side(q[:, 1], q[:, 2]), side(q[:, 2], q[:, 0])
        hit = np.flatnonzero(((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0)))
        assert m.locate(p) == (int(hit[0]) if len(hit) else None)


def test_warming_compiles_every_kernel_a_search_calls_from_python():
    """After :func:`ston_plan.warm`, each kernel called from Python has its compiled form, so a
    request finds nothing left to compile."""
    from ston_plan import _kernel

    ston_plan.warm()
    for kernel in (_kernel.run, _kernel.heap_push, _kernel.release):
        assert kernel.signatures, kernel


def test_a_plan_over_a_graph_compiles_nothing_after_warming():
    """A plan over a mesh's tangent graph (its query, the walk of its path into a channel, the
    channel's funnel and guide, and the interval search that stands in for a lost walk) runs on
    the kernels :func:`ston_plan.warm` compiled, with no new signature."""
    from ston_plan import _graph, _interval, _kernel

    ston_plan.warm()
    kernels = (
        _graph.astar, _graph._walk, _graph._touch, _interval.run, _kernel.funnel, _search._crossings,
        _search._pull,
    )  # fmt: skip
    before = [list(k.signatures) for k in kernels]
    assert all(before)
    m, s, g = _case(3)
    graph = ston_plan.graph(m)
    t0, t1 = m.locate(s), m.locate(g)
    assert t0 is not None and t1 is not None
    assert _search.channels(m, s, g, 1, graph=graph).found
    _search.shortest(m, s, g, t0, t1, allowed=_graph.along(m, np.array([s, g])))
    assert [list(k.signatures) for k in kernels] == before


def test_the_end_a_hollow_obstacle_walls_in_is_named():
    """A square ring of wall: the ground inside it is a piece of the mesh that never reaches the
    box, and that end is the one walled in, whichever it is; two ends outside share one piece."""
    ring = shapely.box(40, 40, 60, 60).difference(shapely.box(45, 45, 55, 55))
    m = ston_plan.mesh(ston_plan.free_space(shapely.box(0, 0, 100, 100), [ring]))
    inside, outside, other = (np.array(p, dtype=float) for p in ([50, 50], [10, 10], [90, 20]))
    t_in, t_out, t_other = m.locate(inside), m.locate(outside), m.locate(other)
    assert not ston_plan.channels(m, inside, outside).found
    assert ston_plan.walled_in(m, t_in, t_out) == (True, False)
    assert ston_plan.walled_in(m, t_out, t_in) == (False, True)
    assert ston_plan.walled_in(m, t_out, t_other) == (False, False)
