"""The third hostile review's stream, batch and HTTP attacks against a real uvicorn.

Each asserts the status, the time to answer, the worker's RSS growth (under
300 MB) and the slowest /healthz during the attack (under 0.5 s), and no
5xx.  The layer attacks, on both stores, are ``tests/layers/test_attacks.py``.
"""

from __future__ import annotations

import json
import tempfile
import threading
import time

import httpx
import pytest

from .._slack import SLACK
from . import _attacks3 as A
from ._server import start

RSS_MB = 300
HEALTHZ_S = 0.5


@pytest.fixture(scope="module")
def server():
    srv = start({"STON_ADMIN_TOKEN": A.TOKEN, "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-attack-")})
    yield srv
    srv.stop()


def _bounded(o, seconds: float) -> None:
    assert o.seconds < seconds * SLACK, o
    assert o.rss_growth_mb < RSS_MB, o
    assert o.healthz_max_s < HEALTHZ_S * SLACK, o
    assert not (isinstance(o.status, int) and o.status >= 500), o


def test_an_empty_token_opens_no_writes():
    srv = start({"STON_ADMIN_TOKEN": "", "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-attack-")})
    try:
        o = A.empty_token_write(srv.base, srv.proc.pid)
    finally:
        log = srv.stop()
    assert o.status == 403 and o.note == "PUT 403, DELETE 403", o
    assert "STON_ADMIN_TOKEN is set but empty" in log, log[-2000:]


def test_slow_stream_readers_hold_no_frames(server):
    o = A.slow_stream_readers(server.base, server.proc.pid)
    assert o.status == 200, o
    _bounded(o, 20.0)


def test_stream_frames_count_against_the_snapshot_limit():
    srv = start({"STON_MAX_SNAPSHOT_VERTICES": "200000"})
    try:
        o = A.stream_flood(srv.base, srv.proc.pid)
    finally:
        srv.stop()
    assert o.status == 200, o
    assert int(o.note.split()[0]) <= 200_000, o
    _bounded(o, 30.0)


def test_a_batch_counts_its_snapshots_together():
    srv = start({"STON_MAX_SNAPSHOT_VERTICES": "300000"})
    try:
        o = A.batch_snapshots(srv.base, srv.proc.pid)
    finally:
        srv.stop()
    assert o.status == 200, o
    snaps = int(o.note.split(", ")[1].split()[0])
    assert snaps <= 300_000, o
    _bounded(o, 60.0)


def test_batches_leave_single_requests_served():
    srv = start({"STON_MAX_IN_FLIGHT": "2", "STON_MAX_QUEUE_WAIT_MS": "5000"})
    try:
        o = A.batches_and_singles(srv.base, srv.proc.pid)
    finally:
        srv.stop()
    assert o.status == "served", o
    _bounded(o, 60.0)


def test_the_repair_budget_is_the_requests(server):
    o = A.inline_stars(server.base, server.proc.pid)
    assert o.status == 422, o
    _bounded(o, 5.0)


def test_a_streamed_batch_gives_its_slot_back_at_its_deadline():
    """A streamed batch with a 1.5 s deadline and a slow reader: a single request after
    the deadline finds the slot free, not held by the batch's reader."""
    srv = start({"STON_MAX_IN_FLIGHT": "1", "STON_MAX_QUEUE_WAIT_MS": "500"})
    try:
        x = [13.38 + 0.0002 * k for k in range(200)]
        feats = [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[v, 52.52 + 0.001 * ((k + j) % 7)] for k, v in enumerate(x)],
                },
            }
            for j in range(500)
        ]
        obs = {"type": "MultiPoint", "coordinates": [[13.38 + 0.0001 * k, 52.5235] for k in range(400)]}
        body = json.dumps(
            {
                "routes": {"type": "FeatureCollection", "features": feats},
                "obstacles": obs,
                "deadline_ms": 1500,
            }
        ).encode()
        stop = threading.Event()

        def slow() -> None:
            with httpx.stream(
                "POST",
                f"{srv.base}/v1/tighten/batch",
                content=body,
                headers={"Accept": "application/geo+json-seq", **A.JSON},
                timeout=60,
            ) as r:
                for _ in r.iter_raw(256):
                    if stop.wait(0.5):
                        return

        th = threading.Thread(target=slow)
        th.start()
        time.sleep(2.5)  # past the batch's deadline, its reader still reading slowly
        r = httpx.post(
            f"{srv.base}/v1/tighten",
            json={"route": A.ROUTE, "obstacles": {"type": "MultiPoint", "coordinates": []}},
            timeout=30,
        )
        stop.set()
        th.join(30)
        assert r.status_code == 200, r.text
    finally:
        srv.stop()


def test_security_headers_on_every_answer(server):
    base = server.base
    for method, path in (
        ("GET", "/healthz"),
        ("GET", "/v1"),
        ("POST", "/v1/tighten"),
        ("GET", "/nowhere"),
        ("DELETE", "/healthz"),
    ):
        r = httpx.request(method, base + path, content=b"{", headers=A.JSON)
        h = r.headers
        assert h["x-content-type-options"] == "nosniff", path
        assert "frame-ancestors 'none'" in h["content-security-policy"], path
        assert h["referrer-policy"] == "no-referrer", path
        assert "default-src 'none'" in h["content-security-policy"], path
    page = httpx.get(base + "/docs")
    if page.status_code == 200:
        csp = page.headers["content-security-policy"]
        assert "script-src 'self'" in csp and "unsafe-inline" not in csp.split("script-src")[1].split(";")[0]
        assert "<script>" not in page.text  # no inline script for the policy to forbid
    gone = httpx.request("DELETE", base + "/v1/layers/x/features")
    assert gone.status_code == 405 and gone.headers["allow"] == "GET", gone.headers
    assert httpx.request("POST", base + "/v1/layers/x").headers["allow"] == "GET, PUT, DELETE"
