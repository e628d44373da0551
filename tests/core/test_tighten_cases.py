"""Named cases: the traps of a literal implementation, bad input, options."""

import time

import numpy as np
import pytest

from ston_core import ObstacleIndex, tighten
from ston_core.errors import (
    InvalidShapeError,
    NonFiniteError,
    RouteTouchesObstacleError,
    StonError,
    TooFewPointsError,
)
from ston_core.reference import Reference, shortest_homotopic_path


def _assert_exact(route, obstacles, r, tol=1e-6):
    ref = Reference(obstacles, route)
    assert ref.signature(r.path) == ref.signature(route)
    _, exact = ref.shortest(route)
    assert r.length == pytest.approx(exact, rel=tol, abs=1e-12)


def test_single_obstacle_bends_the_string():
    r = tighten([[0, 0], [1, 2], [2, 0]], [[1, 0.5]])
    assert r.converged
    assert r.length == pytest.approx(2 * np.hypot(1, 0.5), rel=1e-9)
    assert np.min(np.hypot(*(r.path - [1, 0.5]).T)) < 1e-6


def test_no_obstacles_gives_the_segment():
    r = tighten([[0, 0], [3, 4], [5, 1], [6, 0]], np.empty((0, 2)))
    assert r.path.tolist() == [[0.0, 0.0], [6.0, 0.0]]
    assert r.processors.deleted == 2


def test_trap_processor_pulled_onto_obstacle_does_not_slip():
    # A large beta drives the processor onto the obstacle in a few sweeps; it
    # must stop at the standoff.  Re-running from that string a thousand times
    # (each run sees the processor already at the obstacle) must never let go.
    route, obs = np.array([[0, 0], [1, 1], [2, 0]], float), np.array([[1, 0.25]])
    r = tighten(route, obs, schedule="paper", beta=0.5, T=1)
    _assert_exact(route, obs, r)
    path = r.path
    for _ in range(1000):
        path = tighten(path, obs, schedule="paper", beta=0.5, T=1).path
        assert path[1, 1] > 0.25
    _assert_exact(route, obs, tighten(path, obs))


def test_trap_held_processors_over_many_sweeps():
    # A dense string never meets epsilon=1e-300, so it sweeps 20 000 times
    # while processors hold obstacles and their neighbours keep moving.
    x = np.linspace(0, 1, 41)
    route = np.c_[x, 0.6 + 0.2 * np.sin(7 * x)]
    obs = np.random.default_rng(4).random((25, 2)) * [1, 0.5]
    r = tighten(route, obs, schedule="paper", beta=0.3, epsilon=1e-300, max_sweeps=20_000)
    ref = Reference(obs, route)
    assert ref.signature(r.path) == ref.signature(route)
    assert r.sweeps >= 1000


def test_trap_obstacle_exactly_on_triangle_base():
    # (1, 0) is exactly on the segment between the neighbours (0, 0) and (2, 0).
    route, obs = np.array([[0, 0], [1, 1], [2, 0]], float), np.array([[1.0, 0.0]])
    r = tighten(route, obs)
    _assert_exact(route, obs, r)
    assert r.path[1, 1] > 0  # still above the obstacle


def test_trap_obstacles_collinear_on_taut_line():
    # A row of obstacles exactly on the line between the end points: the
    # shortest path touches them all; the string must not oscillate or cross.
    obs = np.c_[np.linspace(0.1, 0.9, 9), np.zeros(9)]
    route = np.array([[0, 0], [0.5, 0.3], [1, 0]], float)
    r = tighten(route, obs)
    assert r.converged
    _assert_exact(route, obs, r)
    assert np.all(r.path[1:-1, 1] > 0)


def test_trap_collinear_processors():
    route = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [1.5, 0]], float)
    obs = np.array([[1.5, 1.0], [1.5, -1.0]])
    r = tighten(route, obs)
    _assert_exact(route, obs, r)


