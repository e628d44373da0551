"""The store contract, run against both backends: GeoPackage and PostGIS."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import orjson
import pytest
import shapely

from service.layers.store import VersionGone

from ._city import houses


def test_put_meta_list_delete(store):
    p = houses(10)
    meta, created = store.put("city", p)
    assert created
    assert meta.features == 100 and meta.vertices == 500
    assert meta.geometry_types == {"Polygon": 100}
    assert meta.bbox == pytest.approx([13.4, 52.5, 13.401, 52.5019])
    assert store.meta("city") == meta
    assert [m.name for m in store.list()] == ["city"]
    again, created = store.put("city", p)
    assert not created and again.version == meta.version  # same features, same version
    assert store.delete("city")
    assert store.meta("city") is None and store.list() == []
    assert not store.delete("city")


def test_version_is_the_content_in_either_store(store):
    assert store.put("a", houses(4))[0].version == houses(4).version()
    assert store.put("b", houses(4, tag="x"))[0].version != houses(4).version()


def test_rows_are_exactly_the_features_meeting_the_box(store):
    p = houses(30)
    meta, _ = store.put("city", p)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x0, y0 = 13.4 + rng.uniform(0, 3e-3), 52.5 + rng.uniform(0, 6e-3)
        box = (x0, y0, x0 + rng.uniform(0, 1e-3), y0 + rng.uniform(0, 1e-3))
        rows = store.rows(meta, box)
        expect = np.nonzero(shapely.intersects(p.geoms, shapely.box(*box)))[0]
        assert sorted(rows.fids.tolist()) == expect.tolist()
        by_fid = dict(zip(rows.fids.tolist(), rows.wkb, strict=True))
        for k in expect[:5]:
            assert shapely.equals(shapely.from_wkb(by_fid[int(k)]), p.geoms[k])
            assert orjson.loads(rows.ids[rows.fids.tolist().index(int(k))]) == p.ids[k]


def test_rows_with_properties_and_limit(store):
    meta, _ = store.put("city", houses(10))
    rows = store.rows(meta, tuple(meta.bbox), props=True, limit=7)
    assert len(rows.fids) == 7 and len(rows.props) == 7
    assert orjson.loads(rows.props[0])["tag"] == "h"


def test_replaced_version_stays_readable_once_then_is_gone(store):
    v1, _ = store.put("city", houses(5, tag="a"))
    v2, _ = store.put("city", houses(5, tag="b"))
    assert store.meta("city").version == v2.version
    # A reader sent to v1 just before the replace still finds it ...
    assert len(store.rows(v1, tuple(v1.bbox)).fids) == 25
    store.put("city", houses(5, tag="c"))
    # ... but not after a second replace.
    with pytest.raises(VersionGone):
        store.rows(v1, tuple(v1.bbox))


def test_readers_see_the_old_or_the_new_version_never_a_mix(store):
    a, b = houses(12, tag="a"), houses(12, tag="b")
    store.put("city", a)
    stop = threading.Event()
    seen: list[str] = []
    errors: list[BaseException] = []

    def writer() -> None:
        try:
            for k in range(6):
                store.put("city", b if k % 2 == 0 else a)
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)
        finally:
            stop.set()

    def reader() -> None:
        while not stop.is_set():
            meta = store.meta("city")
            try:
                rows = store.rows(meta, tuple(meta.bbox), props=True)
            except VersionGone:
                continue  # the service reads the layer again
            tags = {orjson.loads(p)["tag"] for p in rows.props}
            seen.append("".join(sorted(tags)))
            assert len(rows.fids) == 144, len(rows.fids)

    threads = [threading.Thread(target=writer), *(threading.Thread(target=reader) for _ in range(2))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors
    assert seen and set(seen) <= {"a", "b"}, set(seen)


_KILLED_IMPORT = """
import sys
from service.layers.gpkg import GeoPackageStore
from service.layers.postgis import PostGISStore
from tests.layers._city import houses
kind, where = sys.argv[1], sys.argv[2]
store = GeoPackageStore(where) if kind == "geopackage" else PostGISStore(where)
p = houses(450, tag="new")
print("writing", flush=True)
store.put("city", p)
print("done", flush=True)
"""


def test_an_import_killed_half_way_leaves_the_previous_version(store, tmp_path):
    old, _ = store.put("city", houses(6, tag="old"))
    where = str(store.root.parent) if store.kind == "geopackage" else store.url
    with subprocess.Popen(
        [sys.executable, "-c", _KILLED_IMPORT, store.kind, where], stdout=subprocess.PIPE, text=True
    ) as proc:
        assert proc.stdout.readline().strip() == "writing"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not _writing(store):
            time.sleep(0.02)
        assert _writing(store), "the import never started writing"
        proc.kill()
        proc.wait(30)
    assert proc.returncode != 0
    assert store.meta("city") == old
    rows = store.rows(old, tuple(old.bbox), props=True)
    assert len(rows.fids) == 36 and {orjson.loads(p)["tag"] for p in rows.props} == {"old"}
    assert [m.name for m in store.list()] == ["city"]
    # and the next import goes through
    assert store.put("city", houses(3, tag="next"))[0].features == 9


def _writing(store) -> bool:
    """Whether a new version is half-written: a partial file, or a table being filled."""
    if store.kind == "geopackage":
        return any(".partial" in f.name for f in (store.root / "city").iterdir())
    with store._conn() as c:
        # Another session's uncommitted COPY holds a lock on its new table.
        row = c.execute(
            "SELECT count(*) FROM pg_locks l JOIN pg_stat_activity a ON a.pid = l.pid "
            "WHERE a.query ILIKE 'COPY%' AND a.pid <> pg_backend_pid()"
        ).fetchone()
    return bool(row[0])


def test_the_same_features_again_leave_the_version_as_it_was(store):
    first, _ = store.put("city", houses(3))
    time.sleep(1.1)  # a new second, so a rewritten created time would show
    again, created = store.put("city", houses(3))
    assert not created and again == first == store.meta("city")
