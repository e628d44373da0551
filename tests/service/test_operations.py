"""Request IDs, the JSON access log and the response headers operators rely on."""

import json
import logging

import pytest

from service.web.observability import _JsonLines
from service.web.schemas import EXAMPLE_TIGHTEN


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__()
        self.lines = []
        self.setFormatter(_JsonLines())

    def emit(self, record):
        self.lines.append(json.loads(self.format(record)))


@pytest.fixture
def access_log():
    h = _Collect()
    logger = logging.getLogger("ston.access")
    logger.addHandler(h)
    yield h.lines
    logger.removeHandler(h)


def test_request_id_is_echoed_and_logged_with_stage_timings(client, access_log):
    r = client.post("/v1/tighten", json=EXAMPLE_TIGHTEN, headers={"X-Request-ID": "route-42.a:b"})
    assert r.status_code == 200
    assert r.headers["x-request-id"] == "route-42.a:b"
    line = access_log[-1]
    assert line["request_id"] == "route-42.a:b" and line["status"] == 200 and line["path"] == "/v1/tighten"
    diag = r.json()["properties"]["diagnostics"]
    assert line["sweeps"] == diag["sweeps"] >= 1
    assert set(line["stages_ms"]) == {"read", "parse", "project", "solve", "draw", "serialise", "total"}
    assert line["stages_ms"] == diag["elapsed_ms"]
    assert line["duration_ms"] >= line["stages_ms"]["solve"]
    # The same stages as a Server-Timing header for browser dev tools.
    assert r.headers["server-timing"].startswith("read;dur=")


def test_a_plan_is_logged_and_timed_as_every_solver_is(client, access_log):
    """``/v1/route`` has its own runner; its stages reach the access line and the Server-Timing
    header all the same, and its sweeps are its best path's."""
    line = EXAMPLE_TIGHTEN["route"]["coordinates"]
    body = {"from": line[0], "to": line[-1], "obstacles": EXAMPLE_TIGHTEN["obstacles"]}
    r = client.post("/v1/route", json=body)
    assert r.status_code == 200, r.text
    log = access_log[-1]
    assert log["path"] == "/v1/route" and log["status"] == 200
    d = r.json()["diagnostics"]
    assert log["stages_ms"] == d["elapsed_ms"] and {"search", "tighten", "total"} <= set(d["elapsed_ms"])
    assert log["sweeps"] == r.json()["features"][0]["properties"]["diagnostics"]["sweeps"] >= 1
    timing = dict(part.split(";dur=") for part in r.headers["server-timing"].split(", "))
    assert {k: float(v) for k, v in timing.items()} == d["elapsed_ms"]


@pytest.mark.parametrize("sent", [None, "", "has spaces", "x" * 129, "ünïcode"])
def test_missing_or_invalid_request_id_is_replaced(client, access_log, sent):
    headers = {} if sent is None else {"X-Request-ID": sent.encode("utf-8")}
    r = client.get("/healthz", headers=headers)
    rid = r.headers["x-request-id"]
    assert rid != sent and len(rid) == 32 and int(rid, 16) >= 0
    assert access_log[-1]["request_id"] == rid


def test_errors_are_logged_with_their_reason(client, access_log):
    r = client.post("/v1/tighten", content=b"{", headers={"content-type": "application/json"})
    assert r.status_code == 400
    line = access_log[-1]
    assert line["status"] == 400 and "not valid JSON" in line["problem"]
    assert line["request_id"] == r.headers["x-request-id"]


def test_serialise_time_is_spliced_into_the_single_encoding(client):
    body = client.post("/v1/tighten", json=EXAMPLE_TIGHTEN).json()
    ms = body["properties"]["diagnostics"]["elapsed_ms"]
    assert ms["serialise"] >= 0 and ms["serialise"] != -1.0
    parts = ms["read"] + ms["parse"] + ms["project"] + ms["solve"] + ms["draw"] + ms["serialise"]
    assert ms["total"] == pytest.approx(parts, abs=2e-3)
