"""The third hostile review's attacks: the layer stores, streams and batches, on a running server.

Shared by ``tests/service/test_attacks3.py``, ``tests/layers/test_attacks.py``
and ``bench/attack.py``.  Each takes a server (started with an admin token
``TOKEN``, and PostGIS or GeoPackage behind it) and returns an
:class:`~tests.service._attacks.Outcome` measured as the earlier rounds' are:
status, seconds, the worker's peak RSS growth and the slowest /healthz.
The sizes are scaled to the suite's time from the review's (given in each
docstring); ``bench/attack.py`` can run them larger.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import httpx
import numpy as np

from ._attacks import ROUTE, Outcome, _measured, star

TOKEN = "attack-token"
AUTH = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
JSON = {"Content-Type": "application/json"}


def _squares(n: int, lon0: float, lat0: float, side_deg: float, pitch_deg: float) -> bytes:
    """``n`` small squares on a grid from (lon0, lat0), as a FeatureCollection body."""
    k = math.ceil(math.sqrt(n))
    i, j = np.divmod(np.arange(n), k)
    x0, y0 = lon0 + i * pitch_deg, lat0 + j * pitch_deg
    parts = []
    for a, b in zip(x0.tolist(), y0.tolist(), strict=True):
        c, d = a + side_deg, b + side_deg
        parts.append(
            '{"type":"Feature","properties":{},"geometry":{"type":"Polygon","coordinates":'
            f"[[[{a},{b}],[{c},{b}],[{c},{d}],[{a},{d}],[{a},{b}]]]}}}}"
        )
    return ('{"type":"FeatureCollection","features":[' + ",".join(parts) + "]}").encode()


def _points(n: int, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    xy = np.c_[13.3 + 0.2 * rng.random(n), 52.4 + 0.2 * rng.random(n)]
    parts = [
        f'{{"type":"Feature","id":{k},"properties":{{"k":{k}}},"geometry":{{"type":"Point","coordinates":[{x},{y}]}}}}'
        for k, (x, y) in enumerate(xy.tolist())
    ]
    return ('{"type":"FeatureCollection","features":[' + ",".join(parts) + "]}").encode()


def put(
    base: str, name: str, body: bytes, headers: dict[str, str] | None = None, timeout: float = 300
) -> httpx.Response:
    return httpx.put(
        f"{base}/v1/layers/{name}", content=body, headers={**AUTH, **(headers or {})}, timeout=timeout
    )


def _timed(fn: Callable[[], httpx.Response]) -> tuple[int | str, float, str]:
    t = time.monotonic()
    try:
        r = fn()
    except httpx.TimeoutException:
        return "timeout", time.monotonic() - t, ""
    return r.status_code, time.monotonic() - t, r.text[:300]


# -- High --


def empty_token_write(base: str, pid: int) -> Outcome:
    """An empty STON_ADMIN_TOKEN opened writes to ``Authorization: Bearer`` with nothing after it."""

    def run() -> tuple[int | str, float, str]:
        r = httpx.put(
            f"{base}/v1/layers/open",
            content=_points(3),
            headers={"Authorization": "Bearer", **JSON},
            timeout=30,
        )
        # "Bearer " with its trailing space, which httpx will not send: http.client does.
        import http.client
        from urllib.parse import urlsplit

        u = urlsplit(base)
        conn = http.client.HTTPConnection(u.hostname, u.port, timeout=30)
        conn.request("DELETE", "/v1/layers/open", headers={"Authorization": "Bearer "})
        d = conn.getresponse().status
        conn.close()
        return r.status_code, 0.0, f"PUT {r.status_code}, DELETE {d}"

    return _measured("writes with an empty token", base, pid, run)


def concurrent_puts(base: str, pid: int, rounds: int = 12) -> Outcome:
    """Two PUTs of one layer at once (and a DELETE in every third round) must never leave
    the layer unreadable or lose an acknowledged write.  (Review: 6 of 30 rounds broke it.)"""
    bodies = [_squares(300, 13.40, 52.50, 1e-4, 3e-4), _squares(300, 13.40, 52.50, 1.2e-4, 3e-4)]
    # Up a gap between columns of squares, along a gap between rows, and down another.
    gaps = [[13.4002, 52.4995], [13.4002, 52.5032], [13.4032, 52.5032], [13.4032, 52.4995]]
    route = {"type": "LineString", "coordinates": gaps}

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        broken: list[str] = []
        statuses: list[int] = []
        for k in range(rounds):
            got: dict[str, httpx.Response] = {}

            def do(key: str, fn: Callable[[], httpx.Response], got: dict[str, httpx.Response] = got) -> None:
                got[key] = fn()

            jobs = [
                threading.Thread(target=do, args=(f"put{i}", lambda b=b: put(base, "race", b)))
                for i, b in enumerate(bodies)
            ]
            if k % 3 == 2:
                jobs.append(
                    threading.Thread(
                        target=do,
                        args=(
                            "delete",
                            lambda: httpx.delete(f"{base}/v1/layers/race", headers=AUTH, timeout=60),
                        ),
                    )
                )
            for j in jobs:
                j.start()
            for j in jobs:
                j.join()
            statuses += [r.status_code for r in got.values()]
            meta = httpx.get(f"{base}/v1/layers/race", timeout=30)
            acked = {
                r.json()["version"] for key, r in got.items() if key.startswith("put") and r.status_code < 300
            }
            if meta.status_code == 200:
                if meta.json()["version"] not in acked and "delete" not in got:
                    broken.append(f"round {k}: version in force was no acknowledged write")
                tight = httpx.post(
                    f"{base}/v1/tighten", json={"route": route, "obstacles": {"layer": "race"}}, timeout=60
                )
                feats = httpx.get(f"{base}/v1/layers/race/features", params={"limit": 10}, timeout=60)
                if tight.status_code != 200 or feats.status_code != 200:
                    broken.append(f"round {k}: tighten {tight.status_code}, features {feats.status_code}")
            elif meta.status_code != 404 or "delete" not in got:
                broken.append(f"round {k}: GET answered {meta.status_code}")
        worst = max(statuses)
        status: int | str = worst if worst >= 500 else ("consistent" if not broken else "broken")
        return (
            status,
            time.monotonic() - t,
            "; ".join(broken[:3]) or f"{rounds} rounds, statuses {sorted(set(statuses))}",
        )

    return _measured(f"{rounds} rounds of two PUTs at once (and DELETEs)", base, pid, run)


def _wiggle(k: int, options: dict) -> bytes:
    """A tighten body: a ``k``-vertex route wiggling through Berlin past one point obstacle."""
    x = np.linspace(13.38, 13.42, k)
    return json.dumps(
        {
            "route": {
                "type": "LineString",
                "coordinates": np.c_[x, 52.52 + 0.001 * np.sin(x * 9000)].tolist(),
            },
            "obstacles": {"type": "Point", "coordinates": [13.40, 52.5205]},
            "options": options,
        }
    ).encode()


def slow_stream_readers(
    base: str, pid: int, clients: int = 3, k: int = 20_000, rate: int = 40_000, read_s: float = 4.0
) -> Outcome:
    """Clients reading a paper-schedule stream of a ``k``-vertex route at ``rate`` bytes a
    second.  (Review: 3 at 40 KB/s took a worker from 159 MB to 1.09 GB.)"""
    body = _wiggle(k, {"schedule": "paper", "max_sweeps": 400, "deadline_ms": 20_000})

    def reader(out: list[int]) -> None:
        got = 0
        t = time.monotonic()
        with httpx.stream(
            "POST",
            f"{base}/v1/tighten",
            content=body,
            headers={"Accept": "application/geo+json-seq", **JSON},
            timeout=60,
        ) as r:
            for chunk in r.iter_raw(4096):
                got += len(chunk)
                time.sleep(len(chunk) / rate)
                if time.monotonic() - t > read_s:
                    break
        out.append(got)

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        got: list[int] = []
        threads = [threading.Thread(target=reader, args=(got,)) for _ in range(clients)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        ok = httpx.post(
            f"{base}/v1/tighten",
            json={"route": ROUTE, "obstacles": {"type": "MultiPoint", "coordinates": []}},
            timeout=30,
        )
        return ok.status_code, time.monotonic() - t, f"{clients} readers got {sum(got) // 1024} kB in all"

    return _measured(f"{clients} stream readers at {rate // 1000} kB/s", base, pid, run)


def wide_fetch(base: str, pid: int, n: int = 60_000, parallel: int = 8) -> Outcome:
    """A 3-point route whose grown hull spans thousands of a dense layer's tiles, with
    ``deadline_ms: 1``, ``parallel`` at once, then one request naming the layer 16 times.
    (Review, 3e5 squares: 2.3 s and +330 MB each; 8 at once 18.8 s and +2.1 GB.)"""
    route = {"type": "LineString", "coordinates": [[13.0, 52.0], [13.5, 52.49], [14.0, 52.0]]}

    def one(obstacles: Any) -> httpx.Response:
        return httpx.post(
            f"{base}/v1/tighten",
            json={"route": route, "obstacles": obstacles, "options": {"deadline_ms": 1}},
            timeout=120,
        )

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        got: list[int] = []
        threads = [
            threading.Thread(target=lambda: got.append(one({"layer": "dense"}).status_code))
            for _ in range(parallel)
        ]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        many = one([{"layer": "dense"}] * 16)
        statuses = sorted({*got, many.status_code})
        return (
            statuses[-1],
            time.monotonic() - t,
            f"statuses {statuses}: {many.json().get('detail', '')[:200]}",
        )

    return _measured(
        f"{parallel} wide fetches of a {n}-square layer, then one naming it 16 times", base, pid, run
    )


def store_dense(base: str, n: int = 60_000) -> None:
    """The layer ``wide_fetch`` reads: ``n`` squares 11 m apart over the route's hull."""
    r = put(base, "dense", _squares(n, 13.0, 52.0, 5e-5, 1e-4 * math.sqrt(250_000 / n) * 4))
    assert r.status_code in (200, 201), r.text


