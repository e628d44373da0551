"""The container image, built with buildah from a clean checkout, run by its own entry command.

Run by ``make image-test`` (its own step of ``make test``), which builds the
stand-in base images and the image first and names it in ``STON_IMAGE``.
The entry command runs with ``buildah run --isolation chroot``, which shares
this machine's network, so the checks go over HTTP on loopback.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx
import pytest

IMAGE = os.environ.get("STON_IMAGE", "")
pytestmark = pytest.mark.skipif(not IMAGE, reason="run through `make image-test`, which builds the image")
EXAMPLE = {
    "route": {
        "type": "LineString",
        "coordinates": [[13.3880, 52.5160], [13.3905, 52.5185], [13.3930, 52.5160]],
    },
    "obstacles": {"type": "Point", "coordinates": [13.3905, 52.5170]},
}


def _buildah(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(["buildah", *args], capture_output=True, text=True, timeout=120, **kw)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def container():
    r = _buildah("from", "--pull=never", IMAGE)
    assert r.returncode == 0, r.stderr
    ctr = r.stdout.strip().splitlines()[-1]
    config = json.loads(_buildah("inspect", "--type", "container", ctr).stdout)["Docker"]["config"]
    yield ctr, config
    _buildah("rm", ctr)


def _server_pid(port: int) -> int | None:
    """The service's main process: the one whose environment says this port."""
    mine = f"STON_PORT={port}".encode()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().split(b"\0")
            env = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"-m" in cmd and b"service" in cmd and mine in env and not cmd[0].endswith(b"buildah"):
            if b"buildah-chroot-exec" not in cmd[0]:
                return int(proc.name)
    return None


@pytest.fixture(scope="module")
def server(container):
    ctr, config = container
    port = _free_port()
    log = Path(os.environ.get("TMPDIR", "/tmp")) / f"ston-image-{port}.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [
                "buildah",
                "run",
                "--isolation",
                "chroot",
                "--env",
                f"STON_PORT={port}",
                "--env",
                "STON_ADMIN_TOKEN=image-test",
                ctr,
                "--",
                *config["Cmd"],
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    base = f"http://127.0.0.1:{port}"
    # Ample room: each worker imports the stack and loads its compiled kernels before it answers,
    # a few seconds alone, and on a machine busy with other work it took over a minute.
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        try:
            if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            time.sleep(0.3)
    else:
        proc.kill()
        pytest.fail(f"the image's entry command did not answer /healthz:\n{log.read_text()[-3000:]}")
    yield base, port, proc, log
    if proc.poll() is None:
        proc.kill()


def test_the_entry_command_is_the_service_as_a_non_root_user(container, server):
    _, config = container
    assert config["Cmd"] == ["python", "-m", "service"]
    assert config["User"].split(":")[0] not in ("", "0", "root")
    _, port, _, _ = server
    pid = _server_pid(port)
    assert pid is not None
    uid = next(
        line for line in Path(f"/proc/{pid}/status").read_text().splitlines() if line.startswith("Uid:")
    )
    assert uid.split()[1:] == ["10001"] * 4


def test_healthz_and_a_tighten(server):
    base, *_ = server
    assert httpx.get(base + "/healthz").json() == {"status": "ok"}
    r = httpx.post(base + "/v1/tighten", json=EXAMPLE, timeout=30)
    assert r.status_code == 200 and r.headers["content-type"] == "application/geo+json"
    props = r.json()["properties"]
    assert props["length_m"] < props["input_length_m"]


def test_a_layer_in_the_image_store(server):
    """GDAL (through pyogrio) works in the image, and the store's directory
    is writable by the service's own user."""
    base = server[0]
    house = [
        [13.3900, 52.5165],
        [13.3910, 52.5165],
        [13.3910, 52.5175],
        [13.3900, 52.5175],
        [13.3900, 52.5165],
    ]
    layer = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "id": "h1",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [house]},
            }
        ],
    }
    auth = {"Authorization": "Bearer image-test"}
    r = httpx.put(base + "/v1/layers/block", json=layer, headers=auth, timeout=30)
    assert r.status_code == 201, r.text
    assert r.json()["store"] == "geopackage"
    body = {**EXAMPLE, "obstacles": {"layer": "block"}}
    r = httpx.post(base + "/v1/tighten", json=body, timeout=30)
    assert r.status_code == 200, r.text
    assert r.json()["properties"]["diagnostics"]["layers"][0]["features_fetched"] == 1
    assert httpx.get(base + "/readyz", timeout=10).json()["layers"]["ok"] is True
    assert httpx.delete(base + "/v1/layers/block", headers=auth, timeout=30).status_code == 204


def test_the_map_page_with_leaflet_from_the_image(server):
    base, *_ = server
    page = httpx.get(base + "/")
    assert page.status_code == 200 and "/static/vendor/leaflet/leaflet.js" in page.text
    js = httpx.get(base + "/static/vendor/leaflet/leaflet.js")
    assert js.status_code == 200 and "Leaflet" in js.text[:2000]


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_docs_load_nothing_from_outside(server, path):
    base, *_ = server
    html = httpx.get(base + path).text
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)["']""", html)
    assert refs and not [u for u in refs if "//" in u], refs
    texts = [html]
    for u in refs:
        got = httpx.get(base + u)
        assert got.status_code == 200, u
        texts.append(got.text)
    # The page names the spec itself or through a script of its own (/docs has no inline script).
    assert any("/openapi.json" in t for t in texts) and httpx.get(base + "/openapi.json").json()["paths"]


def test_the_healthcheck_passes(container, server):
    ctr, config = container
    _, port, _, _ = server
    test = config["Healthcheck"]["Test"]
    assert test[0] == "CMD"
    r = _buildah("run", "--isolation", "chroot", "--env", f"STON_PORT={port}", ctr, "--", *test[1:])
    assert r.returncode == 0, r.stderr


def test_no_compiler_or_npm_and_the_cli_says_what_it_needs(container):
    ctr, _ = container
    r = _buildah("run", "--isolation", "chroot", ctr, "--", "sh", "-c", "command -v gcc cc npm node || true")
    assert r.stdout.strip() == "", r.stdout
    v = _buildah("run", "--isolation", "chroot", ctr, "--", "ston", "--version")
    assert v.returncode == 0 and v.stdout.startswith("ston "), v.stderr
    p = _buildah("run", "--isolation", "chroot", ctr, "--", "ston", "plot", "hull", "-", "-o", "/tmp/x.png")
    assert p.returncode == 2
    # buildah adds its own lines about the exit status; ston's is one line, no traceback.
    ours = [
        line for line in p.stderr.splitlines() if not line.startswith(("subprocess exited", "Error: exit"))
    ]
    assert ours == ["ston: error: ston plot needs matplotlib: pip install 'ston-route[cli]'"], p.stderr


def test_sigterm_stops_it_gracefully(server):
    _, port, proc, log = server
    pid = _server_pid(port)
    assert pid is not None
    os.kill(pid, signal.SIGTERM)
    assert proc.wait(timeout=40) == 0
    text = log.read_text()
    assert "Shutting down" in text and "Finished server process" in text, text[-2000:]
