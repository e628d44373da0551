"""Load test on loopback: the service with 1 and then 2 workers, driven by a bounded asyncio client.

Three mixes: small requests (100 point obstacles), medium (10k) and a mix
of both (4 small to 1 medium).  Each run keeps ``--concurrency`` requests
open for ``--seconds`` and then stops by itself; throughput, p50, p99 and
the count of every status are reported.  A 503 is the service refusing
work above STON_MAX_IN_FLIGHT, as designed; anything else but 200 is an
error.  It also measures peak RSS for one request at the body-size limit.

Run ``python bench/load_test.py``; writes ``bench/results/load.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import random
import sys
import time
from collections import Counter
from pathlib import Path

import httpx
import numpy as np
from _common import table, write
from bench_service import body as service_body

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.service._server import peak_rss_bytes, rss_bytes, start


def body(n: int, seed: int) -> bytes:
    return service_body(n, seed, route_vertices=100)


async def drive(base: str, bodies: list[bytes], concurrency: int, seconds: float) -> dict:
    lat: list[float] = []
    codes: Counter[str] = Counter()
    stop = time.monotonic() + seconds
    rnd = random.Random(0)

    async def one(c: httpx.AsyncClient) -> None:
        while time.monotonic() < stop:
            raw = rnd.choice(bodies)
            t = time.perf_counter()
            try:
                r = await c.post("/v1/tighten", content=raw, headers={"content-type": "application/json"})
                codes[str(r.status_code)] += 1
                if r.status_code == 200:
                    lat.append(time.perf_counter() - t)
                elif r.status_code == 503:
                    await asyncio.sleep(float(r.headers.get("retry-after", "1")) * 0.1)
            except httpx.HTTPError as e:
                codes[type(e).__name__] += 1

    t0 = time.monotonic()
    limits = httpx.Limits(max_connections=concurrency)
    async with httpx.AsyncClient(base_url=base, timeout=60, limits=limits) as c:
        await asyncio.gather(*(one(c) for _ in range(concurrency)))
    wall = time.monotonic() - t0
    arr = np.array(lat) if lat else np.array([np.nan])
    return {
        "ok_per_s": len(lat) / wall,
        "p50_ms": float(np.percentile(arr, 50) * 1e3),
        "p99_ms": float(np.percentile(arr, 99) * 1e3),
        "200": codes.get("200", 0),
        "503": codes.get("503", 0),
        "errors": sum(v for k, v in codes.items() if k not in ("200", "503")),
    }


def body_limit_rss(limit: int) -> dict:
    """Peak RSS of a fresh one-worker server before and after one request just under the body limit."""
    n = int(1000 * limit * 0.95 / len(body(1000, 0)))
    raw = body(n, 0)
    while len(raw) > limit:
        n = int(n * 0.98)
        raw = body(n, 0)
    srv = start({"STON_WORKERS": "1", "STON_MAX_OBSTACLE_VERTICES": str(n + 10)})
    try:
        idle = rss_bytes(srv.proc.pid)
        r = httpx.post(
            srv.base + "/v1/tighten", content=raw, headers={"content-type": "application/json"}, timeout=120
        )
        peak = peak_rss_bytes(srv.proc.pid)
        return {
            "body_MB": len(raw) / 2**20,
            "features": n,
            "status": r.status_code,
            "idle_rss_MB": idle / 2**20,
            "peak_rss_MB": peak / 2**20,
            "peak_over_idle_MB": (peak - idle) / 2**20,
            "growth/body": (peak - idle) / len(raw),
        }
    finally:
        srv.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--concurrency", type=int, default=8)
    ap.add_argument("--memory-only", action="store_true", help="only the body-limit RSS measurement")
    args = ap.parse_args()
    if args.memory_only:
        mem = body_limit_rss(int(os.environ.get("STON_MAX_BODY_BYTES", 20 * 1024 * 1024)))
        print(table([mem], list(mem)))
        return
    small = [body(100, s) for s in range(8)]
    medium = [body(10_000, s) for s in range(4)]
    mixes = {"small": small, "medium": medium, "mixed": small * 2 + medium[:2]}
    rows = []
    for workers in (1, 2):
        srv = start({"STON_WORKERS": str(workers), "STON_MAX_IN_FLIGHT": "4"})
        try:
            for name, bodies in mixes.items():
                res = asyncio.run(drive(srv.base, bodies, args.concurrency, args.seconds))
                rows.append({"workers": workers, "mix": name, "concurrency": args.concurrency, **res})
                print(rows[-1], flush=True)
        finally:
            srv.stop()
    print(table(rows, list(rows[0])))
    mem = body_limit_rss(int(os.environ.get("STON_MAX_BODY_BYTES", 20 * 1024 * 1024)))
    print(table([mem], list(mem)))
    print(f"wrote {write('load', {'load': rows, 'body_limit_memory': mem}, seconds=args.seconds)}")


if __name__ == "__main__":
    main()
