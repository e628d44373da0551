"""The per-worker tile cache: bounded in bytes, least recently used out first."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from service.layers.cache import Tile, TileCache


def _tile(nbytes: int) -> Tile:
    geoms = np.array([shapely.Point(0, 0)], dtype=object)
    return Tile(
        np.zeros(1, dtype=np.int64),
        [b"1"],
        geoms,
        [[]],
        nbytes,
        np.zeros((1, 4)),
        np.ones(1, np.int64),
        shapely.STRtree(geoms),
    )


def test_the_byte_bound_holds_and_the_least_recent_goes_first():
    cache = TileCache(max_bytes=1000)
    for k in range(5):
        cache.put(("s", "city", "v1", k, 0), _tile(300))
        assert cache.bytes <= 1000
    assert cache.stats()["tiles"] == 3
    assert cache.get(("s", "city", "v1", 0, 0)) is None  # evicted
    assert cache.get(("s", "city", "v1", 2, 0)) is not None  # now the most recent
    cache.put(("s", "city", "v1", 5, 0), _tile(300))
    assert cache.get(("s", "city", "v1", 2, 0)) is not None
    assert cache.get(("s", "city", "v1", 3, 0)) is None
    stats = cache.stats()
    assert stats["hits"] == 2 and stats["misses"] == 2 and stats["hit_rate"] == 0.5


def test_a_tile_larger_than_the_cache_is_not_kept_and_zero_disables_it():
    cache = TileCache(max_bytes=100)
    cache.put(("k",), _tile(101))
    assert cache.get(("k",)) is None and cache.bytes == 0
    off = TileCache(max_bytes=0)
    off.put(("k",), _tile(1))
    assert off.get(("k",)) is None


def test_replacing_a_key_keeps_the_count_right():
    cache = TileCache(max_bytes=1000)
    cache.put(("k",), _tile(400))
    cache.put(("k",), _tile(500))
    assert cache.bytes == 500 and cache.stats()["tiles"] == 1


def test_a_region_whose_tiles_are_cached_is_counted_from_them_and_bounded_alike(store):
    """The vertex bound of a region is the store index's count until its tiles are cached, then
    that of the features that meet the area, read without the store: over real footprints, the
    same features fetched, refused above the limit, and no store query for it."""

    from service.errors import TooMuchData
    from service.layers.cache import region
    from service.layers.model import Prepared

    from .. import datasets

    geoms = datasets.bubenec_lonlat()
    meta, _ = store.put("town", Prepared(geoms, list(range(len(geoms))), [b"{}"] * len(geoms)))
    x0, y0, x1, y1 = shapely.total_bounds(geoms)
    area = shapely.box(x0, y0, (x0 + x1) / 2, (y0 + y1) / 2)
    cache = TileCache(64 << 20)
    indexed = store.count(meta, area.bounds)[1]
    first = region(store, cache, meta, area, max_vertices=indexed)  # read through the store, and cached
    meeting = int(shapely.get_num_coordinates(first.geoms).sum())
    assert meeting <= indexed
    counted = []
    real = store.count
    store.count = lambda m, box: counted.append(box) or real(m, box)
    again = region(store, cache, meta, area, max_vertices=meeting)
    assert counted == [] and np.array_equal(again.fids, first.fids)
    with pytest.raises(TooMuchData, match=f"^{meeting} vertices"):
        region(store, cache, meta, area, max_vertices=meeting - 1)
    assert counted == []
    store.count = real
    fresh = TileCache(64 << 20)
    with pytest.raises(TooMuchData, match=f"^{indexed} vertices .*counted from its index"):
        region(store, fresh, meta, area, max_vertices=indexed - 1)


def test_a_thin_sleeve_across_a_cached_layer_is_bounded_by_what_it_meets_not_its_box(store):
    """A sleeve a few metres wide corner to corner across real footprints (a plan's path on the
    layer's mesh) meets a few of them, though its box holds them all: once the tiles are cached it
    is fetched within a limit of what it meets, and refused one vertex below that.  Uncached, the
    index counts its box, and refuses it."""

    from service.errors import TooMuchData
    from service.layers.cache import region
    from service.layers.model import Prepared

    from .. import datasets

    geoms = datasets.bubenec_lonlat()
    meta, _ = store.put("town", Prepared(geoms, list(range(len(geoms))), [b"{}"] * len(geoms)))
    x0, y0, x1, y1 = shapely.total_bounds(geoms)
    sleeve = shapely.LineString([(x0, y0), (x1, y1)]).buffer(3e-5)
    meets = shapely.intersects(geoms, sleeve)
    meeting = int(shapely.get_num_coordinates(geoms[meets]).sum())
    boxed = store.count(meta, sleeve.bounds)[1]
    assert 0 < meeting < boxed / 3
    with pytest.raises(TooMuchData, match=f"^{boxed} vertices .*counted from its index"):
        region(store, TileCache(64 << 20), meta, sleeve, max_vertices=meeting)
    cache = TileCache(64 << 20)
    region(store, cache, meta, sleeve)  # the tiles read, and cached
    got = region(store, cache, meta, sleeve, max_vertices=meeting)
    assert sorted(got.ids) == sorted(str(k).encode() for k in np.flatnonzero(meets))
    with pytest.raises(TooMuchData, match=f"^{meeting} vertices .*near the route"):
        region(store, cache, meta, sleeve, max_vertices=meeting - 1)


@pytest.mark.parametrize("tree", [4, 256])
def test_a_region_is_every_feature_that_meets_its_area_and_no_other(store, tree, monkeypatch):
    """Through the tiles' trees and the area's cells (above ``tree`` features a tile), or feature by
    feature: a thin sleeve across the map, a wide box and a point's neighbourhood fetch exactly
    the features that meet them, each once, cached or not."""

    from service.layers import cache as tiles
    from service.layers.cache import region

    monkeypatch.setattr(tiles, "TREE_FEATURES", tree)
    from service.layers.model import Prepared

    from .. import datasets

    geoms = datasets.bubenec_lonlat()
    meta, _ = store.put("town", Prepared(geoms, list(range(len(geoms))), [b"{}"] * len(geoms)))
    x0, y0, x1, y1 = shapely.total_bounds(geoms)
    areas = [
        shapely.LineString([(x0, y0), (x1, y1)]).buffer(2e-5),
        shapely.box(x0, y0, (x0 + x1) / 2, y1),
        shapely.Point((x0 + x1) / 2, (y0 + y1) / 2).buffer(3e-4),
    ]
    cache = TileCache(64 << 20)
    for area in areas:
        want = np.flatnonzero(shapely.intersects(geoms, area))
        for _ in range(2):  # read through the store, then from the cache
            got = region(store, cache, meta, area)
            assert sorted(got.ids) == sorted(str(k).encode() for k in want)
            assert len(set(got.fids.tolist())) == len(got.fids) == len(got.geoms) == len(got.parts)
