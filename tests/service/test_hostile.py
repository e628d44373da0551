"""Bodies no generator sends, against a real uvicorn process: huge, lying and endless.

Each must be answered with a 4xx problem document while the server's
memory stays flat and it keeps answering others.
"""

import socket
import time

import httpx
import pytest

from .._slack import SLACK
from ._server import rss_bytes, start

LIMIT = 20 * 1024 * 1024  # the default STON_MAX_BODY_BYTES


@pytest.fixture(scope="module")
def server():
    srv = start()
    yield srv
    srv.stop()


def _raw(port: int, head: bytes, body_chunks, read_timeout: float = 10.0) -> bytes:
    """Send a request by hand and return what the server answers, up to the end of the status line."""
    with socket.create_connection(("127.0.0.1", port), timeout=read_timeout) as s:
        s.sendall(head)
        try:
            for chunk in body_chunks:
                s.sendall(chunk)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered and closed before we finished: that is the point
        data = b""
        while b"\r\n\r\n" not in data:
            part = s.recv(65536)
            if not part:
                break
            data += part
        return data


def _status(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1])


def test_a_gigabyte_content_length_with_a_short_body_is_413_at_once(server):
    head = (
        b"POST /v1/tighten HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 1073741824\r\n\r\n"
    )
    t = time.monotonic()
    answer = _raw(server.port, head, [b'{"route": '])
    assert _status(answer) == 413, answer[:300]
    assert b"application/problem+json" in answer
    assert time.monotonic() - t < 5 * SLACK  # refused from the header, not after waiting for a gigabyte
    assert httpx.get(server.base + "/healthz").status_code == 200


def test_forty_megabytes_declared_is_413_and_rss_stays_flat(server):
    before = rss_bytes(server.proc.pid)
    size = 40 * 1024 * 1024
    head = (
        b"POST /v1/hull HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        + f"Content-Length: {size}\r\n\r\n".encode()
    )
    chunk = b" " * (1 << 20)
    answer = _raw(server.port, head, (chunk for _ in range(40)))
    assert _status(answer) == 413, answer[:300]
    grown = rss_bytes(server.proc.pid) - before
    assert grown < 8 * 1024 * 1024, f"RSS grew by {grown / 2**20:.1f} MiB"


def test_forty_megabytes_chunked_is_413_after_the_limit_and_memory_is_bounded(server):
    before = rss_bytes(server.proc.pid)
    head = (
        b"POST /v1/tighten HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Transfer-Encoding: chunked\r\n\r\n"
    )
    piece = b" " * (1 << 20)
    chunk = f"{len(piece):x}\r\n".encode() + piece + b"\r\n"
    answer = _raw(server.port, head, (chunk for _ in range(40)))
    assert _status(answer) == 413, answer[:300]
    grown = rss_bytes(server.proc.pid) - before
    # Counted while reading: at most the limit is ever held, never 40 MB.
    assert grown < LIMIT + 8 * 1024 * 1024, f"RSS grew by {grown / 2**20:.1f} MiB"
    assert httpx.get(server.base + "/healthz").status_code == 200


def test_content_length_that_is_not_a_number_is_400(server):
    head = b"POST /v1/hull HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 12abc\r\n\r\n"
    answer = _raw(server.port, head, [b"{}"])
    assert _status(answer) == 400


def test_deep_nesting_over_http_is_400_and_the_server_survives(server):
    r = httpx.post(
        server.base + "/v1/tighten",
        content=b"[" * 200_000,
        headers={"content-type": "application/json"},
        timeout=30,
    )
    assert r.status_code == 400 and r.headers["content-type"] == "application/problem+json"
    assert httpx.get(server.base + "/healthz").status_code == 200
