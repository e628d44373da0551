"""The fourth hostile review's attacks on a running server: floods, plans, jobs and contracts.

Used by ``bench/attack.py --round 4``, which runs each against a fresh ``python -m service``
of this checkout or of an older one (``--repo``), and prints one line per finding with the
figure the review measured.  The sizes are the review's, scaled where a figure does not need
them (each docstring says which).
"""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import httpx
import numpy as np

from ._attacks import Outcome, _measured

EX = Path(__file__).resolve().parents[2] / "examples"
TOKEN = "attack-token"


def idle_flood(base: str, port: int, pid: int, n: int = 1100, probes: int = 30) -> Outcome:
    """H3: ``n`` connections that never finish their headers, then ``probes`` /healthz probes
    (the review: 1100 connections, /healthz 503 on 116 of 117 probes).  The server runs with
    ``STON_MAX_CONNECTIONS=1000``, its default."""
    socks = []
    for _ in range(n):
        try:
            s = socket.create_connection(("127.0.0.1", port), timeout=10)
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
            socks.append(s)
        except OSError:
            break

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        failed = 0
        for _ in range(probes):
            try:
                r = httpx.get(base + "/healthz", timeout=10)
                failed += r.status_code != 200
            except httpx.HTTPError:
                failed += 1
        for s in socks:
            s.close()
        return f"{failed}/{probes} probes failed", time.monotonic() - t, f"{len(socks)} idle connections"

    return _measured(f"H3: /healthz past {n} idle connections", base, pid, run)


def houses_plan(houses: int) -> dict:
    """A plan from corner to corner across ``houses`` inline squares in rows, in lon/lat."""
    k = int(np.ceil(np.sqrt(houses)))
    i, j = np.divmod(np.arange(houses), k)
    x0, y0 = 13.30 + i * 2e-4, 52.40 + j * 2e-4
    feats = [
        {
            "type": "Feature",
            "properties": {},
            "geometry": {
                "type": "Polygon",
                "coordinates": [[[a, b], [a + 1e-4, b], [a + 1e-4, b + 1e-4], [a, b + 1e-4], [a, b]]],
            },
        }
        for a, b in zip(x0.tolist(), y0.tolist(), strict=True)
    ]
    span = k * 2e-4
    return {
        "from": [13.30 - 5e-5, 52.40 - 5e-5],
        "to": [13.30 + span, 52.40 + span],
        "obstacles": {"type": "FeatureCollection", "features": feats},
    }


def plan_deadline(base: str, pid: int, houses: int = 20_000, deadline_ms: int = 500) -> Outcome:
    """M1: a plan across ``houses`` inline squares with ``deadline_ms`` (the review: 8 MB and
    500 ms, answered after 9.6 s)."""
    body = {**houses_plan(houses), "options": {"deadline_ms": deadline_ms}}
    raw = json.dumps(body).encode()
    note = f"{len(raw) / 2**20:.1f} MB, deadline {deadline_ms} ms"
    return _measured(
        f"M1: /v1/route of {houses} houses, deadline {deadline_ms} ms",
        base,
        pid,
        lambda: _timed_post(base + "/v1/route", raw, note),
    )


def _timed_post(url: str, raw: bytes, note: str) -> tuple[int | str, float, str]:
    """``raw`` POSTed as JSON: the status and the seconds to the answer, and ``note``."""
    t = time.monotonic()
    r = httpx.post(url, content=raw, headers={"content-type": "application/json"}, timeout=300)
    return r.status_code, time.monotonic() - t, note


def _job(base: str, inputs: dict, **headers: str) -> httpx.Response:
    return httpx.post(
        f"{base}/ogc/processes/tighten/execution",
        json={"inputs": inputs},
        headers={"Prefer": "respond-async", **headers},
        timeout=60,
    )


