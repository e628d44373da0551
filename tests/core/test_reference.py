"""The exact reference on cases whose answer is known in closed form."""

import math

import numpy as np
import pytest

from ston_core import tighten
from ston_core._predicates import orient
from ston_core.errors import RouteTouchesObstacleError
from ston_core.reference import Reference, _flip_flat, homotopy_signature, shortest_homotopic_path


def test_no_obstacles_is_the_straight_segment():
    path, length = shortest_homotopic_path([[0, 0], [3, 7], [4, 0]], np.zeros((0, 2)))
    assert path.tolist() == [[0, 0], [4, 0]] and length == 4.0


def test_wraps_the_obstacle_on_the_route_side():
    above = shortest_homotopic_path([[0, 0], [1, 1], [2, 0]], [[1, 0.5]])
    below = shortest_homotopic_path([[0, 0], [1, -1], [2, 0]], [[1, 0.5]])
    assert above[0].tolist() == [[0, 0], [1, 0.5], [2, 0]]
    assert above[1] == pytest.approx(2 * math.hypot(1, 0.5))
    assert below[0].tolist() == [[0, 0], [2, 0]]


def test_winding_twice_is_a_different_class_and_longer():
    obs = [[0.2, -0.1], [-0.2, 0.1]]  # a loop around two points has length
    t1 = np.linspace(0, 2 * np.pi, 17)
    t2 = np.linspace(0, 4 * np.pi, 33)
    once = np.vstack([[-2, -2], np.c_[np.cos(t1), np.sin(t1)], [2, 2]])
    twice = np.vstack([[-2, -2], np.c_[np.cos(t2), np.sin(t2)], [2, 2]])
    ref = Reference(obs, np.vstack([once, twice]))
    assert ref.signature(once) != ref.signature(twice)
    assert ref.shortest(twice)[1] > ref.shortest(once)[1]


def test_back_tracking_cancels():
    obs = [[1.0, 1.0], [1.0, -1.0], [3.0, 0.5]]
    ext = [[-1, -3], [5, 3]]
    there_and_back = [[0, 0], [4, 0], [0.5, 0], [2, 0]]
    direct = [[0, 0], [2, 0]]
    assert homotopy_signature(there_and_back, obs, ext) == homotopy_signature(direct, obs, ext)


def test_route_through_an_obstacle_is_refused():
    with pytest.raises(RouteTouchesObstacleError, match="passes through obstacle"):
        Reference([[1.0, 0.0]], [[0, 0], [2, 0]]).crossings([[0, 0], [2, 0]])


def _check_triangulation(V, S, N, area):
    """Counter-clockwise, proper triangles with matching neighbours that cover ``area``."""
    assert np.all(orient(V[S[:, 0]], V[S[:, 1]], V[S[:, 2]]) > 0)
    for t in range(len(S)):
        for i in range(3):
            u = N[t][i]
            if u >= 0:
                j = list(N[u]).index(t)
                assert {S[u][(j + 1) % 3], S[u][(j + 2) % 3]} == {S[t][(i + 1) % 3], S[t][(i + 2) % 3]}
    a = V[S[:, 1]] - V[S[:, 0]]
    b = V[S[:, 2]] - V[S[:, 0]]
    assert float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])) / 2 == pytest.approx(area, rel=1e-12)


def _shared_walls(offset):
    """Walls sampled from both ends, as two buildings sharing them are: the
    samples agree only to rounding, so Qhull merges some of them."""
    rng = np.random.default_rng(3)
    pts = []
    for _ in range(20):
        a = rng.random(2) * 100
        b = a + rng.choice([[10.0, 0.0], [0.0, 10.0], [7.0, 7.0]])
        t = np.arange(int(rng.integers(3, 30)) + 1) / 30
        pts += [a + t[:, None] * (b - a), b + t[:, None] * (a - b)]
    walls = np.vstack(pts) + offset
    # And corners drawn twice: exactly, and one ulp apart.
    return np.vstack([walls, walls[::7], np.nextafter(walls[::5], np.inf)])


@pytest.mark.parametrize("offset", [(0.0, 0.0), (5e5, 5.7e6)], ids=["local", "utm-sized"])
def test_reference_triangulates_shared_walls(offset):
    obs = _shared_walls(np.array(offset))
    ref = Reference(obs, obs[:2])
    assert ref.merged > 0  # the case this guards: points Qhull merges
    box = ref.vertices[-4:]
    _check_triangulation(
        ref.vertices, ref.simplices, ref.neighbors, np.prod(box.max(axis=0) - box.min(axis=0))
    )
    route = np.array([[-20.0, 50.0], [50.0, 140.0], [130.0, 50.0], [50.0, -30.0], [-20.0, 40.0]]) + offset
    r = tighten(route, obs, verify=True)
    assert r.homotopy_verified
    assert abs(r.optimality_gap) < 1e-9


def test_flat_triangles_are_flipped_away():
    # q-p-r on one line with a flat triangle (q, p, r) between (q, r, d)
    # above and two proper triangles below.
    V = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 1.0], [1.0, -1.0]])
    q, p, r, d, e = range(5)
    simp = np.array([[q, r, d], [q, p, r], [q, e, p], [p, e, r]])
    nbr = np.array([[-1, -1, 1], [3, 0, 2], [3, 1, -1], [-1, 1, 2]])
    _flip_flat(V, simp, nbr)
    _check_triangulation(V, simp, nbr, 2.0)
    assert {frozenset(t) for t in simp.tolist()} == {
        frozenset(t) for t in ([p, q, d], [p, r, d], [q, e, p], [p, e, r])
    }
