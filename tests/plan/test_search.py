"""The planner's search values each channel prefix by a funnel carried from its parent's: the
same bends and length as the exact reference's funnel; and its corridor's exit bound is one."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import shapely.affinity
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import ston_plan
from ston_core import reference
from ston_plan import _funnel, _graph, _interval, _kernel, _mesh, _search
from tests.service import _polygons


def _walk(seed: int) -> list[tuple[_funnel.Pt, _funnel.Pt]]:
    """The portals of a random channel: a walk through the Delaunay triangles of random points,
    never into a triangle twice, each edge crossed given (left, right) as seen crossing it."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 100, (rng.integers(8, 60), 2))
    tris = shapely.get_parts(shapely.delaunay_triangles(shapely.MultiPoint(pts)))
    coords = shapely.get_coordinates(tris).reshape(len(tris), 4, 2)[:, :3]
    verts, inv = np.unique(coords.reshape(-1, 2), axis=0, return_inverse=True)
    tri = inv.reshape(-1, 3).tolist()
    by_edge: dict[frozenset[int], list[int]] = {}
    for k, t in enumerate(tri):
        for i in range(3):
            by_edge.setdefault(frozenset((t[i], t[(i + 1) % 3])), []).append(k)
    vs = [(float(x), float(y)) for x, y in verts.tolist()]
    t = int(rng.integers(len(tri)))
    start = tuple(np.mean([vs[v] for v in tri[t]], axis=0).tolist())
    portals: list[tuple[_funnel.Pt, _funnel.Pt]] = [(start, start)]
    seen = {t}
    for _ in range(40):
        ways = []
        for i in range(3):
            e = frozenset((tri[t][i], tri[t][(i + 1) % 3]))
            nxt = [u for u in by_edge[e] if u != t and u not in seen]
            if nxt:
                ways.append((e, nxt[0]))
        if not ways:
            break
        e, nxt = ways[int(rng.integers(len(ways)))]
        i, j = sorted(e)
        third = (set(tri[t]) - e).pop()
        (ax, ay), (bx, by), (cx, cy) = vs[third], vs[i], vs[j]
        ccw = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) > 0
        left, right = (j, i) if ccw else (i, j)
        portals.append((vs[left], vs[right]))
        seen.add(nxt)
        t = nxt
    return portals


@given(st.integers(0, 2**32 - 1))
def test_a_funnel_carried_portal_by_portal_is_the_exact_references_funnel(seed):
    """For every prefix of a random channel, the carried state through a goal in its last portal
    gives the bends and the length of ston_core.reference's funnel (exact predicates, numpy)."""
    portals = _walk(seed)
    state = _funnel._start(portals[0][0])
    for k in range(1, len(portals)):
        state = _funnel._push(state, portals[k])
        (lx, ly), (rx, ry) = portals[k]
        goal = ((lx + rx) / 2, (ly + ry) / 2)
        through = [*portals[: k + 1], (goal, goal)]
        bends: list = []
        end = _funnel._push(state, (goal, goal), bends)
        chain = [*_funnel._funnel(portals[: k + 1]), *bends, goal]
        # The goal may be taken as the last bend too: a point said twice, as the reference drops.
        ours = [p for i, p in enumerate(chain) if i == 0 or p != chain[i - 1]]
        length = end[3] + float(np.hypot(goal[0] - end[0][0], goal[1] - end[0][1]))
        # Each chain is the shortest way on from the apex to its end of the portal: the reference's
        # funnel to that end.
        for end_point, side in ((portals[k][0], state[1]), (portals[k][1], state[2])):
            way = reference._funnel(
                [(np.array(a), np.array(b)) for a, b in [*portals[: k + 1], (end_point, end_point)]]
            )
            mine = [*_funnel._funnel(portals[: k + 1]), *side]
            mine = [p for i, p in enumerate(mine) if i == 0 or p != mine[i - 1]]
            if mine[-1] != end_point:
                mine.append(end_point)
            assert np.array_equal(np.array(mine), way), (k, mine, way)
        want = reference._funnel([(np.array(a), np.array(b)) for a, b in through])
        assert np.array_equal(np.array(ours), want), (k, ours, want)
        assert length == pytest.approx(float(np.hypot(*np.diff(want, axis=0).T).sum()), rel=1e-12)