def _slow() -> dict:
    winding = EX / "winding"
    return {
        "route": json.loads((winding / "route.geojson").read_text()),
        "obstacles": json.loads((winding / "obstacles.geojson").read_text()),
        "options": {"schedule": "paper", "deadline_ms": 30_000},
    }


def invented_tokens(base: str, pid: int, jobs: int = 30) -> Outcome:
    """M3: ``jobs`` async jobs, each with a made-up bearer token, against the cap of 4 (the
    review: 30 of 30 accepted)."""

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        made = [_job(base, _slow(), Authorization=f"Bearer made-up-{k}") for k in range(jobs)]
        codes = [r.status_code for r in made]
        for k, r in enumerate(made):  # each dismissed with the token it was made with
            if r.status_code == 201:
                httpx.delete(
                    r.headers["location"], headers={"Authorization": f"Bearer made-up-{k}"}, timeout=30
                )
        return f"{codes.count(201)}/{jobs} accepted", time.monotonic() - t, f"429: {codes.count(429)}"

    return _measured(f"M3: {jobs} jobs, each with an invented token", base, pid, run)


def forwarded_for(base: str, pid: int) -> Outcome:
    """M3: a job asked from a forwarded address, then listed by a client posing as that address
    (the review: the spoofed X-Forwarded-For lists the victim's jobs)."""

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        victim = {"X-Forwarded-For": "203.0.113.7"}
        r = httpx.post(
            f"{base}/ogc/processes/hull/execution",
            json={"inputs": {"points": json.loads((EX / "buildings" / "obstacles.geojson").read_text())}},
            headers={"Prefer": "respond-async", **victim},
            timeout=60,
        )
        job = r.json()["jobID"]
        other = httpx.get(base + "/ogc/jobs", headers={"X-Forwarded-For": "198.51.100.9"}, timeout=30).json()
        seen_by_other = job in [j["jobID"] for j in other["jobs"]]
        posing = httpx.get(base + "/ogc/jobs", headers=victim, timeout=30).json()
        seen_posing = job in [j["jobID"] for j in posing["jobs"]]
        believed = not seen_by_other  # another forwarded address is another client only if believed
        how = f"a client posing as 203.0.113.7 lists the job: {seen_posing}"
        return f"header believed: {believed}", time.monotonic() - t, how

    return _measured("M3: X-Forwarded-For from loopback", base, pid, run)


def kept_results(base: str, pid: int, jobs: int = 6, routes: int = 400) -> Outcome:
    """M4: ``jobs`` batch jobs of ``routes`` routes each, their results kept; with
    ``STON_MAX_JOB_RESULT_BYTES`` and the per-client bytes set low on the server, the later ones
    are refused (the review: 159 MB of results in 58 s, no bound)."""
    route = json.loads((EX / "buildings" / "route.geojson").read_text())
    obstacles = json.loads((EX / "buildings" / "obstacles.geojson").read_text())
    batch = {"routes": {"type": "FeatureCollection", "features": [route] * routes}, "obstacles": obstacles}

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        codes, done = [], []
        for _ in range(jobs):
            r = httpx.post(
                f"{base}/ogc/processes/tighten-batch/execution",
                json={"inputs": batch},
                headers={"Prefer": "respond-async"},
                timeout=60,
            )
            codes.append(r.status_code)
            if r.status_code == 201:
                url = r.headers["location"]
                while httpx.get(url, timeout=30).json()["status"] in ("accepted", "running"):
                    time.sleep(0.2)
                done.append(httpx.get(url, timeout=30).json()["status"])
        return (
            f"{codes.count(201)}/{jobs} kept",
            time.monotonic() - t,
            f"refused: {[c for c in codes if c != 201]}, jobs: {done}",
        )

    return _measured(f"M4: {jobs} batch jobs of {routes} routes", base, pid, run)


