"""One server per port: a second ``python -m service`` on a busy port exits at once with status 1
and says why, whichever of the two runs one worker or two; the first goes on answering alone."""

from __future__ import annotations

import os
import subprocess
import sys

import httpx
import pytest

from . import _server

LAYER = {
    "type": "FeatureCollection",
    "features": [
        {
            "type": "Feature",
            "properties": {},
            "geometry": {"type": "Point", "coordinates": [13.4, 52.5]},
        }
    ],
}


@pytest.mark.parametrize(("first", "second"), [(2, 2), (1, 2), (2, 1)])
def test_a_second_server_on_a_busy_port_exits_and_the_first_answers_alone(first, second, tmp_path):
    srv = _server.start(
        {"STON_WORKERS": str(first), "STON_ADMIN_TOKEN": "first-token", "STON_DATA_DIR": str(tmp_path / "a")}
    )
    try:
        env = {
            **os.environ,
            "STON_HOST": "127.0.0.1",
            "STON_PORT": str(srv.port),
            "STON_WORKERS": str(second),
            "STON_ADMIN_TOKEN": "second-token",
            "STON_DATA_DIR": str(tmp_path / "b"),
        }
        # A second server that joined the port would never exit: the timeout fails the test.
        out = subprocess.run(
            [sys.executable, "-m", "service"], env=env, capture_output=True, text=True, timeout=120
        )
        assert out.returncode == 1, out.stderr[-2000:]
        assert "already in use" in out.stderr.lower(), out.stderr[-2000:]
        said = [line for line in out.stderr.splitlines() if line.startswith("ston: cannot serve")]
        assert len(said) == 1 and str(srv.port) in said[0]
        # Every request reaches the first server, whose token is not the second's.
        for _ in range(8):
            r = httpx.put(
                srv.base + "/v1/layers/probe",
                json=LAYER,
                headers={"Authorization": "Bearer second-token"},
                timeout=30,
            )
            assert r.status_code == 401, r.text
    finally:
        srv.stop()
