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

    def run() -> tuple[int | str, float, str]:
        t = time.monotonic()
        r = httpx.post(
            base + "/v1/route", content=raw, headers={"content-type": "application/json"}, timeout=300
        )
        return r.status_code, time.monotonic() - t, f"{len(raw) / 2**20:.1f} MB, deadline {deadline_ms} ms"

    return _measured(f"M1: /v1/route of {houses} houses, deadline {deadline_ms} ms", base, pid, run)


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
