"""The planner's search values each channel prefix by a funnel carried from its parent's: the
same bends and length as the exact reference's funnel; and its corridor's exit bound is one."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from service.geo import channels
from ston_core import reference


def _walk(seed: int) -> list[tuple[channels.Pt, channels.Pt]]:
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
    portals: list[tuple[channels.Pt, channels.Pt]] = [(start, start)]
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
        left, right = (j, i) if channels._orient(vs[third], vs[i], vs[j]) > 0 else (i, j)
        portals.append((vs[left], vs[right]))
        seen.add(nxt)
        t = nxt
    return portals


@given(st.integers(0, 2**32 - 1))
def test_a_funnel_carried_portal_by_portal_is_the_exact_references_funnel(seed):
    """For every prefix of a random channel, the carried state through a goal in its last portal
    gives the bends and the length of ston_core.reference's funnel (exact predicates, numpy)."""
    portals = _walk(seed)
    state = channels._start(portals[0][0])
    for k in range(1, len(portals)):
        state = channels._push(state, k, portals.__getitem__)
        (lx, ly), (rx, ry) = portals[k]
        goal = ((lx + rx) / 2, (ly + ry) / 2)
        through = [*portals[: k + 1], (goal, goal)]
        bends: list = []
        end = channels._push(state, k + 1, through.__getitem__, bends)
        chain = [*channels._funnel(portals[: k + 1])[0], *bends, goal]
        # The goal may be taken as the last bend too: a point said twice, as the reference drops.
        ours = [p for i, p in enumerate(chain) if i == 0 or p != chain[i - 1]]
        length = end[6] + float(np.hypot(goal[0] - end[0][0], goal[1] - end[0][1]))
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
    cor = channels.corridor(s, g, reach)
    assert cor.is_valid and cor.contains(shapely.Point(s)) and cor.contains(shapely.Point(g))
    bound = channels.exit_bound(s, g, cor)
    # A point on the corridor's edge, and one beyond it: the way through either is no shorter.
    edge = cor.exterior.interpolate(where, normalized=True)
    x = np.array(edge.coords[0])
    beyond = x + 0.5 * (x - (s + g) / 2)
    for p in (x, beyond):
        assert float(np.hypot(*(p - s)) + np.hypot(*(g - p))) >= bound * (1 - 1e-12)
    # And the bound is the ellipse's reach but for the chords of its polygon.
    assert bound >= reach * np.cos(np.pi / channels.ELLIPSE_SIDES) ** 2 - 1e-9 * reach
    assert bound <= reach * (1 + 1e-12)
