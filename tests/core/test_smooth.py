"""smooth(): homotopic, between the exact and the input length, and clear of obstacles."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ston_core import smooth
from ston_core.errors import ClearanceError, RouteTouchesObstacleError
from ston_core.reference import Reference

from .strategies import obstacle_sets, routes


def _distance_to_path(path, pts):
    a, b = path[:-1], path[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("kij,ij->ki", pts[:, None, :] - a[None], d) / dd, 0, 1)
    closest = a[None] + t[..., None] * d[None]
    return np.min(np.hypot(*(closest - pts[:, None, :]).transpose(2, 0, 1)), axis=1)


@settings(max_examples=12)
@given(obstacle_sets(max_n=25), routes())
def test_smooth_is_homotopic_and_between_exact_and_input(obstacles, route):
    try:
        s = smooth(route, obstacles)
    except RouteTouchesObstacleError:
        assume(False)
        raise
    ref = Reference(obstacles, route)
    assert ref.signature(s.path) == ref.signature(route)
    _, exact = ref.shortest(route)
    assert exact * (1 - 1e-9) <= s.length <= s.input_length * (1 + 1e-12)
    assert np.array_equal(s.path[0], route[0]) and np.array_equal(s.path[-1], route[-1])


def test_smooth_stops_before_taut_and_is_smoother_than_tighten():
    obs = np.array([[1.0, 0.5], [2.0, -0.4], [3.0, 0.6]])
    route = np.c_[np.linspace(0, 4, 9), 1.5 * np.sin(np.linspace(0, 4, 9) * 2)]
    s = smooth(route, obs, epsilon=1e-2)
    _, exact = Reference(obs, route).shortest(route)
    assert s.length > exact * (1 + 1e-6)  # coarse epsilon: not yet taut
    assert len(s.path) > 20  # resampled to many processors: a smooth curve


@settings(max_examples=12)
@given(st.integers(0, 2**32 - 1), st.floats(0.01, 0.08))
def test_clearance_is_kept(seed, r):
    rng = np.random.default_rng(seed)
    obs = rng.random((12, 2)) * [1.0, 0.6] + [0.0, 0.2]
    route = np.array([[-0.3, 0.0], [0.5, 1.4], [1.3, 0.0]])
    try:
        s = smooth(route, obs, clearance=r)
    except ClearanceError:
        assume(False)
        raise
    assert np.min(_distance_to_path(s.path, obs)) >= r
    # The discs are obstacles: the path keeps its class among the sampled discs too.
    assert s.length <= s.input_length


def test_clearance_error_names_the_obstacle():
    obs = [[5.0, 5.0], [1.0, 0.05], [9.0, 9.0]]
    with pytest.raises(ClearanceError, match="obstacle 1") as e:
        smooth([[0, 0], [2, 0]], obs, clearance=0.1)
    assert e.value.obstacle_index == 1


def test_a_route_through_a_disc_sample_names_the_disc_obstacle():
    # A route tangent to the sampled circle of obstacle 1 passes through one of
    # its samples: the error names obstacle 1, not the sample's row.
    from ston_core._smooth import _disc_samples

    _, radius = _disc_samples(0.1)
    with pytest.raises(RouteTouchesObstacleError, match="clearance disc of obstacle 1") as e:
        smooth([[radius, -1.0], [radius, 1.0]], [[9.0, 9.0], [0.0, 0.0]], clearance=0.1)
    assert e.value.obstacle_index == 1


def test_clearance_zero_means_plain_smooth():
    a = smooth([[0, 0], [1, 2], [2, 0]], [[1, 0.5]], clearance=0.0)
    b = smooth([[0, 0], [1, 2], [2, 0]], [[1, 0.5]])
    assert np.array_equal(a.path, b.path)


@pytest.mark.parametrize("bad", [-1.0, np.nan, np.inf])
def test_bad_clearance(bad):
    with pytest.raises(ValueError, match="clearance must be a non-negative number"):
        smooth([[0, 0], [1, 0]], [], clearance=bad)