@given(
    st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
    st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
    st.floats(1.01, 6.0),
    st.floats(0.0, 1.0),
)
def test_no_path_leaving_the_corridor_is_shorter_than_its_exit_bound(s, g, factor, where):
    s, g = np.array(s), np.array(g)
    d = float(np.hypot(*(g - s)))
    reach = factor * d + 1.0
    cor = ston_plan.corridor(s, g, reach)
    assert cor.is_valid and cor.contains(shapely.Point(s)) and cor.contains(shapely.Point(g))
    bound = ston_plan.exit_bound(s, g, cor)
    # A point on the corridor's edge, and one beyond it: the way through either is no shorter.
    edge = cor.exterior.interpolate(where, normalized=True)
    x = np.array(edge.coords[0])
    beyond = x + 0.5 * (x - (s + g) / 2)
    for p in (x, beyond):
        assert float(np.hypot(*(p - s)) + np.hypot(*(g - p))) >= bound * (1 - 1e-12)
    # And the bound is the ellipse's reach but for the chords of its polygon.
    assert bound >= reach * np.cos(np.pi / ston_plan.ELLIPSE_SIDES) ** 2 - 1e-9 * reach
    assert bound <= reach * (1 + 1e-12)


def _visibility_length(free, s: np.ndarray, g: np.ndarray) -> float:
    """The shortest path from s to g in ``free`` by brute force: Dijkstra over every pair of its
    boundary's vertices (and the two points) joined when the free space covers the segment."""
    rings = [free.exterior, *free.interiors]
    pts = np.vstack([s, g, *[np.asarray(r.coords)[:-1] for r in rings]])
    i, j = np.triu_indices(len(pts), 1)
    ok = shapely.covers(free, shapely.linestrings(np.stack([pts[i], pts[j]], axis=1)))
    d = np.hypot(*(pts[i] - pts[j]).T)
    dist = np.full(len(pts), np.inf)
    dist[0] = 0.0
    done = np.zeros(len(pts), dtype=bool)
    w = np.full((len(pts), len(pts)), np.inf)
    w[i[ok], j[ok]] = d[ok]
    w[j[ok], i[ok]] = d[ok]
    for _ in range(len(pts)):
        u = int(np.argmin(np.where(done, np.inf, dist)))
        if u == 1 or not np.isfinite(dist[u]):
            break
        done[u] = True
        dist = np.minimum(dist, dist[u] + w[u])
    return float(dist[1])


def _city_box(nx: int, ny: int) -> shapely.Polygon:
    """The box round ``nx`` x ``ny`` blocks and the streets about them."""
    x0, y0 = _polygons.block_origin(0, 0)
    return shapely.box(x0 - _polygons.STREET, y0 - _polygons.STREET, *_polygons.block_origin(nx, ny))


def _pinchless(rng: np.random.Generator, nx: int, ny: int) -> list[shapely.Polygon]:
    """``nx`` x ``ny`` blocks of every kind but two squares meeting at a point (a pinch a channel
    cannot pass and a visibility graph's segment can)."""
    kinds = [k for k in _polygons.KINDS if k != "corners"]
    return [
        p
        for j in range(ny)
        for i in range(nx)
        for p in _polygons._shapes(str(rng.choice(kinds)), *_polygons.block_origin(i, j), rng)
    ]


def _visibility_from(free, s: np.ndarray, g: np.ndarray) -> float:
    """:func:`_visibility_length` in the piece of ``free`` that holds ``s`` (a courtyard is a free
    space of its own)."""
    if free.geom_type == "MultiPolygon":
        free = next(p for p in free.geoms if p.covers(shapely.Point(s)))
    return _visibility_length(free, s, g)


@given(st.integers(0, 2**32 - 1), st.floats(-30.0, 30.0), st.floats(-30.0, 30.0), st.floats(0.3, 1.2))
def test_the_free_space_is_the_corridor_less_every_obstacle(seed, dx, dy, size):
    """However the corridor cuts a city of every kind of block (courtyards, shared walls, corners
    touching), the free space is a valid polygon covering exactly the corridor less the union of
    the obstacles: the plain holes put into the pieces that hold them lose and add no ground."""
    rng = np.random.default_rng(seed)
    c = _polygons.city(rng, 4, 3)
    city = shapely.box(*_polygons.block_origin(0, 0), *_polygons.block_origin(4, 3))
    cor = shapely.affinity.translate(shapely.affinity.scale(city.buffer(10.0), size, size), dx, dy)
    free = ston_plan.free_space(cor, c.polygons)
    assert free.is_valid
    want = shapely.difference(cor, shapely.union_all(c.polygons))
    assert shapely.symmetric_difference(free, want).area <= 1e-9 * cor.area
    assert shapely.get_num_geometries(free) == shapely.get_num_geometries(want)


SEARCHES = {
    "channels": lambda m, s, g: _search.by_channels(m, s, g, 1),
    "intervals": lambda m, s, g: _search.channels(m, s, g, 1),
    "tangent graph": lambda m, s, g: _search.channels(m, s, g, 1, graph=ston_plan.graph(m)),
}