def test_trap_extension_wedge_placement():
    # Many obstacles in one triangle, some nearly collinear with hull edges.
    rng = np.random.default_rng(3)
    obs = np.vstack(
        [
            rng.random((60, 2)) * [2, 0.8] + [0, 0.1],
            np.c_[np.linspace(0.2, 1.8, 30), 0.9 - 1e-13 * np.arange(30)],
        ]
    )
    route = np.array([[0, 0], [1, 5], [2, 0]], float)
    r = tighten(route, obs)
    assert r.processors.inserted > 0
    _assert_exact(route, obs, r)


def test_trap_repeated_route_points():
    route = np.array([[0, 0], [0, 0], [1, 2], [1, 2], [1, 2], [2, 0], [2, 0]], float)
    obs = np.array([[1, 0.5]])
    r = tighten(route, obs)
    _assert_exact(route, obs, r)
    assert r.processors.initial == 7


def test_trap_start_equals_end_loop_around_obstacles():
    th = np.linspace(0, 2 * np.pi, 13)
    route = np.c_[np.cos(th), np.sin(th)] * 2
    route[-1] = route[0]
    obs = np.array([[0, 0.5], [0.5, -0.5], [-0.5, -0.3]])
    r = tighten(route, obs)
    assert np.array_equal(r.path[0], r.path[-1])
    _assert_exact(route, obs, r)


def test_start_equals_end_with_nothing_enclosed_contracts():
    route = np.array([[0, 0], [1, 0], [1, 1], [0, 0]], float)
    r = tighten(route, [[5, 5]])
    assert r.length == 0.0
    assert r.path.tolist() == [[0.0, 0.0], [0.0, 0.0]]


def test_zero_length_route():
    r = tighten([[1, 1], [1, 1], [1, 1]], [[0, 0]])
    assert r.length == 0.0 and r.path.tolist() == [[1.0, 1.0], [1.0, 1.0]]


def test_all_obstacles_coincident():
    route = np.array([[0, 0], [1, 1], [2, 0]], float)
    obs = np.tile([[1.0, 0.5]], (50, 1))
    r = tighten(route, obs, verify=True)
    assert r.homotopy_verified and abs(r.optimality_gap) < 1e-6


def test_winding_twice_around_a_cluster():
    th = np.linspace(0, 4 * np.pi, 33)
    route = np.vstack([[-3, 0], np.c_[np.cos(th), np.sin(th)] * 2, [3, 0]])
    obs = np.random.default_rng(0).random((15, 2)) - 0.5
    r = tighten(route, obs, verify=True)
    assert r.homotopy_verified
    assert abs(r.optimality_gap) < 1e-6


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e7])
def test_scales_from_millimetres_to_continents(scale):
    rng = np.random.default_rng(5)
    obs = rng.random((40, 2)) * scale + 5e5
    route = np.c_[np.linspace(0, 1, 12), 0.5 + 0.4 * np.sin(np.arange(12))] * scale + 5e5
    r = tighten(route, obs, verify=True)
    assert r.homotopy_verified and abs(r.optimality_gap) < 1e-6


def test_structured_obstacles_polygon_outlines():
    # Fig. 9: building outlines sampled densely; connectivity is not used.
    outlines = []
    for cx in (1.0, 2.5, 4.0):
        for cy in (1.0, 2.5):
            t = np.linspace(0, 1, 40, endpoint=False)
            sq = np.concatenate(
                [np.c_[t, 0 * t], np.c_[1 + 0 * t, t], np.c_[1 - t, 1 + 0 * t], np.c_[0 * t, 1 - t]]
            )
            outlines.append(sq * 0.8 + [cx - 0.4, cy - 0.4])
    obs = np.vstack(outlines)
    route = np.array([[0, 1.75], [1.75, 0.2], [3.25, 3.3], [4.9, 1.75]], float)
    r = tighten(route, obs, verify=True)
    assert r.homotopy_verified and abs(r.optimality_gap) < 1e-6


