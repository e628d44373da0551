"""The per-worker tile cache: bounded in bytes, least recently used out first."""

from __future__ import annotations

import numpy as np

from service.layers.cache import Tile, TileCache


def _tile(nbytes: int) -> Tile:
    return Tile(np.zeros(1, dtype=np.int64), [b"1"], np.empty(1, dtype=object), [[]], nbytes)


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
