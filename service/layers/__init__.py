"""Obstacle layers: features stored once, spatially indexed, referenced by name.

Two stores keep one interface (:mod:`.store`): a GeoPackage file per layer
under ``STON_DATA_DIR`` (the default, embedded), and PostGIS when
``STON_DATABASE_URL`` is set (shared by replicas).  Each worker caches the
features it fetched by tile (:mod:`.cache`).
"""

from __future__ import annotations

from typing import Any

from ..problems import Problem
from .cache import Fetched, TileCache, region
from .model import LayerMeta, StoreUnavailable, check_name
from .store import Store, VersionGone

RETRY_AFTER_S = 5


def unavailable(e: StoreUnavailable) -> Problem:
    return Problem(
        503,
        "Layer store unavailable",
        f"{e}; requests with inline obstacles are not affected",
        headers={"Retry-After": str(RETRY_AFTER_S)},
    )


class Layers:
    """A worker's view of the store: metadata always fresh, features through the cache."""

    def __init__(self, store: Store, cache_bytes: int) -> None:
        self.store = store
        self.cache = TileCache(cache_bytes)

    def call(self, fn: Any, *args: Any, **kw: Any) -> Any:
        """A store call whose unavailability is a 503."""
        try:
            return fn(*args, **kw)
        except StoreUnavailable as e:
            raise unavailable(e) from None

    def current(self, name: str) -> LayerMeta | None:
        return self.call(self.store.meta, name)

    def region(self, meta: LayerMeta, area: Any) -> Fetched:
        """The features of ``area``; a version replaced meanwhile is read again, once."""
        for attempt in range(2):
            try:
                return self.call(region, self.store, self.cache, meta, area)
            except VersionGone:
                fresh = self.current(meta.name)
                if fresh is None or attempt:
                    raise Problem(
                        409,
                        "Layer changed",
                        f"layer {meta.name!r} was replaced or removed while it was read; retry",
                    ) from None
                meta = fresh
        raise AssertionError("unreachable")

    def close(self) -> None:
        self.store.close()


def open_store(data_dir: str, database_url: str | None) -> Store:
    if database_url:
        from .postgis import PostGISStore

        return PostGISStore(database_url)
    from .gpkg import GeoPackageStore

    return GeoPackageStore(data_dir)


__all__ = [
    "Fetched",
    "LayerMeta",
    "Layers",
    "Store",
    "StoreUnavailable",
    "check_name",
    "open_store",
    "unavailable",
]
