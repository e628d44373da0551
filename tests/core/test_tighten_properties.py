"""Properties of tighten over random obstacles and routes, judged by the exact reference."""

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from ston_core import tighten, tighten_many
from ston_core.errors import RouteTouchesObstacleError
from ston_core.reference import Reference

from .strategies import obstacle_sets, routes


def _run(route, obstacles, **kw):
    try:
        return tighten(route, obstacles, **kw)
    except RouteTouchesObstacleError:
        assume(False)
        raise


def _check_common(route, obstacles, r):
    assert np.array_equal(r.path[0], route[0]) and np.array_equal(r.path[-1], route[-1])
    hist = r.length_history
    assert np.all(np.diff(hist) <= 1e-12 * max(hist[0], 1e-300)), "length grew between sweeps"
    assert r.length <= r.input_length * (1 + 1e-12) + 1e-15
    ref = Reference(obstacles, route)
    assert ref.signature(r.path) == ref.signature(route), "homotopy class changed"
    return ref


@given(obstacle_sets(), routes())
def test_fast_is_homotopic_monotone_and_exact(obstacles, route):
    r = _run(route, obstacles)
    assert r.stop_reason == "converged"
    ref = _check_common(route, obstacles, r)
    _, exact = ref.shortest(route)
    assert r.length >= exact * (1 - 1e-9)
    assert r.length <= exact * (1 + 1e-6) + 1e-12


@given(obstacle_sets(max_n=25), routes())
def test_paper_schedule_keeps_homotopy_and_shortens(obstacles, route):
    r = _run(route, obstacles, schedule="paper", max_sweeps=300)
    _check_common(route, obstacles, r)


@given(obstacle_sets(min_n=1), routes())
def test_verify_reports_the_reference(obstacles, route):
    r = _run(route, obstacles, verify=True)
    assert r.homotopy_verified is True
    assert r.exact_length is not None and r.optimality_gap is not None
    if r.exact_length > 0:
        assert r.optimality_gap == pytest.approx(r.length / r.exact_length - 1, abs=1e-15)
    else:  # a closed route around nothing contracts to its end point
        assert r.length == 0.0 and r.optimality_gap == 0.0
    assert -1e-9 <= r.optimality_gap <= 1e-6


@given(obstacle_sets(min_n=5), routes())
def test_near_collinear_obstacles_perturbed_by_ulps(obstacles, route):
    # Obstacles a few ulps off the straight line between two of them: plain
    # floating point misjudges their side, exact predicates must not.
    a, b = obstacles[0], obstacles[1]
    t = np.linspace(0.1, 0.9, 7)[:, None]
    line = a + t * (b - a)
    line = np.nextafter(line, line + np.array([1.0, -1.0]) * (np.arange(7)[:, None] % 3 - 1))
    obs = np.vstack([obstacles, line])
    r = _run(route, obs)
    ref = _check_common(route, obs, r)
    _, exact = ref.shortest(route)
    assert r.length <= exact * (1 + 1e-6) + 1e-12


@given(obstacle_sets(), st.lists(routes(), min_size=1, max_size=4), st.sampled_from(["fast", "paper"]))
def test_routes_swept_together_are_each_tightened_as_alone(obstacles, rs, schedule):
    # Laid end to end as one string, the routes' moves are each route's own: every result is its
    # route's exact path, with its own counts, lengths and histories.
    limits = {"max_sweeps": 300} if schedule == "paper" else {}
    try:
        many = tighten_many(rs, obstacles, schedule=schedule, verify=True, snapshots=(0, 1), **limits)
    except RouteTouchesObstacleError:
        assume(False)
        raise
    assert len(many) == len(rs)
    for route, r in zip(rs, many, strict=True):
        _check_common(route, obstacles, r)
        p = r.processors
        # The sweeps start from the route less its repeated points (two at the least).
        swept = max(2, 1 + int(np.count_nonzero(np.any(np.diff(route, axis=0) != 0, axis=1))))
        assert p.initial == len(route) and p.final == len(r.path) == swept + p.inserted - p.deleted
        assert (
            len(r.length_history) == r.sweeps + 1 == len(r.created_history) + 1 == len(r.selected_history) + 1
        )
        assert r.length_history[-1] == pytest.approx(r.length, rel=1e-12, abs=1e-15)
        assert r.snapshots[0][0].tolist() == route[0].tolist() and len(r.snapshots[0]) == swept
        assert r.homotopy_verified is True
        if schedule == "fast":
            assert r.stop_reason == "converged"
            assert -1e-9 <= r.optimality_gap <= 1e-6
            alone = tighten(route, obstacles)
            assert r.length == pytest.approx(alone.length, rel=1e-9, abs=1e-12)


def test_a_route_of_many_that_touches_an_obstacle_is_named():
    with pytest.raises(RouteTouchesObstacleError, match=r"lies on routes\[1\] segment 0"):
        tighten_many([[[0, 0], [1, 0]], [[0, 1], [1, 0]]], [[0.5, 0.5]])


def test_no_routes_give_no_results():
    assert tighten_many([], [[0.5, 0.5]]) == []


def test_a_route_with_repeated_points_is_counted_as_tighten_counts_it():
    route = np.array([[0, 0], [0, 0], [1, 2], [1, 2], [1, 2], [2, 0], [2, 0]], float)
    other = np.array([[0, 0.2], [1, -1], [2, 0.2]])
    obstacles = np.array([[1, 0.5]])
    many, alone = tighten_many([route, other], obstacles)[0], tighten(route, obstacles)
    assert many.processors == alone.processors and many.processors.initial == 7
    # The standoff is scaled to the extent of both routes, so the bend sits a few 1e-11 elsewhere.
    assert many.length == pytest.approx(alone.length, rel=1e-9)
    assert len(many.path) == len(alone.path) and np.allclose(many.path, alone.path, atol=1e-9)
