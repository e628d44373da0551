"""Hostile requests a 30 kB body can make, each a function of a running server.

Shared by ``tests/service/test_attacks.py`` (which asserts on them) and
``bench/attack.py`` (which prints their table).  Every attack returns an
``Outcome``; while it runs, a watcher probes ``/healthz`` and records the
slowest answer, and the worker's peak RSS is read before and after.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import httpx
import numpy as np

from ._server import peak_rss_bytes, rss_bytes

ROUTE = {"type": "LineString", "coordinates": [[13.3880, 52.5160], [13.3905, 52.5185], [13.3930, 52.5160]]}
POINT = {"type": "Point", "coordinates": [13.3905, 52.5170]}


@dataclass
class Outcome:
    name: str
    status: int | str
    seconds: float
    rss_growth_mb: float = 0.0
    healthz_max_s: float = 0.0
    note: str = ""


class HealthWatch:
    """Probes /healthz every 100 ms on its own connection and keeps the slowest answer."""

    def __init__(self, base: str) -> None:
        self.base, self.worst, self.failures = base, 0.0, 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(timeout=10) as c:
            while not self._stop.is_set():
                t = time.monotonic()
                try:
                    c.get(self.base + "/healthz")
                except httpx.HTTPError:
                    self.failures += 1
                self.worst = max(self.worst, time.monotonic() - t)
                self._stop.wait(0.1)

    def __enter__(self) -> HealthWatch:
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join(15)


CLIENT_TIMEOUT_S = 120.0  # how long an attacker waits for an answer


def _post(base: str, path: str, body: dict | bytes) -> tuple[int | str, float, str]:
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    t = time.monotonic()
    try:
        r = httpx.post(
            base + path, content=data, headers={"content-type": "application/json"}, timeout=CLIENT_TIMEOUT_S
        )
    except httpx.TimeoutException:
        return f"no answer in {CLIENT_TIMEOUT_S:g} s", time.monotonic() - t, ""
    return r.status_code, time.monotonic() - t, r.text[:300]


def _reset_peak(pid: int) -> None:
    """Start the process's peak RSS (VmHWM) afresh, so each attack's peak is its own."""
    try:
        with open(f"/proc/{pid}/clear_refs", "w") as f:
            f.write("5")
    except OSError:  # pragma: no cover - not allowed here: the peak then spans earlier attacks too
        pass


def _measured(name: str, base: str, pid: int, fn: Callable[[], tuple[int | str, float, str]]) -> Outcome:
    _reset_peak(pid)
    before = rss_bytes(pid)
    with HealthWatch(base) as hw:
        status, seconds, note = fn()
    grown = (peak_rss_bytes(pid) - before) / 2**20
    return Outcome(name, status, seconds, max(0.0, grown), hw.worst, note)


def star(n: int) -> list[list[float]]:
    """A self-intersecting star polygon of ``n`` vertices near Berlin (every edge crosses most others)."""
    a = 2 * math.pi * np.arange(n) * (n // 2 - 1) / n
    ring = np.c_[13.40 + 0.001 * np.cos(a), 52.52 + 0.0006 * np.sin(a)]
    return [*ring.tolist(), ring[0].tolist()]


def star_polygon(base: str, pid: int, n: int = 1001) -> Outcome:
    # The route arches over the star, so the star is among the features that matter.
    arch = [[13.398, 52.5190], [13.400, 52.5214], [13.402, 52.5190]]
    body = {"route": {"type": "LineString", "coordinates": arch}}
    body["obstacles"] = {"type": "Polygon", "coordinates": [star(n)]}
    return _measured(f"star polygon, {n} vertices", base, pid, lambda: _post(base, "/v1/tighten", body))


def crs_bomb(base: str, pid: int, params: int = 100_000) -> Outcome:
    crs = "+proj=longlat +datum=WGS84 " + " ".join(f"+x{i}={i}" for i in range(params))
    body = {"route": ROUTE, "obstacles": POINT, "crs": crs}
    return _measured(f"CRS of {len(crs) // 1024} kB", base, pid, lambda: _post(base, "/v1/tighten", body))


def _hull(base: str, pid: int, name: str, pts: np.ndarray, deadline_ms: int) -> Outcome:
    body = {
        "points": {"type": "MultiPoint", "coordinates": pts.tolist()},
        "options": {"deadline_ms": deadline_ms},
    }
    return _measured(f"{name}, deadline {deadline_ms} ms", base, pid, lambda: _post(base, "/v1/hull", body))


def near_collinear_hull(base: str, pid: int, n: int = 20_000, deadline_ms: int = 1000) -> Outcome:
    x = np.linspace(0, 0.01, n)
    pts = np.c_[13.40 + x, 52.52 + 1e-9 * np.sin(x * 1e5)]
    return _hull(base, pid, f"hull of {n} near-collinear points", pts, deadline_ms)


def circle_hull(base: str, pid: int, n: int = 50_000, deadline_ms: int = 1000) -> Outcome:
    a = 2 * math.pi * np.arange(n) / n
    pts = np.c_[13.40 + 0.01 * np.cos(a), 52.52 + 0.006 * np.sin(a)]
    return _hull(base, pid, f"hull of {n} points on a circle", pts, deadline_ms)


def route_over_an_arc(base: str, pid: int, n: int = 50_000, deadline_ms: int = 1000) -> Outcome:
    a = np.linspace(0.1, math.pi - 0.1, n)
    arc = np.c_[13.40 + 0.01 * np.cos(a), 52.52 + 0.006 * np.sin(a)]
    route = {"type": "LineString", "coordinates": [[13.385, 52.519], [13.40, 52.53], [13.415, 52.519]]}
    body = {"route": route, "obstacles": {"type": "MultiPoint", "coordinates": arc.tolist()}}
    body["options"] = {"deadline_ms": deadline_ms}
    return _measured(
        f"3-point route over a {n}-point arc, deadline {deadline_ms} ms",
        base,
        pid,
        lambda: _post(base, "/v1/tighten", body),
    )


def verify_big(base: str, pid: int, n: int = 200_000, k: int = 1000, deadline_ms: int = 2000) -> Outcome:
    rng = np.random.default_rng(3)
    obs = np.c_[13.38 + 0.04 * rng.random(n), 52.50 + 0.04 * rng.random(n)]
    x = np.linspace(13.38, 13.42, k)
    route = np.c_[x, 52.52 + 0.015 * np.sin(x * 4000)]
    body = {
        "route": {"type": "LineString", "coordinates": route.tolist()},
        "obstacles": {"type": "MultiPoint", "coordinates": obs.tolist()},
        "options": {"verify": True, "deadline_ms": deadline_ms},
    }
    return _measured(
        f"verify, {n} obstacles, {k}-vertex route, deadline {deadline_ms} ms",
        base,
        pid,
        lambda: _post(base, "/v1/tighten", body),
    )


def clearance_amplified(base: str, pid: int, n: int = 150_000) -> Outcome:
    rng = np.random.default_rng(4)
    obs = np.c_[13.30 + 0.2 * rng.random(n), 52.40 + 0.2 * rng.random(n)]
    route = {"type": "LineString", "coordinates": [[13.29, 52.39], [13.51, 52.61]]}
    body = {"route": route, "obstacles": {"type": "MultiPoint", "coordinates": obs.tolist()}}
    body["options"] = {"clearance_m": 1.0}
    return _measured(f"clearance discs round {n} points", base, pid, lambda: _post(base, "/v1/smooth", body))


def snapshot_flood(base: str, pid: int, k: int = 20_000) -> Outcome:
    x = np.linspace(13.38, 13.42, k)
    route = {"type": "LineString", "coordinates": np.c_[x, 52.52 + 0.001 * np.sin(x * 9000)].tolist()}
    body = {
        "route": route,
        "obstacles": POINT,
        "options": {"snapshots": list(range(200)), "schedule": "paper"},
    }
    return _measured(
        f"200 snapshots of a {k}-vertex route", base, pid, lambda: _post(base, "/v1/tighten", body)
    )


def unknown_crs_echo(base: str, pid: int, size: int = 10_000_000) -> Outcome:
    body = {"route": ROUTE, "obstacles": POINT, "crs": "X" * size}

    def run() -> tuple[int | str, float, str]:
        status, seconds, text = _post(base, "/v1/tighten", body)
        return status, seconds, f"{len(text)} bytes of answer"

    return _measured(f"unknown CRS of {size // 10**6} MB", base, pid, run)


def slow_bodies(base: str, port: int, pid: int, clients: int = 8, wait_s: float = 3.0) -> Outcome:
    """Clients that send headers and '{', then trickle; meanwhile a real request must succeed."""
    socks = []
    head = b"POST /v1/tighten HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n{"
    for _ in range(clients):
        s = socket.create_connection(("127.0.0.1", port))
        s.sendall(head)
        socks.append(s)

    def run() -> tuple[int | str, float, str]:
        time.sleep(0.2)
        status, seconds, _ = _post(base, "/v1/tighten", {"route": ROUTE, "obstacles": POINT})
        # Keep trickling for a while: the body timeout must end each with a 408.
        end = time.monotonic() + wait_s
        answered: set[int] = set()
        while time.monotonic() < end and len(answered) < clients:
            for i, s in enumerate(socks):
                if i in answered:
                    continue
                try:
                    s.sendall(b" ")
                    s.settimeout(0.01)
                    if s.recv(65536).startswith(b"HTTP/1.1 408"):
                        answered.add(i)
                except TimeoutError:
                    pass
                except OSError:
                    answered.add(i)
            time.sleep(0.3)
        for s in socks:
            s.close()
        return status, seconds, f"{len(answered)} of {clients} trickling clients were cut off"

    return _measured(f"{clients} trickling bodies and one real request", base, pid, run)


def idle_connections(base: str, port: int, pid: int, n: int = 200, wait_s: float = 4.0) -> Outcome:
    """Connections that send nothing, and some that send half a header: all must be closed."""
    socks = [socket.create_connection(("127.0.0.1", port)) for _ in range(n)]
    for s in socks[: n // 2]:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        open_ = set(range(n))
        while open_ and time.monotonic() - t < wait_s:
            for i in list(open_):
                socks[i].settimeout(0.01)
                try:
                    if socks[i].recv(1) == b"":
                        open_.discard(i)
                except TimeoutError:
                    pass
                except OSError:
                    open_.discard(i)
        for s in socks:
            s.close()
        return ("closed" if not open_ else f"{len(open_)} open"), time.monotonic() - t, ""

    return _measured(f"{n} idle and half-header connections", base, pid, run)


def hangup_mid_solve(base: str, port: int, pid: int) -> Outcome:
    """A client posts a long solve and hangs up: the server's CPU must stop."""
    rng = np.random.default_rng(5)
    obs = np.c_[13.38 + 0.04 * rng.random(20_000), 52.50 + 0.04 * rng.random(20_000)]
    x = np.linspace(13.38, 13.42, 400)
    route = np.c_[x, 52.52 + 0.015 * np.sin(x * 4000)]
    body = json.dumps(
        {
            "route": {"type": "LineString", "coordinates": route.tolist()},
            "obstacles": {"type": "MultiPoint", "coordinates": obs.tolist()},
            "options": {"schedule": "paper", "epsilon": 1e-12, "deadline_ms": 30_000},
        }
    ).encode()

    def cpu() -> float:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / 100.0

    def run() -> tuple[int | str, float, str]:
        s = socket.create_connection(("127.0.0.1", port))
        s.sendall(
            b"POST /v1/tighten HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            + f"Content-Length: {len(body)}\r\n\r\n".encode()
            + body
        )
        time.sleep(1.5)
        s.close()
        t = time.monotonic()
        time.sleep(1.0)  # the watcher notices within 50 ms; a pass stops within a few processors
        c0 = cpu()
        time.sleep(2.0)
        used = cpu() - c0
        return (
            ("stopped" if used < 0.5 else "still solving"),
            time.monotonic() - t,
            f"{used:.2f} CPU s in 2 s",
        )

    return _measured("client hangs up mid-solve", base, pid, run)