@pytest.mark.parametrize("how", SEARCHES)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_search_finds_the_visibility_graphs_shortest_path(how, seed):
    """Each search is exact, though each prunes: the channel search every prefix that reaches its
    apex the long way, the interval search every interval whose root was reached a shorter way,
    the tangent graph every piece not tangent at both ends and every turn that is not taut.  On
    random blocks of every kind but two squares meeting at a point (a pinch a channel cannot pass
    and a segment can), the best path each finds is as long as the brute-force visibility graph's.
    The two points may share a triangle, whose one-triangle channel is the straight way."""
    rng = np.random.default_rng(seed)
    nx, ny = 4, 3
    polys = _pinchless(rng, nx, ny)
    ends = [
        _polygons.street_point(int(rng.integers(0, nx + 1)), int(rng.integers(0, ny + 1))) for _ in range(2)
    ]
    s, g = ends[0] + rng.uniform(-1.5, 1.5, 2), ends[1] + rng.uniform(-1.5, 1.5, 2)
    if np.hypot(*(g - s)) < 1.0:
        return
    box = _city_box(nx, ny)
    free = ston_plan.free_space(box, polys)
    search = SEARCHES[how](_mesh.mesh(free), s, g)
    want = _visibility_from(free, s, g)
    assert search.found[0].length == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("seed", [10, 23, 30, 45, 46, 47])
def test_the_cap_on_visits_bounds_the_alternatives_only(seed):
    """However few prefixes may cross one edge into one triangle (the cap that bounds the search
    for alternatives), the best path is still the visibility graph's: the cap applies only once
    it is found.  With a cap of one applied from the start, seeds 10, 23, 30 and 45 (6 x 5 blocks
    of every kind but the pinch) lost the best path for one up to 0.5% longer."""
    one = _search.Rule(visits=1)
    rng = np.random.default_rng(seed)
    nx, ny = 6, 5
    polys = _pinchless(rng, nx, ny)
    s, g = (
        _polygons.street_point(int(rng.integers(0, nx + 1)), int(rng.integers(0, ny + 1)))
        + rng.uniform(-1.5, 1.5, 2)
        for _ in range(2)
    )
    box = _city_box(nx, ny)
    free = ston_plan.free_space(box, polys)
    search = _search.by_channels(_mesh.mesh(free), s, g, 1, rule=one)
    assert search.found[0].length == pytest.approx(_visibility_from(free, s, g), rel=1e-9)


@given(st.integers(0, 2**32 - 1))
def test_pruning_keeps_the_best_channel_where_footprints_touch_at_a_corner(seed):
    """With blocks of every kind, two squares meeting at a point among them (a pinch: a way to it
    from one side does not go on from the other), the pruned search's best channel is as long as
    the one found keeping every prefix."""
    rng = np.random.default_rng(seed)
    c = _polygons.city(rng, 4, 3)
    s = _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4))) + rng.uniform(-1.5, 1.5, 2)
    g = _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4))) + rng.uniform(-1.5, 1.5, 2)
    box = _city_box(4, 3)
    free = ston_plan.free_space(box, c.polygons)
    m = _mesh.mesh(free)
    pruned = _search.by_channels(m, s, g, 1)
    every = _search.by_channels(m, s, g, 1, prune=False)
    assert pruned.found[0].length == pytest.approx(every.found[0].length, rel=1e-12)
    assert pruned.expanded <= every.expanded
    # The interval search and the tangent graph, which have pinches of their own to get right.
    for how in ("intervals", "tangent graph"):
        assert SEARCHES[how](m, s, g).found[0].length == pytest.approx(every.found[0].length, rel=1e-12)


def test_a_pinch_is_bent_round_on_its_one_wide_side():
    """Two thin triangles touch at their tips; the free space is wider than a half-turn only above
    the tip.  From below the tip, the shortest channel to a point above goes round the western
    triangle and over the tip, though the tip is 2 m straight up from the start: the pruning
    compares only ways that bend round the tip, and those all come over the top."""
    west = shapely.Polygon([(0, 0), (-10, -3), (-10, -1)])
    east = shapely.Polygon([(0, 0), (100, -1), (100, -3)])
    free = ston_plan.free_space(shapely.box(-20, -20, 120, 20), [west, east])
    s, g = np.array([0.0, -2.0]), np.array([10.0, 0.3])
    pruned = _search.by_channels(_mesh.mesh(free), s, g, 1)
    assert pruned.found[0].path.tolist() == [
        [0.0, -2.0],
        [-10.0, -3.0],
        [-10.0, -1.0],
        [0.0, 0.0],
        [10.0, 0.3],
    ]
    assert (
        pruned.found[0].length == _search.by_channels(_mesh.mesh(free), s, g, 1, prune=False).found[0].length
    )
    m = _mesh.mesh(free)
    for how in ("intervals", "tangent graph"):
        assert SEARCHES[how](m, s, g).found[0].path.tolist() == pruned.found[0].path.tolist()