def large_cursor(base: str, pid: int) -> Outcome:
    """M5: a paging cursor past 64 bits on the GeoPackage store (the review: 500)."""

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        auth = {"Authorization": f"Bearer {TOKEN}", "content-type": "application/json"}
        pts = {
            "type": "FeatureCollection",
            "features": [
                {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [1, 1]}}
            ],
        }
        httpx.put(base + "/v1/layers/cursor", content=json.dumps(pts), headers=auth, timeout=60)
        a = httpx.get(
            base + "/ogc/collections/cursor/items?after=9223372036854775807", timeout=30
        ).status_code
        b = httpx.get(base + "/v1/layers/cursor/features?after=9223372036854775807", timeout=30).status_code
        return f"{a} and {b}", time.monotonic() - t, "OGC items, then /v1 features"

    return _measured("M5: after=2^63-1", base, pid, run)


SMALL = {
    "route": {
        "type": "LineString",
        "coordinates": [[13.3880, 52.5160], [13.3905, 52.5185], [13.3930, 52.5160]],
    },
    "obstacles": {"type": "Point", "coordinates": [13.3905, 52.5170]},
}


def _left_behind(
    base: str, pid: int, path: str, body: dict, leave_s: float, window_s: float
) -> tuple[str, float, str]:
    """``body`` POSTed to ``path`` by a client that gives up after ``leave_s``; then small tightens,
    one after another, for ``window_s``: how many were refused (503 or no answer in time), and the
    worker's CPU-seconds over the window (the small ones' own are a few milliseconds each)."""
    from ._server import cpu_seconds

    t = time.monotonic()
    try:
        first = f"{httpx.post(base + path, json=body, timeout=leave_s).status_code} after {time.monotonic() - t:.1f} s"
    except httpx.TimeoutException:
        first = f"client left at {leave_s:g} s"
    c0, end = cpu_seconds(pid), time.monotonic() + window_s
    refused = asked = 0
    while (left := end - time.monotonic()) > 0.2:
        asked += 1
        try:
            refused += httpx.post(base + "/v1/tighten", json=SMALL, timeout=left).status_code != 200
        except httpx.TimeoutException:
            refused += 1
        time.sleep(0.2)
    cpu = cpu_seconds(pid) - c0
    return (
        f"{refused}/{asked} small tightens refused",
        time.monotonic() - t,
        f"{first}; {cpu:.1f} CPU-s in the {window_s:g} s after",
    )


def _city_multipolygon(n_side: int) -> dict:
    """n_side² houses in rows, streets between them, as ONE MultiPolygon (EPSG:32633)."""
    import orjson
    import shapely

    i, j = np.meshgrid(np.arange(n_side), np.arange(n_side))
    x, y = 400_000 + i.ravel() * 12.0, 5_800_000 + j.ravel() * 24.0
    return orjson.loads(shapely.to_geojson(shapely.MultiPolygon(list(shapely.box(x, y, x + 10.0, y + 10.0)))))


def detour_left_behind(base: str, pid: int, window_s: float = 20.0) -> Outcome:
    """H1: a detour across 1e4 houses sent as one MultiPolygon (1.4 MB), ``deadline_ms`` 1000,
    its client gone at 5 s, on a worker of one slot (the review, at 2 MB: still running 45 s
    after the client left, 35 CPU-s, 20/20 small tightens 503)."""
    body = {
        "route": {"type": "LineString", "coordinates": [[399_990.0, 5_800_005.0], [401_210.0, 5_802_381.0]]},
        "obstacles": _city_multipolygon(100),
        "crs": "EPSG:32633",
        "options": {"on_crossing": "detour", "deadline_ms": 1000},
    }
    return _measured(
        "H1: a detour, deadline 1 s, its client gone at 5 s",
        base,
        pid,
        lambda: _left_behind(base, pid, "/v1/tighten", body, 5.0, window_s),
    )


