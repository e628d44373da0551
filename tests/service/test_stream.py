"""The string as it tightens, over the wire: ``Accept: application/geo+json-seq`` (RFC 8142)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import httpx
import pytest

from ._server import cpu_seconds, records, start

SEQ = "application/geo+json-seq"
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
WINDING = {
    "route": json.loads((EXAMPLES / "winding" / "route.geojson").read_text()),
    "obstacles": json.loads((EXAMPLES / "winding" / "obstacles.geojson").read_text()),
}


def _stream(client, path, body):
    with client.stream("POST", path, json=body, headers={"Accept": SEQ}) as r:
        assert r.status_code == 200, r.read()
        assert r.headers["content-type"] == SEQ
        return list(records(r))


def test_a_paper_run_streams_every_sweep_then_the_answer(client):
    body = {**WINDING, "options": {"schedule": "paper", "max_sweeps": 60}}
    recs = _stream(client, "/v1/tighten", body)
    frames, final = recs[:-1], recs[-1]
    assert len(frames) >= 10
    assert [f["properties"]["sweep"] for f in frames] == list(range(1, len(frames) + 1))
    assert all(
        f["geometry"]["type"] == "LineString" and len(f["geometry"]["coordinates"]) >= 2 for f in frames
    )
    lengths = [f["properties"]["length_m"] for f in frames]
    assert lengths[-1] < lengths[0]  # it tightens as we watch
    d = final["properties"]["diagnostics"]
    assert d["sweeps"] == frames[-1]["properties"]["sweep"]
    assert d["stream"] == {"frames": len(frames), "every": 1, "dropped": 0}
    assert final["properties"]["length_m"] == pytest.approx(lengths[-1], rel=1e-9)
    plain = client.post("/v1/tighten", json=body).json()
    assert plain["geometry"] == final["geometry"]  # the same answer as without the stream


def test_every_and_thinning_past_200_frames(client):
    body = {**WINDING, "options": {"schedule": "paper", "max_sweeps": 700, "epsilon": 1e-12}}
    recs = _stream(client, "/v1/tighten", body)
    sweeps = [f["properties"]["sweep"] for f in recs[:-1]]
    final = recs[-1]["properties"]["diagnostics"]
    assert final["sweeps"] == 700 and max(sweeps) > 600  # thinned, not cut off
    assert 200 < len(sweeps) < 500 and final["stream"]["every"] >= 2
    assert sweeps == sorted(sweeps) and all(s % 2 == 0 for s in sweeps[200:])
    every = _stream(client, "/v1/smooth", {**WINDING, "options": {"stream_every": 10, "max_sweeps": 100}})
    assert all(f["properties"]["sweep"] % 10 == 0 for f in every[:-1]) and every[:-1]


def test_an_invalid_request_is_a_problem_not_a_stream(client):
    r = client.post("/v1/tighten", json={"route": WINDING["route"]}, headers={"Accept": SEQ})
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    r = client.post("/v1/tighten", json={**WINDING, "options": {"stream_every": 0}}, headers={"Accept": SEQ})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/options/stream_every"


@pytest.fixture(scope="module")
def server():
    srv = start()
    yield srv
    srv.stop()


def _long():
    return {**WINDING, "options": {"schedule": "paper", "max_sweeps": 3000, "epsilon": 1e-12}}


def test_over_http_the_first_frame_comes_before_the_solve_ends(server):
    pid = server.proc.pid
    c0 = cpu_seconds(pid)
    with httpx.stream(
        "POST", server.base + "/v1/tighten", json=_long(), headers={"Accept": SEQ}, timeout=120
    ) as r:
        recs = records(r)
        first = next(recs)
        c1 = cpu_seconds(pid)
        rest = list(recs)
    c2 = cpu_seconds(pid)
    final = rest[-1]["properties"]["diagnostics"]
    assert first["properties"]["sweep"] == 1 and final["sweeps"] >= rest[-2]["properties"]["sweep"] > 100
    # Most of the solve's work came after the client had its first frame.
    assert c2 - c1 > 0.5 * (c2 - c0), (c0, c1, c2)


def test_closing_the_page_mid_stream_stops_the_work(server):
    pid = server.proc.pid
    with httpx.stream(
        "POST", server.base + "/v1/tighten", json=_long(), headers={"Accept": SEQ}, timeout=120
    ) as r:
        assert next(records(r))["properties"]["sweep"] == 1
    time.sleep(0.5)
    before = cpu_seconds(pid)
    time.sleep(1.0)
    assert cpu_seconds(pid) - before < 0.3
    assert httpx.get(server.base + "/healthz", timeout=5).status_code == 200