def import_points(base: str, pid: int, n: int = 100_000) -> Outcome:
    """A PUT of ``n`` point features.  (Review: 5e5 points, 48 MB, peaked at 4.84 GB.)"""
    body = _points(n)

    def run() -> tuple[int | str, float, str]:
        s, sec, text = _timed(lambda: put(base, "points", body))
        return s, sec, f"{len(body) / 2**20:.1f} MB body; {text[:80]}"

    return _measured(f"PUT of {n} points", base, pid, run)


# -- Medium --


def star_import(base: str, pid: int, n: int = 151) -> Outcome:
    """A layer holding one self-crossing ``n``-point star.  (Review: 28.6 s for 151 points.)"""
    body = json.dumps(
        {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "properties": {},
                    "geometry": {"type": "Polygon", "coordinates": [star(n)]},
                }
            ],
        }
    ).encode()
    return _measured(f"PUT of a {n}-point star", base, pid, lambda: _timed(lambda: put(base, "star", body)))


def huge_feature_reads(base: str, pid: int, vertices: int = 300_000, parallel: int = 4) -> Outcome:
    """``parallel`` anonymous /features reads of a layer holding one ``vertices``-vertex line.
    (Review: 4 reads of a 2e6-vertex feature took a worker to 2.6 GB.)"""

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        got: list[int] = []

        def read() -> None:
            got.append(httpx.get(f"{base}/v1/layers/huge/features", timeout=120).status_code)

        threads = [threading.Thread(target=read) for _ in range(parallel)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        return max(got), time.monotonic() - t, f"statuses {sorted(got)}"

    return _measured(f"{parallel} reads of a {vertices}-vertex feature", base, pid, run)


def store_huge(base: str, vertices: int = 300_000) -> None:
    x = np.linspace(13.0, 13.5, vertices)
    line = np.c_[x, 52.0 + 0.01 * np.sin(x * 300)].tolist()
    body = json.dumps(
        {
            "type": "FeatureCollection",
            "features": [
                {"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": line}}
            ],
        }
    ).encode()
    r = put(base, "huge", body)
    assert r.status_code in (200, 201), r.text