def sync_batch_left_behind(base: str, pid: int, window_s: float = 20.0) -> Outcome:
    """H2: a synchronous OGC tighten-batch of 40 slow routes, its client gone at 3 s (the review,
    at 2.27 MB: 25/25 small tightens 503 over the next 53 s, 40.5 CPU-s).  The server runs with a
    batch deadline of 300 s, as the review's did."""
    winding = EX / "winding"
    body = {
        "inputs": {
            "routes": {
                "type": "FeatureCollection",
                "features": [json.loads((winding / "route.geojson").read_text())] * 40,
            },
            "obstacles": json.loads((winding / "obstacles.geojson").read_text()),
            "options": {"schedule": "paper", "epsilon": 1e-12, "max_sweeps": 10**6},
        }
    }
    return _measured(
        "H2: a synchronous OGC batch, its client gone at 3 s",
        base,
        pid,
        lambda: _left_behind(base, pid, "/ogc/processes/tighten-batch/execution", body, 3.0, window_s),
    )


def pieces_deadline(base: str, pid: int, vertices: int = 20_000, deadline_ms: int = 200) -> Outcome:
    """M2: a route twice round the world in ``vertices`` vertices, weaving 20 degrees either side
    of the equator, with ``deadline_ms`` (the review: 795 KB and 500 ms, answered after 47.3 s; at
    200 ms the code from before the review's fixes still overran it)."""
    lon = np.linspace(-180, 540, vertices)
    route = np.column_stack([(lon + 180) % 360 - 180, 20 * np.sin(lon / 7)]).tolist()
    body = {
        "route": {"type": "LineString", "coordinates": route},
        "obstacles": {"type": "Point", "coordinates": [0.0, 80.0]},
        "options": {"deadline_ms": deadline_ms},
    }
    raw = json.dumps(body).encode()
    note = f"{len(raw) / 1e3:.0f} KB, deadline {deadline_ms} ms"
    return _measured(
        f"M2: twice round the world, deadline {deadline_ms} ms",
        base,
        pid,
        lambda: _timed_post(base + "/v1/tighten", raw, note),
    )


def workers(pid: int) -> list[int]:
    """A launcher's worker processes (not multiprocessing's resource tracker)."""
    kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(k) for k in kids if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes()]


def killed_jobs(base: str, pid: int, wait_s: float = 45.0) -> Outcome:
    """L1: a client's 4 jobs running on workers killed with SIGKILL, then the same client asking
    for a fifth, every half second for up to ``wait_s`` (the review: 429 for all 45 s).  The
    server runs two workers, which the launcher replaces."""
    import os
    import signal

    def run() -> tuple[int | str, float, str]:
        slow = _slow()
        made = [_job(base, slow) for _ in range(4)]
        accepted = sum(r.status_code == 201 for r in made)
        time.sleep(1.0)  # under way
        for w in workers(pid):
            os.kill(w, signal.SIGKILL)
        t = time.monotonic()
        codes = []
        while time.monotonic() - t < wait_s:
            try:
                r = httpx.post(
                    f"{base}/ogc/processes/hull/execution",
                    json={
                        "inputs": {"points": json.loads((EX / "buildings" / "obstacles.geojson").read_text())}
                    },
                    headers={"Prefer": "respond-async"},
                    timeout=30,
                )
                codes.append(r.status_code)
                if r.status_code == 201:
                    break
            except httpx.HTTPError:
                codes.append(0)  # the workers are being replaced
            time.sleep(0.5)
        took = time.monotonic() - t
        status = f"accepted after {took:.1f} s" if codes and codes[-1] == 201 else f"refused for {took:.0f} s"
        return status, took, f"{accepted}/4 jobs made; answers: {sorted(set(codes))}"

    return _measured("L1: a fifth job after its client's 4 were killed", base, pid, run)