def antimeridian_zigzag(base: str, pid: int, k: int = 20_000) -> Outcome:
    """A route that crosses the antimeridian at every vertex: its cut must not be quadratic."""
    lon = np.where(np.arange(k) % 2 == 0, 179.9999, -179.9999)
    lat = np.linspace(-1.0, 1.0, k)
    body = {"route": {"type": "LineString", "coordinates": np.c_[lon, lat].tolist()}, "obstacles": POINT}
    body["obstacles"] = {"type": "Point", "coordinates": [179.99995, 0.0001]}
    return _measured(
        f"{k}-vertex zigzag over the antimeridian", base, pid, lambda: _post(base, "/v1/tighten", body)
    )


def lone_surrogate(base: str, pid: int, mb: int = 14) -> Outcome:
    """A big body whose only fault is a lone surrogate: one parse, a 400."""
    pad = b'{"route": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}, "x": "' + b"a" * (mb * 2**20)
    body = pad + b'\\ud800"}'
    return _measured(
        f"{mb} MB body with a lone surrogate", base, pid, lambda: _post(base, "/v1/tighten", body)
    )


def unread_response(base: str, port: int, pid: int, wait_s: float = 6.0) -> Outcome:
    """A client that asks for a large answer and never reads it: the server must let go."""
    x = np.linspace(13.38, 13.42, 5000)
    route = {"type": "LineString", "coordinates": np.c_[x, 52.52 + 0.001 * np.sin(x * 9000)].tolist()}
    body = json.dumps(
        {"route": route, "obstacles": POINT, "options": {"snapshots": list(range(150))}}
    ).encode()

    def run() -> tuple[int | str, float, str]:
        s = socket.create_connection(("127.0.0.1", port))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        head = f"POST /v1/tighten HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
        s.sendall(head.encode() + body)
        t = time.monotonic()
        # Never read; wait for the server to close its end.
        s.settimeout(0.2)
        dropped = False
        while time.monotonic() - t < wait_s and not dropped:
            time.sleep(0.5)
            try:
                s.sendall(b"x")  # fails once the server has reset the connection
            except OSError:
                dropped = True
        s.close()
        return ("dropped" if dropped else "still held"), time.monotonic() - t, ""

    return _measured("a large answer the client never reads", base, pid, run)
