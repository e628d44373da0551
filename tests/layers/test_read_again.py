"""One rule for a layer version replaced while it is read: read once more at the current
version, unless the reader is pinned to the one it had; a second miss is 409 "Layer changed"."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from service.errors import VersionGone
from service.layers import Layers
from service.layers.gpkg import GeoPackageStore
from service.layers.model import Prepared
from service.problems import Problem


def _layers(tmp_path):
    store = GeoPackageStore(tmp_path)
    polys = np.array([shapely.box(0, 0, 1, 1)], dtype=object)
    store.put("a", Prepared(polys, [None], [b"{}"]))
    return Layers(store, 1 << 20)


def test_a_version_gone_is_read_again_once_at_the_current_one(tmp_path):
    layers = _layers(tmp_path)
    meta = layers.current("a")
    seen = []

    def read(m):
        seen.append(m.version)
        if len(seen) == 1:
            raise VersionGone("gone")
        return "page"

    assert layers.read_again(meta, read) == "page" and seen == [meta.version, meta.version]


@pytest.mark.parametrize("pinned", [False, True])
def test_a_second_miss_or_a_pinned_reader_gets_409(tmp_path, pinned):
    layers = _layers(tmp_path)
    meta = layers.current("a")
    calls = []

    def read(m):
        calls.append(m)
        raise VersionGone("gone")

    with pytest.raises(Problem) as e:
        layers.read_again(meta, read, pinned=pinned)
    assert e.value.status == 409 and "replaced or removed while it was read" in str(e.value.detail)
    assert len(calls) == (1 if pinned else 2)


def test_a_layer_removed_meanwhile_gets_what_fresh_says(tmp_path):
    layers = _layers(tmp_path)
    meta = layers.current("a")

    def read(m):
        raise VersionGone("gone")

    with pytest.raises(LookupError):
        layers.read_again(meta, read, fresh=lambda: (_ for _ in ()).throw(LookupError("404")))
