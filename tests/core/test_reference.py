"""The exact reference on cases whose answer is known in closed form."""

import math

import numpy as np
import pytest

from ston_core.errors import RouteTouchesObstacleError
from ston_core.reference import Reference, homotopy_signature, shortest_homotopic_path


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
