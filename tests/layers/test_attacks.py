"""The third hostile review's layer attacks against a real uvicorn, on both stores.

Each asserts the status, the time to answer, the worker's RSS growth (under
300 MB) and the slowest /healthz during the attack (under 0.5 s), and that
nothing answered 5xx but as designed (503 with Retry-After when a slot or
the store is busy).  Sizes are scaled to the suite's time; ``bench/attack.py``
prints the same rows.
"""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import httpx
import pytest

from .._slack import SLACK
from ..service import _attacks3 as A
from ..service._server import start

RSS_MB = 300
HEALTHZ_S = 0.5


@pytest.fixture(scope="module", params=["geopackage", "postgis"])
def server(request):
    # These attacks measure each write's own memory and time; the navigation mesh a PUT begins
    # is other work, after it, bounded by STON_MESH_CACHE_BYTES (tests/layers/test_meshes.py).
    env = {
        "STON_ADMIN_TOKEN": A.TOKEN,
        "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-attack-"),
        "STON_MESH_ON_WRITE": "false",
    }
    if request.param == "postgis":
        env["STON_DATABASE_URL"] = request.getfixturevalue("postgres").url
    srv = start(env)
    srv.kind = request.param
    srv.env = env
    for name in ("race", "dense", "points", "star", "huge", "flip"):
        httpx.delete(f"{srv.base}/v1/layers/{name}", headers=A.AUTH, timeout=30)
    yield srv
    srv.stop()


def _bounded(o, seconds: float, allow_503: bool = False) -> None:
    assert o.seconds < seconds * SLACK, o
    assert o.rss_growth_mb < RSS_MB, o
    assert o.healthz_max_s < HEALTHZ_S * SLACK, o
    if isinstance(o.status, int) and o.status >= 500:
        assert allow_503 and o.status == 503, o


def test_concurrent_puts_never_break_the_layer(server):
    o = A.concurrent_puts(server.base, server.proc.pid)
    assert o.status == "consistent", o
    _bounded(o, 60.0)


def test_a_wide_fetch_is_counted_and_refused_before_it_is_read(server):
    A.store_dense(server.base)
    o = A.wide_fetch(server.base, server.proc.pid)
    assert o.status == 422 and "counted from its index" in o.note, o
    _bounded(o, 5.0)


def test_a_big_import_streams(server):
    # A first small PUT of the same kind loads what any write loads once (the import's modules, the
    # store's driver), so that the growth measured is the big import's own, whatever ran before.
    assert A.put(server.base, "points-first", A._points(100)).status_code in (200, 201)
    o = A.import_points(server.base, server.proc.pid)
    assert o.status in (200, 201), o
    _bounded(o, 60.0)
    # The import holds the body and one chunk, never an object per feature: about twice the body.
    body_mb = float(o.note.split(" MB body")[0])
    assert o.rss_growth_mb < 2.5 * body_mb + 15, o


def test_a_star_is_refused_before_make_valid(server):
    o = A.star_import(server.base, server.proc.pid)
    assert o.status == 422 and "crosses itself" in o.note, o
    _bounded(o, 3.0)


def test_reads_of_a_huge_feature_are_bounded(server):
    A.store_huge(server.base)
    o = A.huge_feature_reads(server.base, server.proc.pid)
    assert o.status == 413 and "statuses [413, 413, 413, 413]" == o.note, o
    _bounded(o, 10.0)


def test_paging_through_replacements_never_500s(server):
    o = A.features_while_replaced(server.base, server.proc.pid)
    assert o.status in (200, 409), o
    _bounded(o, 60.0)


def test_if_match_if_none_match_and_nul_properties(server):
    base = server.base
    body = A._points(3)
    r = A.put(base, "cond", body, {"If-None-Match": "*"})
    assert r.status_code == 201, r.text
    v = r.json()["version"]
    again = A.put(base, "cond", body, {"If-None-Match": "*"})
    assert again.status_code == 412 and again.headers["etag"] == f'"{v}"', again.text
    other = A._points(4)
    assert A.put(base, "cond", other, {"If-Match": '"nope"'}).status_code == 412
    assert A.put(base, "cond", other, {"If-Match": f'W/"{v}"'}).status_code == 412  # weak never matches
    ok = A.put(base, "cond", other, {"If-Match": f'"other", "{v}"'})
    assert ok.status_code == 200, ok.text
    v2 = ok.json()["version"]
    # If-None-Match, in every form the grammar has.
    for header, status in (
        (f'"{v2}"', 304),
        (f'W/"{v2}"', 304),
        (f'"a", W/"{v2}"', 304),
        ("*", 304),
        ('"a"', 200),
    ):
        assert httpx.get(f"{base}/v1/layers/cond", headers={"If-None-Match": header}).status_code == status, (
            header
        )
    assert httpx.get(f"{base}/v1/layers/cond", headers={"If-None-Match": '"unclosed'}).status_code == 400
    d = httpx.delete(f"{base}/v1/layers/cond", headers={**A.AUTH, "If-Match": f'"{v}"'})
    assert d.status_code == 412
    assert (
        httpx.delete(f"{base}/v1/layers/cond", headers={**A.AUTH, "If-Match": f'"{v2}"'}).status_code == 204
    )
    # A NUL in a property is kept, on either store.
    nul = b'{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"n":"a\\u0000b"},"geometry":{"type":"Point","coordinates":[13.4,52.5]}}]}'
    r = A.put(base, "nul", nul)
    assert r.status_code == 201, r.text
    got = httpx.get(f"{base}/v1/layers/nul/features").json()["features"][0]["properties"]
    assert got == {"n": "a\x00b"}


