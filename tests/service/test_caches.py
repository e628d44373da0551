"""What the service keeps between requests is bounded: each cache filled past its limit keeps
within it, and what it keeps gives the same answers as what it makes anew."""

from __future__ import annotations

import threading

import pytest
from pyproj import CRS

from service.errors import UnknownCRS
from service.geo import projection
from service.geo._lru import Lru


def _site(k: int) -> str:
    return f"+proj=tmerc +lat_0=50 +lon_0={14 + k * 1e-3:.3f} +k=1 +x_0=1000 +y_0=1000 +ellps=WGS84 +units=m"


def test_the_crs_cache_keeps_its_entries_and_bytes_when_filled_past_them():
    cache = projection.CRS_CACHE
    texts = [_site(k) for k in range(cache.entries + 40)]
    for t in texts:
        crs = projection.parse_crs(t)
        projection.crs_name(crs)
        projection.to_wgs84(crs)
        assert len(cache) <= cache.entries
        assert cache.nbytes <= cache.max_bytes
    assert len(cache) == cache.entries
    # The most recent are kept, the first have gone, and a kept one is the same object again.
    assert cache.get(texts[-1]) is not None and cache.get(texts[0]) is None
    assert projection.parse_crs(texts[-1]) is cache.get(texts[-1]).crs  # type: ignore[union-attr]
    # What is kept answers as a CRS made anew does.
    assert projection.crs_name(projection.parse_crs(texts[-1])) == CRS.from_user_input(texts[-1]).to_string()


def test_a_byte_bound_evicts_before_the_entry_bound_and_an_entry_too_big_is_not_kept():
    lru: Lru[str, int] = Lru(entries=100, max_bytes=1000, cost=len)
    for k in range(30):
        lru.put(f"{k:03d}" + "x" * 97, k)  # 100 bytes each
        assert lru.nbytes <= 1000
    assert len(lru) == 10
    assert lru.get("029" + "x" * 97) == 29 and lru.get("000" + "x" * 97) is None
    lru.put("y" * 1001, -1)
    assert lru.get("y" * 1001) is None and len(lru) == 10
    # Reading an entry keeps it longest.
    lru.get("020" + "x" * 97)
    lru.put("new" + "x" * 97, 99)
    assert lru.get("020" + "x" * 97) == 20 and lru.get("021" + "x" * 97) is None


def test_the_lru_holds_under_threads():
    lru: Lru[int, int] = Lru(entries=50, max_bytes=10**9, cost=lambda k: 1)

    def fill(base: int) -> None:
        for k in range(2000):
            lru.put(base + k, k)
            lru.get(base + k // 2)

    threads = [threading.Thread(target=fill, args=(b * 10_000,)) for b in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(lru) == 50 and lru.nbytes == 50


def test_the_plane_cache_keeps_its_limit():
    projection._plane.cache_clear()
    for k in range(100):
        projection._plane(
            f"+proj=gnom +lat_0={k * 0.1:.10f} +lon_0=14.0000000000 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
    info = projection._plane.cache_info()
    assert info.maxsize is not None and info.currsize == info.maxsize <= 16


def test_a_crs_text_above_the_limit_is_refused_before_it_is_parsed_or_kept():
    before = len(projection.CRS_CACHE)
    long = "+proj=tmerc " + " " * projection.MAX_CRS_CHARS + "+k=1"
    with pytest.raises(UnknownCRS, match="characters long, above the limit"):
        projection.parse_crs(long)
    assert len(projection.CRS_CACHE) == before and projection.CRS_CACHE.get(long) is None