def test_thousands_of_obstacles():
    rng = np.random.default_rng(7)
    obs = rng.random((5000, 2))
    x = np.linspace(0, 1, 60)
    route = np.c_[x, 0.5 + 0.3 * np.sin(9 * x)]
    r = tighten(route, obs, verify=True)
    assert r.homotopy_verified and abs(r.optimality_gap) < 1e-6


def test_long_route_ten_thousand_vertices():
    rng = np.random.default_rng(8)
    x = np.linspace(0, 1, 10_000)
    route = np.c_[x, 0.5 + 0.3 * np.sin(40 * x)]
    r = tighten(route, rng.random((300, 2)), verify=True)
    assert r.homotopy_verified and abs(r.optimality_gap) < 1e-6


def test_index_reuse_gives_identical_results():
    rng = np.random.default_rng(9)
    obs = rng.random((200, 2))
    idx = ObstacleIndex(obs)
    for s in range(3):
        route = np.random.default_rng(s).random((6, 2))
        a = tighten(route, idx)
        b = tighten(route, obs)
        assert np.array_equal(a.path, b.path)


def test_snapshots_and_histories():
    route = np.c_[np.linspace(0, 1, 20), 0.5 + 0.3 * np.sin(np.arange(20))]
    obs = np.random.default_rng(1).random((30, 2))
    r = tighten(route, obs, schedule="paper", snapshots=(0, 1, 5), max_sweeps=50)
    assert sorted(r.snapshots) == [0, 1, 5]
    assert np.array_equal(r.snapshots[0], route)
    assert len(r.length_history) == r.sweeps + 1
    assert len(r.created_history) == len(r.selected_history) == r.sweeps


def test_deadline_in_the_past_returns_the_input():
    route = np.c_[np.linspace(0, 1, 20), np.sin(np.arange(20))]
    r = tighten(route, np.random.default_rng(1).random((30, 2)), deadline=time.monotonic() - 1)
    assert r.stop_reason == "deadline" and r.sweeps == 0 and not r.converged
    assert np.array_equal(r.path, route)


def test_deadline_stops_a_long_run_with_a_valid_string():
    rng = np.random.default_rng(2)
    obs = rng.random((2000, 2))
    route = np.c_[np.linspace(0, 1, 400), 0.5 + 0.4 * np.sin(np.linspace(0, 60, 400))]
    t0 = time.monotonic()
    r = tighten(route, obs, schedule="paper", epsilon=1e-300, deadline=t0 + 0.3)
    assert r.stop_reason == "deadline"
    assert r.length <= r.input_length
    ref = Reference(obs, route)
    assert ref.signature(r.path) == ref.signature(route)


def test_max_sweeps_stop_reason():
    route = np.c_[np.linspace(0, 1, 20), np.sin(np.arange(20))]
    r = tighten(route, [[0.5, 0.1]], schedule="paper", max_sweeps=3)
    assert r.stop_reason == "max_sweeps" and r.sweeps == 3


def test_paper_schedule_is_far_slower_than_fast():
    # The example: 10 processors, 20 obstacles, beta 0.01, T 5000.
    rng = np.random.default_rng(11)
    obs = rng.random((20, 2))
    route = np.c_[np.linspace(0, 1, 10), 0.5 + 0.35 * np.sin(np.linspace(0, 9, 10))]
    _, exact = shortest_homotopic_path(route, obs)
    paper = tighten(route, obs, schedule="paper", epsilon=1e-300, max_sweeps=4000)
    fast = tighten(route, obs)
    assert fast.length / exact - 1 < 1e-6
    assert fast.sweeps < 50
    # The paper's schedule needs far more sweeps to come within 1e-6.
    within = np.nonzero(paper.length_history / exact - 1 < 1e-6)[0]
    first = int(within[0]) + 1 if len(within) else paper.sweeps + 1
    assert first > 20 * fast.sweeps