def test_bad_bodies_get_their_4xx(server):
    base = server.base
    deep: dict = {"type": "Point", "coordinates": [13.4, 52.5]}
    for _ in range(100):
        deep = {"type": "GeometryCollection", "geometries": [deep]}
    fc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": deep}]}
    r = A.put(base, "deep", __import__("json").dumps(fc).encode())
    assert r.status_code == 422 and "nest more than 8" in r.text, r.text
    own = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "crs": {"type": "name", "properties": {"name": "EPSG:3857"}},
                "properties": {},
                "geometry": {"type": "Point", "coordinates": [1, 2]},
            }
        ],
    }
    r = A.put(base, "own", __import__("json").dumps(own).encode())
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/features/0/crs", r.text


def test_pool_exhaustion_is_busy_not_down(server, request):
    if server.kind != "postgis":
        pytest.skip("the GeoPackage store has no connection pool")
    # More solve slots than the pool has connections, so the pool is what runs out.
    srv = start({**server.env, "STON_MAX_IN_FLIGHT": "12", "STON_MAX_QUEUE": "12"})
    try:
        A.store_huge(srv.base, 2000)
        o = A.pool_exhaustion(srv.base, srv.proc.pid)
        assert o.status in (200, 503) and "readyz ['ready']" in o.note, o
        _bounded(o, 20.0, allow_503=True)
    finally:
        srv.stop()


def test_a_killed_write_leaves_no_debris_and_the_layer_stands(server):
    if server.kind != "geopackage":
        pytest.skip("PostGIS rolls an interrupted write back itself")
    base = server.base
    assert A.put(base, "kept", A._points(50)).status_code in (200, 201)
    before = httpx.get(f"{base}/v1/layers/kept").json()["version"]
    # A second server on the same store, killed with SIGKILL while it writes.
    port_env = {**server.env}
    other = start(port_env)
    body = A._points(150_000, seed=1)
    proc = subprocess.Popen(
        [
            "curl",
            "-s",
            "-o",
            "/dev/null",
            "-X",
            "PUT",
            f"{other.base}/v1/layers/kept",
            "-H",
            f"Authorization: Bearer {A.TOKEN}",
            "-H",
            "Content-Type: application/json",
            "--data-binary",
            "@-",
        ],
        stdin=subprocess.PIPE,
    )
    proc.stdin.write(body)
    proc.stdin.close()
    layer_dir = Path(server.env["STON_DATA_DIR"]) / "layers" / "kept"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not any(".partial" in f.name for f in layer_dir.iterdir()):
        time.sleep(0.01)
    for child in [*_children(other.proc.pid), other.proc.pid]:
        os.kill(child, signal.SIGKILL)
    other.proc.wait(10)
    other.stop()
    proc.wait(10)
    assert any(".partial" in f.name for f in layer_dir.iterdir()), "the write finished before it was killed"
    assert httpx.get(f"{base}/v1/layers/kept").json()["version"] == before  # the version in force stands
    assert A.put(base, "kept", A._points(60)).status_code == 200
    assert not any(".partial" in f.name for f in layer_dir.iterdir())


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def test_a_full_disk_is_507_and_the_old_version_stands(server):
    if server.kind != "geopackage":
        pytest.skip("filling PostgreSQL's disk is not done here")
    mnt = Path(tempfile.mkdtemp(prefix="ston-full-"))
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)]).returncode:
        pytest.skip("mounting a small tmpfs needs root")
    try:
        srv = start({"STON_ADMIN_TOKEN": A.TOKEN, "STON_DATA_DIR": str(mnt)})
        try:
            assert A.put(srv.base, "small", A._points(100)).status_code == 201
            v = httpx.get(f"{srv.base}/v1/layers/small").json()["version"]
            r = A.put(srv.base, "small", A._points(80_000, seed=2))
            assert r.status_code == 507 and r.json()["title"] == "Layer store full", r.text
            assert httpx.get(f"{srv.base}/v1/layers/small").json()["version"] == v
            assert httpx.get(f"{srv.base}/v1/layers/small/features").status_code == 200
            log = srv.stop()
            assert "Traceback" not in log, log[-2000:]
        finally:
            srv.stop()
    finally:
        subprocess.run(["umount", str(mnt)])