def test_a_search_told_to_stop_ends_with_what_it_has(monkeypatch):
    """``stop()`` is asked every STOP_EVERY prefixes; when it says so the search ends there,
    saying it stopped, with what it found so far; when it never does, nothing changes."""
    monkeypatch.setattr(_search, "STOP_EVERY", 8)
    rng = np.random.default_rng(3)
    c = _polygons.city(rng, 4, 3)
    box = _city_box(4, 3)
    free = ston_plan.free_space(box, c.polygons)
    s, g = _polygons.street_point(0, 0), _polygons.street_point(4, 3)
    whole = _search.channels(_mesh.mesh(free), s, g, 3)
    assert not whole.stopped and len(whole.found) == 3 and whole.expanded > 8
    asked: list[int] = []
    cut = _search.channels(_mesh.mesh(free), s, g, 3, stop=lambda: asked.append(1) or True)
    assert cut.stopped and cut.exhausted and not cut.found
    assert len(asked) == 1 and cut.expanded == 8
    never = _search.channels(_mesh.mesh(free), s, g, 3, stop=lambda: False)
    assert not never.stopped and never.expanded == whole.expanded
    assert [ch.length for ch in never.found] == [ch.length for ch in whole.found]


@given(st.integers(0, 2**32 - 1), st.integers(2, 6))
def test_a_free_space_triangulated_in_strips_is_one_triangulation(seed, holes):
    """Cut into strips of a few holes each, the free space of a city of every kind of block is
    still one triangulation: its triangles cover it, every side along a cut has a triangle on
    both sides, and the search's best path is the one it finds in the whole.  (A clip that
    leaves a piece invalid, as at two blocks meeting at a corner, has the whole triangulated.)"""
    _strips_are_one_triangulation(seed, holes)


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="a known miss of the interval search: a ray through a corner cuts the far side a rounding "
    "error (3e-10 of it) short of the corner, so the search never bends there; snapping such ends "
    "to the corner, tried, made the corridor planner's search 7 times slower and the tangent graph "
    "3.4 times larger",
)
def test_the_interval_search_bends_round_a_corner_a_ray_missed_by_a_rounding_error():
    """Hypothesis found it: 119.64 m by intervals on the strips' mesh, where the channel search
    and the whole mesh answer 118.67 m."""
    _strips_are_one_triangulation(
        999999, 2, lambda ok: ok or pytest.fail("the case is no longer one of strips")
    )


def _strips_are_one_triangulation(seed: int, holes: int, assume=assume) -> None:
    rng = np.random.default_rng(seed)
    c = _polygons.city(rng, 4, 3)
    box = _city_box(4, 3)
    free = ston_plan.free_space(box, c.polygons)
    s = _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4))) + rng.uniform(-1.5, 1.5, 2)
    g = _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4))) + rng.uniform(-1.5, 1.5, 2)
    assume(int(shapely.get_num_interior_rings(shapely.get_parts(free)).sum()) > 2 * holes)
    whole = _search.channels(_mesh.mesh(free), s, g, 1)
    saved = _mesh.STRIP_HOLES
    try:
        _mesh.STRIP_HOLES = holes
        pieces, axis, cuts = _mesh._strips(free)
        verts, tri, across = _mesh._triangulate(free)
        cut = _search.channels(_mesh.mesh(free), s, g, 1)
    finally:
        _mesh.STRIP_HOLES = saved
    # A clip can leave a ring touching itself (two blocks meeting at a corner) invalid, and then
    # the free space is triangulated whole: only the cut ones are this test's.
    assume(len(cuts) >= 1)
    assert len(pieces) > len(cuts)
    p = verts[tri]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]).sum() / 2
    assert area == pytest.approx(free.area, rel=1e-9)
    ends = np.stack([verts[tri][:, :, axis], np.roll(verts[tri], -1, axis=1)[:, :, axis]], axis=-1).reshape(
        -1, 2
    )
    along = (ends[:, 0] == ends[:, 1]) & np.isin(ends[:, 0], cuts)
    assert along.any() and (across.ravel()[along] >= 0).all()
    assert cut.found[0].length == pytest.approx(whole.found[0].length, rel=1e-12)


def test_strips_whose_cut_sides_do_not_meet_give_way_to_the_whole(monkeypatch):
    """Were two strips ever not to meet along their cut, the triangulation would hold walls in open
    ground: they are found, and the whole is triangulated at once instead."""
    rng = np.random.default_rng(5)
    c = _polygons.city(rng, 4, 3)
    box = _city_box(4, 3)
    free = ston_plan.free_space(box, c.polygons)
    bx0, by0, bx1, by1 = free.bounds
    cut = (bx0 + bx1) / 2 + 0.123
    gap = [
        shapely.clip_by_rect(free, bx0 - 1, by0 - 1, cut, by1 + 1),
        shapely.clip_by_rect(free, cut + 1e-6, by0 - 1, bx1 + 1, by1 + 1),
    ]
    pieces = np.array(
        [p for g in gap for p in shapely.get_parts(g) if p.geom_type == "Polygon"], dtype=object
    )
    monkeypatch.setattr(_mesh, "_strips", lambda f: (pieces, 0, np.array([cut])))
    verts, tri, across = _mesh._triangulate(free)
    whole = _mesh._triangulate(free, strips=False)
    assert (
        np.array_equal(verts, whole[0]) and np.array_equal(tri, whole[1]) and np.array_equal(across, whole[2])
    )


