"""Idle connections cannot take /healthz down (issue 42, H3): at the connection cap, a new
connection closes the one that has waited longest for its request headers, so a probe, which
sends its headers at once, is answered however many connections only wait.  Against a real
uvicorn, with a cap of 20."""

from __future__ import annotations

import socket

import httpx

from . import _server

CAP = 20


def _idle(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=30)
    s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")  # and never the blank line that ends them
    return s


def _closed(s: socket.socket, wait_s: float) -> bool:
    s.settimeout(wait_s)
    try:
        return s.recv(1) == b""
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


def test_healthz_and_readyz_are_answered_past_a_flood_of_idle_connections():
    srv = _server.start({"STON_MAX_CONNECTIONS": str(CAP), "STON_HEADER_TIMEOUT_S": "60"})
    held: list[socket.socket] = []
    try:
        for _ in range(3 * CAP):
            held.append(_idle(srv.port))
        for path in ("/healthz", "/readyz", "/healthz"):
            r = httpx.get(srv.base + path, timeout=30)
            assert r.status_code == 200, (path, r.status_code, r.text)
        # The oldest idle connections were the ones closed (aborted: an end of file or a reset),
        # and the newest is still open: it sent no request, so it is sent nothing.
        assert _closed(held[0], wait_s=30)
        assert not _closed(held[-1], wait_s=0.2)
    finally:
        for s in held:
            s.close()
        log = srv.stop()
    assert "waited longest for request headers" in log