def stream_flood(base: str, pid: int, k: int = 5_000) -> Outcome:
    """A stream of a ``k``-vertex route every sweep for 700 sweeps: frames must count against
    STON_MAX_SNAPSHOT_VERTICES.  (Review: a 666 KB request streamed 143 MB.)"""
    body = _wiggle(k, {"schedule": "paper", "max_sweeps": 700, "epsilon": 1e-12})

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        vertices = 0
        with httpx.stream(
            "POST",
            f"{base}/v1/tighten",
            content=body,
            headers={"Accept": "application/geo+json-seq", **JSON},
            timeout=120,
        ) as r:
            status = r.status_code
            buf = b""
            for chunk in r.iter_bytes():
                buf += chunk
                while b"\n" in buf:
                    text, buf = buf.split(b"\n", 1)
                    rec = json.loads(text[1:])
                    if "sweep" in rec["properties"]:
                        vertices += len(rec["geometry"]["coordinates"])
        return status, time.monotonic() - t, f"{vertices} vertices streamed in frames"

    return _measured(f"streaming every sweep of a {k}-vertex route", base, pid, run)


def batch_snapshots(base: str, pid: int, routes: int = 40, k: int = 2_000) -> Outcome:
    """A batch of ``routes`` routes of ``k`` vertices each asking 100 snapshots: the answer's
    snapshots must count together.  (Review: a 9.7 MB batch answered 148 MB, peaked at 993 MB.)"""
    x = np.linspace(13.38, 13.42, k)
    feats = [
        {
            "type": "Feature",
            "properties": {},
            "geometry": {
                "type": "LineString",
                "coordinates": np.c_[x, 52.52 + 1e-4 * j + 0.001 * np.sin(x * 9000)].tolist(),
            },
        }
        for j in range(routes)
    ]
    body = json.dumps(
        {
            "routes": {"type": "FeatureCollection", "features": feats},
            "obstacles": {"type": "Point", "coordinates": [13.40, 52.53]},
            "options": {"snapshots": list(range(100)), "schedule": "paper", "max_sweeps": 100},
        }
    ).encode()

    def run() -> tuple[int | str, float, str]:
        s, sec, _ = _timed(
            lambda: httpx.post(f"{base}/v1/tighten/batch", content=body, headers=JSON, timeout=300)
        )
        r = httpx.post(f"{base}/v1/tighten/batch", content=body, headers=JSON, timeout=300)
        snaps = sum(
            len(sn["coordinates"])
            for f in r.json()["features"]
            for sn in (f["properties"].get("diagnostics") or {}).get("snapshots") or []
        )
        return s, sec, f"{len(r.content) / 2**20:.1f} MB answer, {snaps} snapshot vertices"

    return _measured(f"a batch of {routes} routes asking 100 snapshots each", base, pid, run)