def band_round_the_world(base: str, pid: int) -> Outcome:
    """L2: a polygon all round the world between latitudes 1 and 89, its vertices 30 degrees
    apart, and a route wholly south of it across 300 degrees, in pieces (the review: 422 "end
    point inside obstacle")."""
    south = [[x, 1] for x in range(-180, 181, 30)]
    north = [[x, 89] for x in range(180, -181, -30)]
    band = {"type": "Polygon", "coordinates": [[*south, *north, south[0]]]}
    route = {"type": "LineString", "coordinates": [[-150 + 30 * i, -5] for i in range(11)]}

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        r = httpx.post(base + "/v1/tighten", json={"route": route, "obstacles": band}, timeout=120)
        said = "" if r.status_code == 200 else str(r.json().get("detail", ""))[:50]
        return r.status_code, time.monotonic() - t, said

    return _measured("L2: a band round the world, a route south of it", base, pid, run)


def far_ends_pointer(base: str, pid: int) -> Outcome:
    """L3: a plan between ends a quarter of the globe apart, and antipodal ones: where its error
    points (the review: /route/coordinates/65, the planner's own corridor route)."""

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        seen = []
        for a, b in (([0, 0], [90, 0]), ([0, 0], [180, 0])):
            body = {"from": a, "to": b, "obstacles": {"type": "Point", "coordinates": [45, 0.5]}}
            r = httpx.post(base + "/v1/route", json=body, timeout=120)
            doc = r.json()
            seen.append(f"{r.status_code} {[e['pointer'] for e in doc.get('errors', [])][:2]}")
        return " / ".join(s.split(" ", 1)[0] for s in seen), time.monotonic() - t, "; ".join(seen)

    return _measured("L3: errors of plans 90 and 180 degrees long", base, pid, run)


def second_server(base: str, port: int, pid: int) -> Outcome:
    """One server per port: a second ``python -m service`` with another admin token on the busy
    port (both with two workers), and eight PUTs with its token (the review: it started, and the
    PUTs got 201 201 403 403 201 201 201 201)."""
    import os
    import subprocess
    import sys
    import tempfile

    layer = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [13.4, 52.5]}}
        ],
    }

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        env = {
            **os.environ,
            "STON_HOST": "127.0.0.1",
            "STON_PORT": str(port),
            "STON_WORKERS": "2",
            "STON_ADMIN_TOKEN": "second-token",
            "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-attack4-second-"),
        }
        proc = subprocess.Popen(
            [sys.executable, "-m", "service"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        try:
            code = proc.wait(20)
            started = f"exit {code}"
        except subprocess.TimeoutExpired:
            started = "running after 20 s"
        try:
            codes = [
                httpx.put(
                    base + "/v1/layers/probe",
                    json=layer,
                    headers={"Authorization": "Bearer second-token"},
                    timeout=30,
                ).status_code
                for _ in range(8)
            ]
        finally:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(30)
        return started, time.monotonic() - t, "PUTs with its token: " + " ".join(map(str, codes))

    return _measured("One server per port: a second on the busy port", base, pid, run)


def killed_worker_queue(base: str, pid: int, connections: int = 24) -> Outcome:
    """L4: one of two workers stopped (SIGSTOP), ``connections`` /healthz requests each on a
    connection of its own (some wait on the stopped worker's socket), then SIGKILL: how many got
    no answer (the review: 9 empty answers)."""
    import os
    import signal
    import threading

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        victim = workers(pid)[0]
        os.kill(victim, signal.SIGSTOP)
        answers: list[int | str] = []

        def ask() -> None:
            try:
                with httpx.Client(timeout=60) as client:
                    answers.append(client.get(base + "/healthz").status_code)
            except httpx.HTTPError as e:
                answers.append(type(e).__name__)

        asks = [threading.Thread(target=ask) for _ in range(connections)]
        for a in asks:
            a.start()
        time.sleep(2.0)  # what the other worker answers is in; the rest waits on the victim
        waiting = connections - len(answers)
        os.kill(victim, signal.SIGKILL)
        for a in asks:
            a.join(90)
        lost = [a for a in answers if a != 200]
        return f"{len(lost)}/{connections} unanswered", time.monotonic() - t, f"{waiting} were waiting on it"

    return _measured("L4: a worker killed with requests on its socket", base, pid, run)