@given(st.integers(0, 2**32 - 1))
def test_alternatives_asked_for_cost_the_best_path_nothing(seed):
    """Until the best path is found, a search for three paths prunes as one for the best path
    alone (what the edge pruning would drop waits instead): it finds the same best path within
    the same number of prefixes, and then alternatives of their own classes."""
    rng = np.random.default_rng(seed)
    c = _polygons.city(rng, 5, 4)
    box = _city_box(5, 4)
    free = ston_plan.free_space(box, c.polygons)
    s = _polygons.street_point(int(rng.integers(0, 6)), int(rng.integers(0, 5))) + rng.uniform(-1.5, 1.5, 2)
    g = _polygons.street_point(int(rng.integers(0, 6)), int(rng.integers(0, 5))) + rng.uniform(-1.5, 1.5, 2)
    assume(free.covers(shapely.Point(s)) and free.covers(shapely.Point(g)))
    one = _search.by_channels(_mesh.mesh(free), s, g, 1)
    assume(one.found)
    three = _search.channels(_mesh.mesh(free), s, g, 3, budget=one.expanded)
    assert three.found[0].length == one.found[0].length and three.found[0].triangles == one.found[0].triangles
    every = _search.channels(_mesh.mesh(free), s, g, 3)
    assert every.found[0].length == one.found[0].length
    lengths = [ch.length for ch in every.found]
    assert lengths == sorted(lengths) and len({ch.triangles for ch in every.found}) == len(every.found)


