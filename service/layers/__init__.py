"""Obstacle layers: features stored once, spatially indexed, referenced by name.

Two stores keep one interface (:mod:`.store`): a GeoPackage file per layer
under ``STON_DATA_DIR`` (the default, embedded), and PostGIS when
``STON_DATABASE_URL`` is set (shared by replicas).  Each worker caches the
features it fetched by tile (:mod:`.cache`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from ..errors import LayerChanged, ServiceError, StoreUnavailable, VersionGone
from ..problems import from_service
from .cache import Fetched, TileCache, region, warm
from .meshes import LayerMesh, Meshes
from .model import LayerMeta, check_name
from .store import Store

T = TypeVar("T")


class Layers:
    """A worker's view of the store: metadata always fresh, features through the cache, and each
    layer version's navigation mesh once it is built."""

    def __init__(
        self,
        store: Store,
        cache_bytes: int,
        mesh_bytes: int = 512 * 1024 * 1024,
        mesh_vertices: int = 2_000_000,
        recent_bytes: int = 64 * 1024 * 1024,
    ) -> None:
        self.store = store
        self.cache = TileCache(cache_bytes)
        # A meshed layer's tiles are read in once its mesh is ready (when they fit the cache well):
        # a plan on the mesh reads its obstacles from memory, not the store, even the first time.
        self.meshes = Meshes(store, mesh_bytes, mesh_vertices, on_ready=lambda m: warm(store, self.cache, m))
        # The meshes of inline obstacles sent again (Meshes.recent), in a bound of their own: a
        # flood of them never pushes out a layer's.
        self.recent = Meshes(store, recent_bytes, mesh_vertices)

    def call(self, fn: Any, *args: Any, **kw: Any) -> Any:
        """A store call whose failures are answered from the error table (503, 507, 412, ...)."""
        try:
            return fn(*args, **kw)
        except ServiceError as e:
            raise from_service(e) from None

    def current(self, name: str) -> LayerMeta | None:
        return self.call(self.store.meta, name)

    def region(self, meta: LayerMeta, area: Any, **bounds: Any) -> Fetched:
        """The features of ``area``; a version replaced meanwhile is read again, once.
        ``bounds``: ``max_vertices``, ``expired`` and ``ptr``, as :func:`.cache.region` takes them."""
        return self.read_again(
            meta, lambda m: self.call_raw(region, self.store, self.cache, m, area, **bounds)
        )

    def read_again(
        self,
        meta: LayerMeta,
        read: Callable[[LayerMeta], T],
        *,
        fresh: Callable[[], LayerMeta | None] | None = None,
        pinned: bool = False,
    ) -> T:
        """``read(meta)``; should its version be replaced while it is read (VersionGone), once more
        with the version ``fresh()`` gives (by default the current one), unless the caller is
        ``pinned`` to that version.  Then 409 "Layer changed": the client may retry."""
        name = meta.name
        for attempt in range(2):
            try:
                return read(meta)
            except VersionGone:
                now = None if attempt or pinned else fresh() if fresh else self.current(name)
                if now is None:
                    raise from_service(
                        LayerChanged(f"layer {name!r} was replaced or removed while it was read; retry")
                    ) from None
                meta = now
        raise AssertionError("unreachable")

    def call_raw(self, fn: Any, *args: Any, **kw: Any) -> Any:
        """As :meth:`call`, but VersionGone is left to the caller, which may read again."""
        try:
            return fn(*args, **kw)
        except VersionGone:
            raise
        except ServiceError as e:
            raise from_service(e) from None

    def close(self) -> None:
        self.store.close()


def open_layers(data_dir: str | None, database_url: str | None) -> Layers:
    """The store the service would open with these settings (each None: the environment's), with its cache."""
    from ..settings import Settings

    s = Settings()
    url = database_url or (s.database_url.get_secret_value() if s.database_url else None)
    return Layers(
        open_store(data_dir or s.data_dir, url),
        s.layer_cache_bytes,
        s.mesh_cache_bytes,
        s.max_mesh_vertices,
        s.recent_mesh_bytes,
    )


def open_store(data_dir: str, database_url: str | None) -> Store:
    if database_url:
        from .postgis import PostGISStore

        return PostGISStore(database_url)
    from .gpkg import GeoPackageStore

    return GeoPackageStore(data_dir)


__all__ = [
    "Fetched",
    "LayerMesh",
    "LayerMeta",
    "Layers",
    "Meshes",
    "Store",
    "StoreUnavailable",
    "check_name",
    "open_layers",
    "open_store",
]
