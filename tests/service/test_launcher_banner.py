"""A server that is up says where everything is: the page, the docs, the API and the
OGC landing page, and whether layer writes are open, on one or several workers."""

from __future__ import annotations

import httpx
import pytest

from . import _server


@pytest.mark.parametrize(("workers", "token"), [(1, "banner-token"), (2, None)])
def test_the_start_up_lines_name_every_entry_and_the_write_state(tmp_path, workers, token):
    env = {"STON_WORKERS": str(workers), "STON_DATA_DIR": str(tmp_path / "data")}
    if token:
        env["STON_ADMIN_TOKEN"] = token
    srv = _server.start(env)
    try:
        # Every URL the banner names answers.
        for path in ("/docs", "/openapi.json", "/ogc"):
            assert httpx.get(srv.base + path, timeout=30).status_code == 200, path
    finally:
        out = srv.stop()
    lines = out.splitlines()
    first = next(k for k, line in enumerate(lines) if line.startswith("ston: "))
    said = "\n".join(lines[first : first + 5])
    assert f"{workers} worker" in lines[first] and f"http://127.0.0.1:{srv.port}" in lines[first]
    assert f"map page      {srv.base}/" in said
    assert f"API docs      {srv.base}/docs" in said and f"{srv.base}/openapi.json" in said
    assert f"OGC API       {srv.base}/ogc" in said
    assert str(tmp_path / "data") in said
    if token:
        assert "writes on" in said and token not in out  # the token itself is never printed
    else:
        assert "writes off (they answer 403): set STON_ADMIN_TOKEN" in said


def test_an_unspecified_host_is_shown_as_localhost():
    from service.settings import Settings
    from service.web.launcher import banner

    said = banner("0.0.0.0", 8123, 2, Settings(admin_token=None, database_url=None))
    assert said.splitlines()[0] == "ston: 2 workers on http://0.0.0.0:8123"
    assert "map page      http://localhost:8123/" in said
    said = banner("::1", 8123, 1, Settings(database_url="postgresql://u@h/db"))
    assert "http://[::1]:8123/docs" in said and "PostGIS" in said and "1 worker on" in said