# --- bad input -------------------------------------------------------------


@pytest.mark.parametrize(
    ("route", "obstacles", "error", "message"),
    [
        ([[0, 0], [np.nan, 1]], [], NonFiniteError, r"route\[1\] is NaN"),
        ([[0, 0], [1, np.inf]], [], NonFiniteError, r"route\[1\] is infinite"),
        ([[0, 0], [1, 1]], [[0, 0.5], [-np.inf, 0]], NonFiniteError, r"obstacles\[1\] is infinite"),
        ([[0, 0, 0], [1, 1, 1]], [], InvalidShapeError, r"route must have shape \(k, 2\)"),
        ([[0, 0], [1, 1]], [1, 2, 3], InvalidShapeError, r"obstacles must have shape"),
        ([[0, 0]], [], TooFewPointsError, "need at least 2 route points, got 1"),
        ([], [], TooFewPointsError, "need at least 2 route points, got 0"),
        ([["a", "b"], [1, 1]], [], InvalidShapeError, "route must be an array"),
        (
            [[0, 0], [2, 0]],
            [[5, 5], [1, 0]],
            RouteTouchesObstacleError,
            r"obstacle 1 \[1.0, 0.0\] lies on route segment 0",
        ),
    ],
)
def test_bad_input(route, obstacles, error, message):
    with pytest.raises(error, match=message):
        tighten(route, obstacles)
    assert issubclass(error, StonError) and issubclass(error, ValueError)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"beta": 0}, "beta"),
        ({"T": -1}, "T must"),
        ({"epsilon": np.nan}, "epsilon"),
        ({"schedule": "slow"}, "schedule"),
        ({"max_sweeps": -2}, "max_sweeps"),
    ],
)
def test_bad_options(kw, message):
    with pytest.raises(StonError, match=message):
        tighten([[0, 0], [1, 1]], [], **kw)


def test_churn_at_one_end_does_not_starve_the_rest():
    # Found by hypothesis: a processor near three collinear obstacles was
    # replaced by two and one of them retired again every sweep.  With
    # parity recomputed after each pass, that shift kept the processors
    # beyond it from ever being updated, and the run hit max_sweeps 16 %
    # above the shortest length.  Each processor is now visited once a sweep.
    g = [0.1, 0.1 + 0.8 / 3, 0.1 + 1.6 / 3, 0.9]
    grid = np.array([[x, y] for x in g for y in g])
    t = np.linspace(0.1, 0.9, 7)[:, None]
    line = grid[0] + t * (grid[1] - grid[0])
    line = np.nextafter(line, line + np.array([1.0, -1.0]) * (np.arange(7)[:, None] % 3 - 1))
    obs = np.vstack([grid, line])
    route = np.array(
        [
            [-0.08489316, 1.10278686], [0.20219764, 0.69398127], [0.96870981, 1.1674108],
            [0.02712859, 0.49552652], [0.80355799, 0.27600517], [1.12242884, 0.03882253],
            [0.73490419, 0.49466651], [0.42588783, 1.13535438], [0.84186257, 0.0333999],
            [0.90672227, 0.96466116], [0.51856114, -0.16868056], [0.99948055, 0.90920242],
        ]
    )  # fmt: skip
    r = tighten(route, obs, max_sweeps=200)
    ref = Reference(obs, route)
    _, exact = ref.shortest(route)
    assert r.stop_reason == "converged"
    assert ref.signature(r.path) == ref.signature(route)
    assert exact * (1 - 1e-9) <= r.length <= exact * (1 + 1e-6)


