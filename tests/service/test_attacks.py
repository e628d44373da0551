"""The hostile review's attacks against a real uvicorn, each bounded and measured.

Every answer must come within twice its deadline plus half a second, with
worker RSS growth under 300 MB, while /healthz answers within a second, and
never as a 5xx.  ``bench/attack.py`` prints the same attacks as a table.
"""

from __future__ import annotations

import pytest

from .._slack import SLACK
from . import _attacks as A
from ._server import start

RSS_MB = 300
HEALTHZ_S = 1.0
ENV = {"STON_HEADER_TIMEOUT_S": "1", "STON_BODY_TIMEOUT_S": "2", "STON_WRITE_TIMEOUT_S": "2"}


@pytest.fixture(scope="module")
def server():
    srv = start(ENV)
    yield srv
    srv.stop()


def _bounded(o: A.Outcome, seconds: float) -> None:
    assert o.seconds < seconds * SLACK, o
    assert o.rss_growth_mb < RSS_MB, o
    assert o.healthz_max_s < HEALTHZ_S * SLACK, o
    assert not (isinstance(o.status, int) and o.status >= 500), o


@pytest.mark.parametrize(
    ("attack", "status", "seconds"),
    [
        (A.star_polygon, 422, 2.0),
        (A.crs_bomb, 422, 1.0),
        (A.unknown_crs_echo, 422, 2.0),
        (A.clearance_amplified, 422, 3.0),
        (A.snapshot_flood, 422, 2.0),
    ],
    ids=["star-polygon", "crs-bomb", "crs-echo", "clearance-amplified", "snapshot-flood"],
)
def test_bounded_input_is_refused_quickly(server, attack, status, seconds):
    o = attack(server.base, server.proc.pid)
    assert o.status == status, o
    _bounded(o, seconds)


def test_an_unknown_crs_is_not_echoed(server):
    o = A.unknown_crs_echo(server.base, server.proc.pid)
    assert int(o.note.split()[0]) < 1000, o


@pytest.mark.parametrize(
    ("attack", "deadline_s"),
    [(A.near_collinear_hull, 1.0), (A.circle_hull, 1.0), (A.route_over_an_arc, 1.0), (A.verify_big, 2.0)],
    ids=["near-collinear-hull", "circle-hull", "route-over-arc", "verify"],
)
def test_the_deadline_bounds_every_stage(server, attack, deadline_s):
    o = attack(server.base, server.proc.pid)
    assert o.status == 200, o
    _bounded(o, 2 * deadline_s + 0.5)


def test_trickling_bodies_take_no_solve_slot_and_are_cut_off(server):
    o = A.slow_bodies(server.base, server.port, server.proc.pid)
    assert o.status == 200 and o.seconds < 2.0 * SLACK, o  # the real request did not wait for them
    assert o.note.startswith("8 of 8"), o
    _bounded(o, 5.0)


def test_idle_and_half_header_connections_are_closed(server):
    o = A.idle_connections(server.base, server.port, server.proc.pid)
    assert o.status == "closed", o
    _bounded(o, 4.0)


def test_a_client_hanging_up_stops_the_work():
    server = start(ENV)  # its own, so its log holds this request alone
    try:
        o = A.hangup_mid_solve(server.base, server.port, server.proc.pid)
    finally:
        log = server.stop()
    assert o.status == "stopped", o
    _bounded(o, 5.0)
    gone = [line for line in log.splitlines() if '"status":499' in line]
    assert len(gone) == 1 and "Traceback" not in log, log[-3000:]


def test_an_antimeridian_zigzag_is_cut_in_linear_time(server):
    o = A.antimeridian_zigzag(server.base, server.proc.pid)
    assert o.status == 200, o
    _bounded(o, 5.0)


def test_a_lone_surrogate_is_parsed_once(server):
    o = A.lone_surrogate(server.base, server.proc.pid)
    assert o.status == 400, o
    _bounded(o, 2.0)


def test_a_client_that_never_reads_is_dropped(server):
    o = A.unread_response(server.base, server.port, server.proc.pid)
    assert o.status == "dropped", o
    _bounded(o, 8.0)
