"""A real uvicorn process on loopback, called over HTTP; and the deadline stops work."""

import time

import httpx
import numpy as np
import pytest

from service.web.schemas import EXAMPLE_TIGHTEN

from .._slack import SLACK
from ._server import cpu_seconds, start


@pytest.fixture(scope="module")
def server():
    # The container's entry command, run outside a container.
    srv = start({"STON_MAX_IN_FLIGHT": "4"})
    yield srv.base, srv.proc
    srv.stop()


def test_tighten_over_http(server):
    base, _ = server
    r = httpx.post(base + "/v1/tighten", json=EXAMPLE_TIGHTEN, timeout=30)
    assert r.status_code == 200 and r.headers["content-type"] == "application/geo+json"
    assert r.json()["properties"]["diagnostics"]["converged"]
    bad = httpx.post(base + "/v1/tighten", content=b"{", headers={"content-type": "application/json"})
    assert bad.status_code == 400 and bad.headers["content-type"] == "application/problem+json"


def _heavy(deadline_ms):
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1000, 400)
    route = np.c_[x, 500 + 400 * np.sin(x / 15)].tolist()
    return {
        "route": {"type": "LineString", "coordinates": route},
        "obstacles": {"type": "MultiPoint", "coordinates": (rng.random((20000, 2)) * 1000).tolist()},
        "crs": "EPSG:32633",
        "options": {"schedule": "paper", "deadline_ms": deadline_ms, "max_sweeps": 10**6},
    }


def test_deadline_answers_in_time_and_stops_the_work(server):
    base, proc = server
    body = _heavy(300)
    r = httpx.post(base + "/v1/tighten", json=body, timeout=30)
    assert r.status_code == 200, r.text
    d = r.json()["properties"]["diagnostics"]
    assert d["stop_reason"] == "deadline" and not d["converged"]
    assert r.json()["properties"]["length_m"] <= r.json()["properties"]["input_length_m"]
    # No thread goes on burning CPU after the answer.
    before = cpu_seconds(proc.pid)
    time.sleep(1.0)
    assert cpu_seconds(proc.pid) - before < 0.3


def test_healthz_answers_while_solving(server):
    base, _ = server
    import threading

    results = []
    t = threading.Thread(
        target=lambda: results.append(httpx.post(base + "/v1/tighten", json=_heavy(3000), timeout=30))
    )
    t.start()
    time.sleep(0.5)
    t0 = time.monotonic()
    h = httpx.get(base + "/healthz", timeout=5)
    waited = time.monotonic() - t0
    t.join()
    assert h.status_code == 200 and waited < 1.0 * SLACK
    assert results[0].status_code == 200


def test_dockerfile_runs_the_entry_command_tested_here():
    # The test server above runs `python -m service`; the image must run the same.
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docker" / "Dockerfile").read_text()
    assert 'CMD ["python", "-m", "service"]' in text
    # A numeric user, so that Kubernetes can check runAsNonRoot against it.
    assert "USER 10001" in text and "HEALTHCHECK" in text and "/healthz" in text
    assert "OMP_NUM_THREADS=1" in text and "OPENBLAS_NUM_THREADS=1" in text
