"""Each worker's cache of layer features, by tile, bounded in bytes.

A tile is a square of the layer's own ``tile_deg`` in lon/lat; it holds the
features whose shapes meet it, as parsed shapely geometries.  Keys carry the
layer's version, and every request reads the version in force from the
store first, so a PUT that has answered is seen by the next request of
every worker and replica: an old version's tiles are never looked up again
and age out of the LRU.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from .model import LayerMeta
from .parts import Parts, feature_parts
from .store import Rows, Store, VersionGone

MAX_TILES = 1024  # a region over more tiles than this is fetched whole, past the cache
_OVERHEAD = 200  # bytes per cached feature beyond its WKB: the geometry object, the id


@dataclass
class Tile:
    fids: NDArray[np.int64]
    ids: list[bytes]
    geoms: NDArray[np.object_]
    parts: Parts  # each feature's coordinate arrays, computed once here, not once per request
    nbytes: int


@dataclass
class Fetched:
    """The features of a region: row numbers in the layer, ids as JSON, lon/lat shapes and their parts."""

    meta: LayerMeta
    fids: NDArray[np.int64]
    ids: list[bytes]
    geoms: NDArray[np.object_]
    parts: Parts
    info: dict[str, Any] = field(default_factory=dict)


def _tile(rows: Rows, sel: NDArray[np.intp] | None = None) -> Tile:
    """The rows (or rows ``sel`` of them) as a tile, its size counted for the cache:
    the WKB's bytes stand for the parsed shape's, and the coordinate arrays' are added."""
    if sel is None:
        sel = np.arange(len(rows.fids))
    geoms = rows.shapes()[sel]
    parts = feature_parts(geoms)
    coords = sum(v.nbytes if k != "polygon" else sum(r.nbytes for r in v) for f in parts for k, v in f)
    nbytes = sum(len(rows.wkb[r]) for r in sel) + _OVERHEAD * len(sel) + coords
    return Tile(rows.fids[sel], [rows.ids[r] for r in sel], geoms, parts, nbytes)


class TileCache:
    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._tiles: OrderedDict[tuple[Any, ...], Tile] = OrderedDict()
        self._lock = threading.Lock()
        self.bytes = self.hits = self.misses = 0

    def get(self, key: tuple[Any, ...]) -> Tile | None:
        with self._lock:
            t = self._tiles.get(key)
            if t is None:
                self.misses += 1
                return None
            self._tiles.move_to_end(key)
            self.hits += 1
            return t

    def put(self, key: tuple[Any, ...], tile: Tile) -> None:
        if tile.nbytes > self.max_bytes:
            return
        with self._lock:
            old = self._tiles.pop(key, None)
            if old is not None:
                self.bytes -= old.nbytes
            self._tiles[key] = tile
            self.bytes += tile.nbytes
            while self.bytes > self.max_bytes:
                _, gone = self._tiles.popitem(last=False)
                self.bytes -= gone.nbytes

    def stats(self) -> dict[str, Any]:
        with self._lock:
            looked = self.hits + self.misses
            return {
                "tiles": len(self._tiles),
                "bytes": self.bytes,
                "max_bytes": self.max_bytes,
                "hits": self.hits,
                "misses": self.misses,
                "hit_rate": self.hits / looked if looked else None,
            }


def region(store: Store, cache: TileCache, meta: LayerMeta, area: Any) -> Fetched:
    """The features of ``meta``'s version that meet ``area`` (a lon/lat shapely
    polygon, or the pieces of one cut at the antimeridian), through the cache;
    raises VersionGone when that version is gone."""
    t0 = time.perf_counter()
    d = meta.tile_deg
    info: dict[str, Any] = {"name": meta.name, "version": meta.version, "store": store.kind}
    tiles: list[Tile] = []
    info["tiles"] = info["tiles_cached"] = 0
    for piece in getattr(area, "geoms", [area]):
        x0, y0, x1, y1 = (float(v) for v in piece.bounds)
        ix = range(math.floor(x0 / d), math.floor(x1 / d) + 1)
        iy = range(math.floor(y0 / d), math.floor(y1 / d) + 1)
        if len(ix) * len(iy) > MAX_TILES:
            tiles.append(_tile(store.rows(meta, (x0, y0, x1, y1))))
            continue
        keys = {(i, j): (store.kind, meta.name, meta.version, i, j) for i in ix for j in iy}
        have = {ij: cache.get(k) for ij, k in keys.items()}
        missing = [ij for ij, t in have.items() if t is None]
        if missing:
            for ij, t in _fetch_tiles(store, meta, missing).items():
                cache.put(keys[ij], t)
                have[ij] = t
        tiles += [t for t in have.values() if t is not None]
        info["tiles"] += len(keys)
        info["tiles_cached"] += len(keys) - len(missing)
    fids = np.concatenate([t.fids for t in tiles]) if tiles else np.empty(0, dtype=np.int64)
    geoms = np.concatenate([t.geoms for t in tiles]) if tiles else np.empty(0, dtype=object)
    ids = [i for t in tiles for i in t.ids]
    parts = [p for t in tiles for p in t.parts]
    # A feature on a tile edge is in both tiles: keep it once.
    fids, first = np.unique(fids, return_index=True)
    geoms = geoms[first]
    hit = shapely.intersects(geoms, area) if len(geoms) else np.zeros(0, dtype=bool)
    info["features_fetched"] = int(hit.sum())
    info["fetch_ms"] = round((time.perf_counter() - t0) * 1e3, 3)
    kept = first[hit].tolist()
    return Fetched(meta, fids[hit], [ids[k] for k in kept], geoms[hit], [parts[k] for k in kept], info)


def _fetch_tiles(
    store: Store, meta: LayerMeta, missing: list[tuple[int, int]]
) -> dict[tuple[int, int], Tile]:
    """One store query over the box of the missing tiles, shared out among them."""
    d = meta.tile_deg
    i0 = min(i for i, _ in missing)
    i1 = max(i for i, _ in missing)
    j0 = min(j for _, j in missing)
    j1 = max(j for _, j in missing)
    rows = store.rows(meta, (i0 * d, j0 * d, (i1 + 1) * d, (j1 + 1) * d))
    boxes = shapely.box(*np.array([(i * d, j * d, (i + 1) * d, (j + 1) * d) for i, j in missing]).T)
    tile_of, row = shapely.STRtree(rows.shapes()).query(boxes, predicate="intersects")
    return {ij: _tile(rows, row[tile_of == k]) for k, ij in enumerate(missing)}


__all__ = ["Fetched", "TileCache", "VersionGone", "region"]