def batches_and_singles(base: str, pid: int, batches: int = 4, singles: int = 12) -> Outcome:
    """As many long batches as there are slots, and single requests beside them: every single
    must be answered.  (Review: 54 of 54 singles got 503 for the whole batch deadline.)"""
    rng = np.random.default_rng(9)
    obs = np.c_[13.38 + 0.04 * rng.random(4000), 52.50 + 0.04 * rng.random(4000)].tolist()
    x = np.linspace(13.38, 13.42, 200)
    feats = [
        {
            "type": "Feature",
            "properties": {},
            "geometry": {
                "type": "LineString",
                "coordinates": np.c_[x, 52.52 + 0.01 * np.sin(x * 400 + j)].tolist(),
            },
        }
        for j in range(30)
    ]
    batch = json.dumps(
        {
            "routes": {"type": "FeatureCollection", "features": feats},
            "obstacles": {"type": "MultiPoint", "coordinates": obs},
            "deadline_ms": 8000,
        }
    ).encode()
    single = {"route": ROUTE, "obstacles": {"type": "Point", "coordinates": [13.3905, 52.5170]}}

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        bt = [
            threading.Thread(
                target=lambda: httpx.post(
                    f"{base}/v1/tighten/batch", content=batch, headers=JSON, timeout=120
                )
            )
            for _ in range(batches)
        ]
        for th in bt:
            th.start()
        time.sleep(0.5)
        got = []
        for _ in range(singles):
            got.append(httpx.post(f"{base}/v1/tighten", json=single, timeout=30).status_code)
            time.sleep(0.1)
        for th in bt:
            th.join()
        ok = got.count(200)
        return (
            ("served" if ok == singles else f"{singles - ok} refused"),
            time.monotonic() - t,
            f"singles {got}",
        )

    return _measured(f"{singles} single requests beside {batches} batches", base, pid, run)