def _city_ends(seed: int) -> tuple[ston_plan.Mesh, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    c = _polygons.city(rng, 4, 3)
    m = _mesh.mesh(ston_plan.free_space(_city_box(4, 3), c.polygons))
    return m, _polygons.street_point(0, 0), _polygons.street_point(4, 3)


def test_the_interval_search_told_to_stop_ends_with_nothing_and_says_so(monkeypatch):
    """One path by intervals asks ``stop()`` every STOP_EVERY intervals, as the channel search asks
    every so many prefixes; told to stop, it ends there with no path, saying so."""
    monkeypatch.setattr(_search, "STOP_EVERY", 8)
    m, s, g = _city_ends(3)
    whole = _search.channels(m, s, g, 1)
    assert not whole.stopped and len(whole.found) == 1 and whole.expanded > 8
    asked: list[int] = []
    cut = _search.channels(m, s, g, 1, stop=lambda: asked.append(1) or True)
    assert cut.stopped and cut.exhausted and not cut.found
    assert len(asked) == 1 and cut.expanded == 8
    never = _search.channels(m, s, g, 1, stop=lambda: False)
    assert never.found[0].length == whole.found[0].length and never.expanded == whole.expanded


def test_a_graph_path_whose_channel_disagrees_gives_way_to_the_channel_search(monkeypatch):
    """The tangent graph's path is handed on as the channel the interval search finds among the
    triangles it touches; should that channel's length not be the graph's, the channel search
    answers instead, as though there were no graph."""
    m, s, g = _city_ends(5)
    graph = ston_plan.graph(m)
    real = _graph.query
    found = _search.channels(m, s, g, 1, graph=graph)
    assert found.found[0].length == pytest.approx(_search.by_channels(m, s, g, 1).found[0].length, rel=1e-12)

    def wrong(*args):  # a graph that claims a path 1% shorter than the one it draws
        length, bends, expanded, cut = real(*args)
        return 0.99 * length, bends, expanded, cut

    monkeypatch.setattr(_graph, "query", wrong)
    fell = _search.channels(m, s, g, 1, graph=graph)
    want = _search.by_channels(m, s, g, 1)
    assert fell.found[0].triangles == want.found[0].triangles and fell.expanded == want.expanded


def test_the_tangent_graph_is_stored_as_it_was_built():
    """A graph's arrays are all it is: one rebuilt from them answers as the one built."""
    m, s, g = _city_ends(7)
    graph = ston_plan.graph(m)
    again = ston_plan.Graph.of(m, **{name: getattr(graph, name).copy() for name in ston_plan.Graph.STORED})
    a, b = _search.channels(m, s, g, 1, graph=graph), _search.channels(m, s, g, 1, graph=again)
    assert a.found[0].length == b.found[0].length and a.expanded == b.expanded
    # Every corner's ways go to corners, and each landmark's lengths are a way's: finite, and no
    # shorter than the straight line.
    assert graph.indptr[-1] == len(graph.nbr) and (graph.nbr < len(graph.corners)).all()
    xy = m.verts[m.wedges.vertex[graph.corners]]
    for k, c in enumerate(graph.landmarks.tolist()):
        d = graph.dist[k]
        straight = np.hypot(*(xy - xy[c]).T)
        ok = np.isfinite(d)
        assert (d[ok] >= straight[ok] * (1 - 1e-12)).all() and ok.mean() > 0.9


@pytest.mark.parametrize("wall", [1.0, 40.0])
def test_a_query_whose_way_round_is_longer_than_its_first_reach_is_searched_again(wall, monkeypatch):
    """A query first searches only as far as its guess of the way (when it has one below
    :data:`~ston_plan._graph.REACH`), then :data:`~ston_plan._graph.REACH` times the straight
    way; two points either side of a wall, whose way round it is longer than that, are searched
    again, :data:`~ston_plan._graph.GROW` times farther each time, until the way is within
    reach, and answer the visibility graph's length.  A short wall's way round is within
    REACH, and searched once past the guess."""
    free = shapely.box(-60.0, -60.0, 60.0, 60.0).difference(shapely.box(-wall, -0.5, wall, 0.5))
    m = _mesh.mesh(free)
    s, g = np.array([0.0, -2.0]), np.array([0.0, 2.0])
    limits: list[float] = []
    real = _graph._bounded

    def bounded(*args):
        limits.append(args[-1])
        return real(*args)

    monkeypatch.setattr(_graph, "_bounded", bounded)
    graph = ston_plan.graph(m)
    found = _search.channels(m, s, g, 1, graph=graph)
    want = _visibility_length(free, s, g)
    assert found.found[0].length == pytest.approx(want, rel=1e-12)
    rounds = _graph.limits(m, graph, s, g, m.locate(s), m.locate(g))
    guessed = rounds[0] < _graph.REACH * 4.0
    assert rounds[guessed:] == pytest.approx(
        [*(_graph.REACH * 4.0 * _graph.GROW**i for i in range(_graph.ROUNDS)), math.inf]
    )
    assert limits == pytest.approx(rounds[: len(limits)])
    assert limits[-1] >= want and (len(limits) == 1 or limits[-2] < want)
    assert (len(limits) > 1 + guessed) == (wall == 40.0)


def test_a_way_near_the_straight_one_is_found_within_the_guess_of_its_stretch():
    """Among small islands the way is within a few per cent of the straight one, and the
    landmarks guess as much: the query's first round reaches only a little beyond the straight
    way, far short of :data:`~ston_plan._graph.REACH` times it, and finds the visibility graph's
    way there, in one round."""
    rng = np.random.default_rng(4)
    islands = [shapely.Point(x, y).buffer(r, quad_segs=3) for x, y, r in zip(
        rng.uniform(-90, 90, 40), rng.uniform(-90, 90, 40), rng.uniform(1, 4, 40), strict=True
    )]  # fmt: skip
    free = ston_plan.free_space(shapely.box(-100, -100, 100, 100), islands)
    if free.geom_type == "MultiPolygon":
        free = max(free.geoms, key=lambda p: p.area)
    m = _mesh.mesh(free)
    graph = ston_plan.graph(m)
    s, g = np.array([-95.0, -93.0]), np.array([94.0, 92.0])
    rounds = _graph.limits(m, graph, s, g, m.locate(s), m.locate(g))
    straight = float(np.hypot(*(g - s)))
    assert rounds[0] < 1.2 * straight
    length, bends, _, _ = _graph.query(m, graph, s, g, m.locate(s), m.locate(g), 10**7)
    assert bends is not None and length <= rounds[0]
    assert length == pytest.approx(_visibility_length(free, s, g), rel=1e-9)


@given(st.integers(0, 2**32 - 1))
def test_one_path_by_intervals_or_the_graph_is_the_channel_searchs(seed):
    """Between any two street points of a city of every kind of block (courtyards, shared walls,
    squares touching at a corner), the interval search and the tangent graph find the best path
    the unpruned channel search finds, or, like it, none (an end walled in)."""
    rng = np.random.default_rng(seed)
    c = _polygons.city(rng, 4, 3)
    m = _mesh.mesh(ston_plan.free_space(_city_box(4, 3), c.polygons))
    s = _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4))) + rng.uniform(-1.5, 1.5, 2)
    g = _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4))) + rng.uniform(-1.5, 1.5, 2)
    assume(m.locate(s) is not None and m.locate(g) is not None)
    want = _search.by_channels(m, s, g, 1, prune=False)
    for how in ("intervals", "tangent graph"):
        got = SEARCHES[how](m, s, g)
        assert len(got.found) == len(want.found), how
        if want.found:
            assert got.found[0].length == pytest.approx(want.found[0].length, rel=1e-12), how


