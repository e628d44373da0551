"""Overload, graceful shutdown, worker recycling and tiny deadlines, against real uvicorn processes."""

import asyncio
import signal
import threading
import time

import httpx
import numpy as np
import pytest

from service.web.schemas import EXAMPLE_TIGHTEN

from ._server import start


def _busy(deadline_ms: int) -> dict:
    """A request that runs until its deadline (the paper schedule on 20k obstacles)."""
    rng = np.random.default_rng(1)
    x = np.linspace(0, 1000, 300)
    return {
        "route": {"type": "LineString", "coordinates": np.c_[x, 500 + 400 * np.sin(x / 15)].tolist()},
        "obstacles": {"type": "MultiPoint", "coordinates": (rng.random((20000, 2)) * 1000).tolist()},
        "crs": "EPSG:32633",
        "options": {"schedule": "paper", "deadline_ms": deadline_ms, "max_sweeps": 10**6},
    }


def test_eight_times_the_in_flight_limit_gives_only_200_or_503():
    srv = start({"STON_MAX_IN_FLIGHT": "2"})
    try:
        body = _busy(800)

        async def fire():
            async with httpx.AsyncClient(base_url=srv.base, timeout=60) as c:
                return await asyncio.gather(*(c.post("/v1/tighten", json=body) for _ in range(16)))

        answers = asyncio.run(fire())
        codes = sorted(r.status_code for r in answers)
        assert set(codes) <= {200, 503}, codes
        assert 200 in codes and 503 in codes, codes
        for r in answers:
            if r.status_code == 503:
                assert r.headers["content-type"] == "application/problem+json"
                assert int(r.headers["retry-after"]) >= 1
        # Refusals are immediate: the server still answers at once afterwards.
        assert httpx.get(srv.base + "/healthz", timeout=2).status_code == 200
    finally:
        srv.stop()


def test_sigterm_lets_requests_in_flight_finish_and_refuses_new_ones():
    srv = start()
    try:
        result: list[httpx.Response] = []
        t = threading.Thread(
            target=lambda: result.append(httpx.post(srv.base + "/v1/tighten", json=_busy(2500), timeout=60))
        )
        t.start()
        time.sleep(1.0)  # the request is being solved
        srv.proc.send_signal(signal.SIGTERM)
        time.sleep(0.3)
        with pytest.raises(httpx.ConnectError):
            httpx.get(srv.base + "/healthz", timeout=2)
        t.join(30)
        assert result and result[0].status_code == 200
        assert result[0].json()["properties"]["diagnostics"]["stop_reason"] == "deadline"
        # uvicorn exits by re-raising the signal once the shutdown is complete.
        assert srv.proc.wait(30) in (0, -signal.SIGTERM)
    finally:
        srv.stop()


def _worker_pids(ppid: int) -> set[int]:
    from pathlib import Path

    kids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == ppid:
            kids.add(int(stat.parent.name))
    return kids


def test_workers_are_recycled_after_the_request_limit():
    srv = start({"STON_WORKERS": "2", "STON_LIMIT_MAX_REQUESTS": "5"})
    try:
        # The supervisor spawns two workers, plus multiprocessing's resource tracker.
        first = _worker_pids(srv.proc.pid)
        ok = 0
        for _ in range(40):
            try:
                r = httpx.post(srv.base + "/v1/tighten", json=EXAMPLE_TIGHTEN, timeout=30)
                ok += r.status_code == 200
            except httpx.TransportError:
                time.sleep(0.2)  # a worker was between lives; the next call finds the other
        later = set()
        for _ in range(100):
            later = _worker_pids(srv.proc.pid)
            if later - first:
                break
            time.sleep(0.1)
        assert ok >= 30, ok
        assert later - first, "no worker was replaced"
        # A worker between lives takes a moment to import numpy and friends.
        for _ in range(40):
            try:
                if httpx.get(srv.base + "/healthz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.5)
        else:
            raise AssertionError("/healthz did not answer after the workers were recycled")
    finally:
        srv.stop()


def test_a_deadline_too_short_for_one_sweep_returns_the_input_route():
    srv = start()
    try:
        body = _busy(1)
        r = httpx.post(srv.base + "/v1/tighten", json=body, timeout=30)
        assert r.status_code == 200, r.text
        props = r.json()["properties"]
        assert props["diagnostics"]["stop_reason"] == "deadline"
        got = np.array(r.json()["geometry"]["coordinates"])
        sent = np.array(body["route"]["coordinates"])
        if props["diagnostics"]["sweeps"] == 0:
            np.testing.assert_array_equal(got, sent)
        assert props["length_m"] <= props["input_length_m"] * (1 + 1e-12)
    finally:
        srv.stop()