def test_barely_convex_placements_do_not_churn():
    # Found by hypothesis: at a hull vertex that was barely convex the new
    # processor landed on the near side of its neighbours' chord, was retired
    # the next sweep and placed again the one after, so the run never
    # converged although the length was exact.  Such placements are dropped.
    g = 0.1 + 0.2 * np.arange(5)
    obs = np.array([[x, y] for x in g for y in g])
    x = np.linspace(-0.1, 1.1, 22)
    y = [
        0.1889671613298316, 0.3690819140099, 0.5455418981211949, 0.7143823383953773,
        0.8414519803522836, 0.8937360510804535, 0.8743586900407568, 0.7418715394884119,
        0.5682261148381648, 0.37144517235179514, 0.23610366308487835, 0.11337553401595249,
        0.12509180314798057, 0.17605589291854237, 0.33222151471226774, 0.5108289702111671,
        0.6940551703910277, 0.8467352518287372, 0.8916357103060231, 0.8710635973861219,
        0.7432438126264354, 0.5972206270708621,
    ]  # fmt: skip
    route = np.c_[x, y]
    r = tighten(route, obs, max_sweeps=300)
    ref = Reference(obs, route)
    _, exact = ref.shortest(route)
    assert r.stop_reason == "converged" and r.sweeps < 20
    assert ref.signature(r.path) == ref.signature(route)
    assert exact * (1 - 1e-9) <= r.length <= exact * (1 + 1e-6)


class _Ticks:
    """A clock that advances one tick per reading, so a deadline at tick n
    stops the run at the n-th deadline check, wherever that falls."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 1.0
        return self.t


@pytest.mark.parametrize("seed", [2, 19])
def test_a_sweep_cut_short_by_the_deadline_is_never_called_converged(monkeypatch, seed):
    # Seeds where a partial sweep once looked quiet: its first pass moved
    # nothing, while the processors it never reached still had work to do.
    rng = np.random.default_rng(seed)
    obs = rng.random((int(rng.integers(5, 300)), 2))
    k = int(rng.integers(3, 60))
    route = np.c_[np.linspace(-0.1, 1.1, k), rng.random(k)]
    full = tighten(route, obs)
    assert full.converged
    _, exact = Reference(obs, route).shortest(route)
    ticks = _Ticks()
    monkeypatch.setattr("ston_core._sweep.time.monotonic", ticks)
    claimed = stopped = 0
    n = 0
    while claimed < 5:  # every cut point up to the converged run, then a few more
        n += 1
        assert n < 10_000
        ticks.t = 0.0
        r = tighten(route, obs, deadline=float(n))
        if r.converged:
            claimed += 1
            assert r.stop_reason == "converged"
            assert r.length == pytest.approx(exact, rel=1e-9)
        else:
            stopped += 1
            assert r.stop_reason == "deadline"
            assert r.length >= exact * (1 - 1e-12)
    assert stopped >= full.sweeps  # the deadline fell at many points, within passes too


def test_measure_gives_the_reported_lengths_and_never_steers():
    route = np.c_[np.linspace(0, 1, 20), np.sin(np.arange(20))]
    obs = np.random.default_rng(4).random((50, 2))

    def measure(p):
        return 2.0 * float(np.sum(np.hypot(*np.diff(p, axis=0).T)))

    plain, doubled = tighten(route, obs), tighten(route, obs, measure=measure)
    assert np.array_equal(plain.path, doubled.path) and plain.sweeps == doubled.sweeps
    assert doubled.length == pytest.approx(2 * plain.length, rel=1e-15)
    assert doubled.input_length == pytest.approx(2 * plain.input_length, rel=1e-15)
    assert np.allclose(doubled.length_history, 2 * plain.length_history, rtol=1e-15)


def test_verify_compares_lengths_by_the_same_measure():
    route = np.c_[np.linspace(0, 1, 20), np.sin(np.arange(20))]
    obs = np.random.default_rng(4).random((50, 2))
    r = tighten(
        route, obs, verify=True, measure=lambda p: 3.0 * float(np.sum(np.hypot(*np.diff(p, axis=0).T)))
    )
    _, exact = Reference(obs, route).shortest(route)
    assert r.exact_length == pytest.approx(3 * exact, rel=1e-12)
    assert abs(r.optimality_gap) < 1e-9