@given(st.integers(0, 2**32 - 1))
def test_a_guide_is_a_few_points_inside_its_channel_and_as_near_its_funnel_as_it_says(seed):
    """Each path's guide (the route the core tightens) runs from the start to the goal inside its
    channel's triangles and off every wall, with no more vertices than the edges it crosses."""
    rng = np.random.default_rng(seed)
    c = _polygons.city(rng, 5, 4)
    free = ston_plan.free_space(_city_box(5, 4), c.polygons)
    m = _mesh.mesh(free)
    s = _polygons.street_point(int(rng.integers(0, 6)), int(rng.integers(0, 5))) + rng.uniform(-1.5, 1.5, 2)
    g = _polygons.street_point(int(rng.integers(0, 6)), int(rng.integers(0, 5))) + rng.uniform(-1.5, 1.5, 2)
    assume(free.covers(shapely.Point(s)) and free.covers(shapely.Point(g)) and np.hypot(*(g - s)) > 1.0)
    search = _search.channels(m, s, g, 3)
    assume(search.found)
    for ch in search.found:
        guide = shapely.LineString(ch.guide)
        assert np.array_equal(ch.guide[0], s) and np.array_equal(ch.guide[-1], g)
        sleeve = shapely.union_all(shapely.polygons(m.verts[m.tris[list(ch.triangles)]]))
        assert sleeve.buffer(1e-9).covers(guide)
        assert shapely.distance(guide, shapely.union_all(c.polygons)) > 0
        assert len(ch.guide) <= len(ch.triangles) + 1


def test_guides_have_a_vertex_or_two_a_bend_not_one_an_edge():
    """Over the same cities, seeds fixed: the guides have at most twice the funnels' vertices, and
    under half the edges they cross (a string of a few processors a bend for the core to tighten)."""
    guides = funnels = crossed = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        c = _polygons.city(rng, 5, 4)
        free = ston_plan.free_space(_city_box(5, 4), c.polygons)
        s, g = (
            _polygons.street_point(0, int(rng.integers(0, 5))),
            _polygons.street_point(5, int(rng.integers(0, 5))),
        )
        for ch in _search.channels(_mesh.mesh(free), s, g, 3).found:
            guides, funnels, crossed = (
                guides + len(ch.guide),
                funnels + len(ch.path),
                crossed + len(ch.triangles),
            )
    assert funnels > 100 and guides <= 2 * funnels and guides < crossed / 2


def test_a_guide_straight_along_a_street_is_its_two_ends():
    """From one end of a street to the other, across every triangle between its blocks, the guide
    is the straight way."""
    c = _polygons.city(np.random.default_rng(0), 5, 1)
    free = ston_plan.free_space(_city_box(5, 1), c.polygons)
    m = _mesh.mesh(free)
    s, g = (
        _polygons.street_point(0, 0) + np.array([0.5, 0.2]),
        _polygons.street_point(5, 0) + np.array([-0.5, 0.2]),
    )
    ch = _search.channels(m, s, g, 1).found[0]
    assert len(ch.triangles) > 5
    assert np.array_equal(ch.guide, [s, g])


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_a_corners_sweep_kept_to_its_tangent_ways_gives_the_graph_of_every_way(seed):
    """A piece of the tangent graph is tangent at both its corners, so a corner's sweep skips what
    lies only in the obstacle's wedge or the one opposite it: the graph is the very one the sweeps
    of every way give, piece for piece."""
    m, _, _ = _city_ends(seed % 1000)
    coned = ston_plan.graph(m)
    real = _interval.search

    def every_way(*args, cone=None, **kw):
        return real(*args, **kw)

    _interval.search = every_way
    try:
        full = ston_plan.graph(m)
    finally:
        _interval.search = real
    for name in ston_plan.Graph.STORED:
        assert np.array_equal(getattr(coned, name), getattr(full, name)), name


def _many_holes(n: int = 2 * _mesh.STRIP_HOLES + 100) -> shapely.Polygon:
    """A square of ground with ``n`` square holes in rows: free space cut into three strips."""
    k = int(np.ceil(np.sqrt(n)))
    i, j = np.divmod(np.arange(n), k)
    holes = [
        [(x, y), (x + 1, y), (x + 1, y + 1), (x, y + 1)]
        for x, y in zip(2 * i + 1.0, 2 * j + 1.0, strict=True)
    ]
    return shapely.Polygon([(0, 0), (2 * k + 1, 0), (2 * k + 1, 2 * k + 1), (0, 2 * k + 1)], holes)


def test_a_mesh_asked_to_stop_stops_between_strips_and_is_else_the_same():
    free = _many_holes()
    strips = len(_mesh._strips(free)[0])
    assert strips >= 3
    for answer_at in (2, strips + 1):  # after the first strip, and after the last
        asked: list[int] = []

        def stop(at: int = answer_at, asked: list[int] = asked) -> bool:
            asked.append(1)
            return len(asked) == at

        with pytest.raises(ston_plan.Stopped):
            ston_plan.mesh(free, stop=stop)
        assert len(asked) == answer_at
    plain, asking = ston_plan.mesh(free), ston_plan.mesh(free, stop=lambda: False)
    for a, b in ((plain.verts, asking.verts), (plain.tris, asking.tris), (plain.across, asking.across)):
        assert np.array_equal(a, b)


