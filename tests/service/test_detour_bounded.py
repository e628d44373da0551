"""A detour is bounded as a solve is (issue 42, H1): by the request's deadline and by its
client, against a real uvicorn; and a city sent as one MultiPolygon is walled by its houses,
not by one shape the size of the city."""

from __future__ import annotations

import httpx
import numpy as np
import orjson
import shapely

from ._server import cpu_seconds, start


def _city(n_side: int) -> dict:
    """n_side² houses in rows with streets between them, as ONE MultiPolygon (EPSG:32633)."""
    i, j = np.meshgrid(np.arange(n_side), np.arange(n_side))
    x, y = 400_000 + i.ravel() * 12.0, 5_800_000 + j.ravel() * 24.0
    houses = shapely.box(x, y, x + 10.0, y + 10.0)
    return orjson.loads(shapely.to_geojson(shapely.MultiPolygon(list(houses))))


def test_a_detour_across_a_city_in_one_multipolygon_keeps_its_deadline_and_its_cpu():
    srv = start({"STON_MAX_IN_FLIGHT": "1"})
    try:
        city = _city(100)  # 1e4 houses, 1.4 MB
        body = {
            "route": {
                "type": "LineString",
                "coordinates": [[399_990.0, 5_800_005.0], [401_210.0, 5_802_381.0]],
            },
            "obstacles": city,
            "crs": "EPSG:32633",
            "options": {"on_crossing": "detour", "deadline_ms": 1000},
        }
        pid = srv.proc.pid
        c0 = cpu_seconds(pid)
        r = httpx.post(srv.base + "/v1/tighten", json=body, timeout=300)
        used = cpu_seconds(pid) - c0
        # Either the way round was found and tightened, or the deadline said so: never a 5xx but
        # the deadline's 503, and never a worker left working after the answer.
        assert r.status_code in (200, 503), r.text[:400]
        if r.status_code == 503:
            assert r.json()["title"] == "Deadline passed" and "ways round" in r.json()["detail"]
        before = cpu_seconds(pid)
        small = {
            "route": {"type": "LineString", "coordinates": [[0, 0], [5, 4], [10, 0]]},
            "obstacles": {"type": "Point", "coordinates": [5, 1]},
            "crs": "EPSG:32633",
        }
        assert httpx.post(srv.base + "/v1/tighten", json=small, timeout=60).status_code == 200
        assert cpu_seconds(pid) - before < 5.0
        # A second's deadline, in CPU-seconds of the worker (parse and certificate included): the
        # detour before this bound took 35 CPU-s on 2 MB and went on after its client left.
        assert used < 20.0, used
    finally:
        log = srv.stop()
    assert "Traceback" not in log
