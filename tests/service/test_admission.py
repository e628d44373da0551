"""The admission design, counted inside the solver: at most k solves at once, the rest in line.

Not a timing test: the solver is wrapped so that each call holds its slot
for a while, and what is asserted is how many ran at once, in which order
they came in, and what the others were told.
"""

from __future__ import annotations

import asyncio
import threading
import time

import httpx
import pytest

import ston_core
from service.pipeline import stages
from service.settings import Settings
from service.web import admission
from service.web.app import create_app
from service.web.schemas import EXAMPLE_TIGHTEN


class Counting:
    """ston_core.tighten, counting the calls running at once and the order they began."""

    def __init__(self, hold_s: float) -> None:
        self.real = ston_core.tighten
        self.hold_s = hold_s
        self.now = self.most = 0
        self.order: list[float] = []
        self._lock = threading.Lock()

    def __call__(self, route, index, **kw):
        with self._lock:
            self.now += 1
            self.most = max(self.most, self.now)
            self.order.append(float(route[1][1] - route[0][1]))  # which request this is
        try:
            time.sleep(self.hold_s)
            return self.real(route, index, **kw)
        finally:
            with self._lock:
                self.now -= 1


def _body(k: int) -> dict:
    """The example request, its middle vertex k decimetres further north, so that the solver
    can tell the requests apart."""
    body = {**EXAMPLE_TIGHTEN, "route": {**EXAMPLE_TIGHTEN["route"]}}
    coords = [list(p) for p in EXAMPLE_TIGHTEN["route"]["coordinates"]]
    coords[1][1] += k * 1e-6
    body["route"]["coordinates"] = coords
    return body


async def _fire(app, n: int, gap_s: float) -> list[httpx.Response]:
    async with httpx.AsyncClient(
        transport=httpx.ASGITransport(app=app), base_url="http://t", timeout=60
    ) as c:

        async def one(k: int) -> httpx.Response:
            await asyncio.sleep(k * gap_s)
            return await c.post("/v1/tighten", json=_body(k))

        return await asyncio.gather(*(one(k) for k in range(n)))


@pytest.mark.parametrize(("slots", "queue", "clients"), [(1, 16, 8), (2, 16, 12), (2, 3, 12)])
def test_at_most_k_solves_run_and_the_rest_wait_in_order_or_get_503(monkeypatch, slots, queue, clients):
    counting = Counting(hold_s=0.15)
    monkeypatch.setattr(stages.ston_core, "tighten", counting)
    app = create_app(
        Settings(max_in_flight=slots, max_queue=queue, max_queue_wait_ms=30_000, data_dir="/tmp/ston-adm")
    )
    got = asyncio.run(_fire(app, clients, gap_s=0.01))
    statuses = [r.status_code for r in got]
    assert counting.most == slots, (counting.most, slots)
    assert set(statuses) <= {200, 503}
    for r in got:
        if r.status_code == 503:
            assert r.headers["retry-after"] == "1" and "waiting" in r.json()["detail"]
    served = statuses.count(200)
    if queue >= clients:
        assert served == clients  # room in line for every one: none refused
    else:
        # The slots and the line hold slots + queue; the rest are told at once.
        assert slots + queue <= served < clients
    # First come, first served: the solver saw them in the order they were sent; with k slots,
    # the k granted together may begin in either order, but none before one sent k places earlier.
    sent_order = sorted(counting.order)
    for i, k in enumerate(sent_order):
        assert k in counting.order[: i + slots], (i, counting.order)


def test_a_request_that_waits_too_long_gets_503_and_the_slot_goes_on(monkeypatch):
    counting = Counting(hold_s=0.5)
    monkeypatch.setattr(stages.ston_core, "tighten", counting)
    app = create_app(Settings(max_in_flight=1, max_queue=8, max_queue_wait_ms=200, data_dir="/tmp/ston-adm"))
    got = asyncio.run(_fire(app, 3, gap_s=0.02))
    assert [r.status_code for r in got] == [200, 503, 503]
    assert counting.most == 1
    adm = app.state.admission
    assert adm.in_flight == 0 and adm.stats()["waiting"] == 0  # nothing leaked


def test_batches_hold_at_most_their_share():
    a = admission.Admission(slots=4, batch_slots=2, queue=8, max_wait_s=1.0)
    stop = lambda: False  # noqa: E731
    until = time.monotonic() + 5
    held = [a.acquire_blocking("batch", stop, until), a.acquire_blocking("batch", stop, until)]
    assert held == [True, True] and a.batches == 2
    # A third batch waits (for 0.2 s, then gives up), while singles still get in.
    assert a.acquire_blocking("batch", stop, time.monotonic() + 0.2) is False
    asyncio.run(a.acquire("single"))
    assert a.in_flight == 3
    a.release("batch")
    assert a.acquire_blocking("batch", stop, until) is True
    assert a.batches == 2 and a.in_flight == 3


def test_default_workers_follow_the_cores_and_each_runs_one_solve(monkeypatch):
    from service import settings
    from service.settings import worker_count

    monkeypatch.setattr(settings, "cores", lambda: 8)
    assert worker_count(Settings()) == 8
    assert worker_count(Settings(workers=3)) == 3
    assert Settings().max_in_flight == 1
    assert settings.cores() >= 1


def test_a_streams_lease_is_given_back_once_from_its_worker_thread():
    a = admission.Admission(slots=1, batch_slots=1, queue=0, max_wait_s=0.05)
    lease = asyncio.run(a.lease())
    assert a.in_flight == 1

    def work() -> None:
        with lease:
            pass
        with lease:  # a second exit (a retry, a double cleanup) gives back nothing more
            pass

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert a.in_flight == 0
    assert asyncio.run(a.lease()) is not None and a.in_flight == 1  # the slot is free again