@given(st.integers(0, 2**32 - 1))
def test_the_compiled_funnel_of_a_whole_channel_is_the_python_funnel(seed):
    """The funnel a walked channel is pulled by (its portals as vertex ids, the chains cut in place)
    bends where :func:`_funnel._funnel` bends, point for point, through a goal in the last portal."""
    portals = _walk(seed)
    assume(len(portals) > 1)
    (lx, ly), (rx, ry) = portals[-1]
    goal = ((lx + rx) / 2, (ly + ry) / 2)
    want = _funnel._funnel([*portals, (goal, goal)])
    pts = sorted({p for portal in portals[1:] for p in portal})
    ids = {p: i for i, p in enumerate(pts)}
    verts, ends = np.array(pts, dtype=np.float64), np.array([portals[0][0], goal], dtype=np.float64)
    n = len(pts)
    lefts = np.array([ids[a] for a, _ in portals[1:]] + [n + 1], dtype=np.int64)
    rights = np.array([ids[b] for _, b in portals[1:]] + [n + 1], dtype=np.int64)
    got = [
        tuple(verts[i]) if i < n else tuple(ends[i - n]) for i in _kernel.funnel(verts, ends, lefts, rights)
    ]
    assert got == want


def _chain_holds(m: ston_plan.Mesh, triangles: tuple[int, ...], sides: list[int]) -> None:
    """Each triangle of a walked channel is its predecessor's neighbour across the side it says it
    was entered by."""
    for prev, t, e in zip(triangles, triangles[1:], sides[1:], strict=False):
        k = int(np.flatnonzero(m.across[prev] == t)[0])
        assert m.back[prev, k] == e


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_a_graph_path_walked_through_the_mesh_is_a_channel_whose_funnel_is_that_path(seed, on_corner):
    """The tangent graph's path, walked through the mesh (across the sides it crosses, round the
    corners it bends at or runs straight through, past corners touching at a point), gives a chain
    of neighbouring triangles whose funnel is as long as the graph's path: in random cities of
    every kind of block, whose walls line up along streets, from street points and from corners."""
    rng = np.random.default_rng(seed)
    m, _, _ = _city_ends(int(rng.integers(2**31)))
    s = (
        m.verts[int(rng.integers(len(m.verts)))].copy()
        if on_corner
        else _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4)))
        + rng.uniform(-1.5, 1.5, 2)
    )
    g = _polygons.street_point(int(rng.integers(0, 5)), int(rng.integers(0, 4))) + rng.uniform(-1.5, 1.5, 2)
    t0, t1 = m.locate(s), m.locate(g)
    assume(t0 is not None and t1 is not None)
    length, bends, _, _ = _graph.query(m, ston_plan.graph(m), s, g, t0, t1, 10**7)
    assume(bends is not None)
    walked = _graph.walk(m, bends, t0)
    assert walked is not None
    path, sides = walked
    assert path[0] == t0 and sides[0] == -1
    _chain_holds(m, tuple(path), sides)
    assert _search._channel(m, s, g, path, sides).length == pytest.approx(length, rel=1e-9)


def test_a_graph_path_the_walk_loses_is_handed_on_by_the_interval_search(monkeypatch):
    """Should the walk lose its way, the interval search let into the triangles the path touches
    finds the channel: the same length, with the intervals it expanded counted."""
    m, s, g = _city_ends(5)
    graph = ston_plan.graph(m)
    walked = _search.channels(m, s, g, 1, graph=graph)
    monkeypatch.setattr(_graph, "walk", lambda *args: None)
    searched = _search.channels(m, s, g, 1, graph=graph)
    assert searched.found[0].length == pytest.approx(walked.found[0].length, rel=1e-12)
    assert searched.expanded > walked.expanded


def test_the_alternatives_rule_is_a_keyword_option_passed_whole():
    """Round one block, north and south are two paths; asked for paths no longer than the best, or
    sharing nothing with it near the ends, the search answers the best alone, compiled and not."""
    free = ston_plan.free_space(shapely.box(0, 0, 10, 6), [shapely.box(4, 2, 6, 4.2)])
    m = _mesh.mesh(free)
    s, g = np.array([1.0, 3.0]), np.array([9.0, 3.0])
    assert len(ston_plan.channels(m, s, g, 2).found) == 2
    assert ston_plan.RULE == ston_plan.Rule()  # the default, said in every plan's diagnostics
    for search in (ston_plan.channels, _search.channels_python):
        assert len(search(m, s, g, 2, rule=ston_plan.Rule(max_stretch=1.0)).found) == 1
        assert len(search(m, s, g, 2, rule=ston_plan.Rule(max_shared=0.0, share_width=0.5)).found) == 1