def inline_stars(base: str, pid: int, n: int = 4000) -> Outcome:
    """``n`` inline 45-point stars beside the route: the repair budget is the request's.
    (Review: 48 s of CPU before a 422.)"""
    feats = []
    for j in range(n):
        s = (np.asarray(star(45)) - [13.40, 52.52]) * 0.05 + [
            13.3885 + 1e-5 * (j % 60),
            52.5162 + 1e-5 * (j // 60),
        ]
        feats.append(
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [s.tolist()]},
            }
        )
    body = json.dumps(
        {"route": ROUTE, "obstacles": {"type": "FeatureCollection", "features": feats}}
    ).encode()
    return _measured(
        f"{n} inline stars",
        base,
        pid,
        lambda: _timed(lambda: httpx.post(f"{base}/v1/tighten", content=body, headers=JSON, timeout=120)),
    )


def features_while_replaced(base: str, pid: int, rounds: int = 10) -> Outcome:
    """Paging /features while the layer is replaced again and again: never a 500.
    (Review: 500 VersionGone on both stores.)"""
    bodies = [_squares(2000, 13.40, 52.50, 1e-4, 3e-4), _squares(2000, 13.40, 52.50, 1.1e-4, 3e-4)]

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        stop = threading.Event()
        seen: list[int] = []

        def reader() -> None:
            while not stop.is_set():
                url = f"{base}/v1/layers/flip/features?limit=200"
                while url and not stop.is_set():
                    r = httpx.get(url if url.startswith("http") else base + url, timeout=60)
                    seen.append(r.status_code)
                    if r.status_code != 200:
                        break
                    nxt = [link["href"] for link in r.json()["links"] if link["rel"] == "next"]
                    url = nxt[0] if nxt else ""

        put(base, "flip", bodies[1])
        th = threading.Thread(target=reader)
        th.start()
        for k in range(rounds):
            put(base, "flip", bodies[k % 2])
        stop.set()
        th.join()
        return max(seen), time.monotonic() - t, f"{len(seen)} pages, statuses {sorted(set(seen))}"

    return _measured(f"paging /features through {rounds} replacements", base, pid, run)


def pool_exhaustion(base: str, pid: int, readers: int = 12) -> Outcome:
    """More concurrent layer reads than the PostGIS pool has connections: busy, not down.
    (Review: 4 connections, 12 readers: 'store unreachable' and /readyz 'degraded'.)"""

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        got: list[int] = []
        ready: list[str] = []

        def read() -> None:
            got.append(
                httpx.get(f"{base}/v1/layers/huge/features", params={"limit": 1}, timeout=60).status_code
            )

        threads = [threading.Thread(target=read) for _ in range(readers)]
        for th in threads:
            th.start()
        ready.append(httpx.get(f"{base}/readyz", timeout=30).json()["status"])
        for th in threads:
            th.join()
        return max(got), time.monotonic() - t, f"statuses {sorted(set(got))}, readyz {ready}"

    return _measured(f"{readers} concurrent layer reads", base, pid, run)
