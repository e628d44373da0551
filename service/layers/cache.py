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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from ..errors import Deadline, TooMuchData
from .model import LayerMeta
from .parts import Parts, feature_parts
from .store import Box, Rows, Store, VersionGone

TREE_FEATURES = 256  # more features than this are tested against a region through a tree of their boxes
MAX_TILES = 1024  # a region over more tiles than this is fetched whole, past the cache
TILE_SLACK = 4  # the tiles around a route may hold this many times the vertices it may use
# What a cached feature costs in RSS, measured with bench/bench_cache_memory.py:
# 1e5 houses of 5 vertices, 2e5 points and 2e4 polygons of 1001 vertices
# came to 434, 475 and 16 924 bytes a feature; these two fit all three within 25%.
PER_FEATURE = 440  # the shapely object, its id, the parts' arrays and lists
PER_VERTEX = 17  # GEOS's and the parts' coordinates
PER_TREE = 84  # a tile's tree of its features' boxes, measured the same way (2e5 boxes in 10 trees)


@dataclass
class Tile:
    fids: NDArray[np.int64]
    ids: list[bytes]
    geoms: NDArray[np.object_]
    parts: Parts  # each feature's coordinate arrays, computed once here, not once per request
    nbytes: int
    boxes: NDArray[np.float64]  # each feature's (x0, y0, x1, y1), as the store's index has it
    vertices: NDArray[np.int64]  # and its vertices: a region's count, read from the tiles it has
    tree: shapely.STRtree  # of the features' boxes, built once here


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
    """The rows (or rows ``sel`` of them) as a tile, its size counted for the cache as
    the resident memory it takes (see PER_FEATURE)."""
    if sel is None:
        sel = np.arange(len(rows.fids))
    geoms = rows.shapes()[sel]
    parts = feature_parts(geoms)
    counts = shapely.get_num_coordinates(geoms).astype(np.int64)
    nbytes = (
        (PER_FEATURE + PER_TREE) * len(sel)
        + PER_VERTEX * int(counts.sum())
        + sum(len(rows.ids[r]) for r in sel)
    )
    boxes = shapely.bounds(geoms).reshape(-1, 4)
    return Tile(
        rows.fids[sel],
        [rows.ids[r] for r in sel],
        geoms,
        parts,
        nbytes,
        boxes,
        counts,
        shapely.STRtree(geoms),
    )


class TileCache:
    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._tiles: OrderedDict[tuple[Any, ...], Tile] = OrderedDict()
        self._lock = threading.Lock()
        self.bytes = self.hits = self.misses = 0

    def has(self, key: tuple[Any, ...]) -> bool:
        """Whether the tile is cached, looked at without counting a hit or a miss."""
        with self._lock:
            return key in self._tiles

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


def region(
    store: Store,
    cache: TileCache,
    meta: LayerMeta,
    area: Any,
    *,
    max_vertices: int | None = None,
    expired: Callable[[], bool] | None = None,
    ptr: str = "/obstacles",
) -> Fetched:
    """The features of ``meta``'s version that meet ``area`` (a lon/lat shapely
    polygon, or the pieces of one cut at the antimeridian), through the cache;
    raises VersionGone when that version is gone.

    Before any geometry is read, the features whose boxes meet the area's box
    are counted from the index: above ``max_vertices`` of them is TooMuchData,
    and what is read for the tiles around is bounded to a few times that.
    With every tile cached, nothing is read, and the count is of the features
    that meet the area itself: a thin sleeve across a map (a plan's path on its
    mesh) is bounded by the footprints along it, not by all those in its box.
    Their shapes are tested against the area first, work bounded by the cache's
    own size.
    ``expired()`` (the deadline, the client gone) is asked before each read."""
    t0 = time.perf_counter()
    d = meta.tile_deg
    info: dict[str, Any] = {"name": meta.name, "version": meta.version, "store": store.kind}
    tiles: list[Tile] = []
    info["tiles"] = info["tiles_cached"] = 0

    def in_time() -> None:
        if expired is not None and expired():
            raise Deadline(
                f"the deadline passed while layer {meta.name!r} was read; send a longer deadline_ms"
            )

    def bounded(box: Box, cap: int | None, what: str) -> None:
        """TooMuchData when the features whose boxes meet ``box`` have more than ``cap`` vertices,
        counted from the store's index."""
        if cap is None:
            return
        v = store.count(meta, box)[1]
        if v > cap:
            raise TooMuchData(
                f"{v} vertices of layer {meta.name!r} lie {what} (counted from its index), above the limit of "
                f"{max_vertices} (STON_MAX_OBSTACLE_VERTICES); send a shorter route",
                ptr,
            )
        in_time()

    for piece in getattr(area, "geoms", [area]):
        x0, y0, x1, y1 = (float(v) for v in piece.bounds)
        ix = range(math.floor(x0 / d), math.floor(x1 / d) + 1)
        iy = range(math.floor(y0 / d), math.floor(y1 / d) + 1)
        if len(ix) * len(iy) > MAX_TILES:
            bounded((x0, y0, x1, y1), max_vertices, "near the route")
            tiles.append(_tile(store.rows(meta, (x0, y0, x1, y1))))
            continue
        keys = {(i, j): (store.kind, meta.name, meta.version, i, j) for i in ix for j in iy}
        have = {ij: cache.get(k) for ij, k in keys.items()}
        missing = [ij for ij, t in have.items() if t is None]
        # With every tile cached nothing is read, and the count is of what the area meets (below).
        if missing:
            bounded((x0, y0, x1, y1), max_vertices, "near the route")
            box = _box_of(missing, d)
            bounded(
                box,
                None if max_vertices is None else TILE_SLACK * max_vertices,
                "in the tiles around the route",
            )
            for ij, t in _fetch_tiles(store, meta, missing).items():
                cache.put(keys[ij], t)
                have[ij] = t
        tiles += [t for t in have.values() if t is not None]
        info["tiles"] += len(keys)
        info["tiles_cached"] += len(keys) - len(missing)
    in_time()
    # Each tile's features that meet the area: through its tree, those whose boxes meet the cells
    # (a quarter of a tile wide) that the area meets, and of them those that meet the area.  A
    # long thin area (a sleeve round a path across a city) has a box over most of its tiles'
    # features, and its cells only those along it.
    shapely.prepare(area)
    cells = np.concatenate([_cells(piece, d / CELLS) for piece in getattr(area, "geoms", [area])])
    nears = [
        (t, np.unique(t.tree.query(cells)[1]) if len(t.fids) > TREE_FEATURES else np.arange(len(t.fids)))
        for t in tiles
    ]
    picked = [(t, near[shapely.intersects(area, t.geoms[near])]) for t, near in nears if len(near)]
    fids = np.concatenate([t.fids[k] for t, k in picked]) if picked else np.empty(0, dtype=np.int64)
    # A feature on a tile edge is in both tiles: kept once.
    fids, first = np.unique(fids, return_index=True)
    at = [(t, int(k)) for t, ks in picked for k in ks]
    kept = [at[k] for k in first.tolist()]
    geoms = np.empty(len(kept), dtype=object)
    geoms[:] = [t.geoms[k] for t, k in kept]
    if max_vertices is not None:
        v = sum(int(t.vertices[k]) for t, k in kept)
        if v > max_vertices:
            raise TooMuchData(
                f"{v} vertices of layer {meta.name!r} lie near the route, above the limit of {max_vertices} "
                "(STON_MAX_OBSTACLE_VERTICES); send a shorter route",
                ptr,
            )
    info["features_fetched"] = len(kept)
    info["fetch_ms"] = round((time.perf_counter() - t0) * 1e3, 3)
    return Fetched(meta, fids, [t.ids[k] for t, k in kept], geoms, [t.parts[k] for t, k in kept], info)


WARM_SHARE = 0.5  # a layer is read into the cache whole only when it takes at most this share of it
WARM_TILES = 256  # tiles read at a time


def warm(store: Store, cache: TileCache, meta: LayerMeta) -> int:
    """Read every tile of ``meta``'s version into the cache (those it lacks), when the whole layer
    takes at most :data:`WARM_SHARE` of it: the first plan in a region then reads no obstacle
    from the store.  Answers the tiles read; 0 when the layer is too large to warm."""
    if PER_FEATURE * meta.features + PER_VERTEX * meta.vertices > WARM_SHARE * cache.max_bytes:
        return 0
    d = meta.tile_deg
    x0, y0, x1, y1 = meta.bbox
    keys = {
        (i, j): (store.kind, meta.name, meta.version, i, j)
        for i in range(math.floor(x0 / d), math.floor(x1 / d) + 1)
        for j in range(math.floor(y0 / d), math.floor(y1 / d) + 1)
    }
    missing = [ij for ij, k in keys.items() if not cache.has(k)]
    for at in range(0, len(missing), WARM_TILES):
        for ij, t in _fetch_tiles(store, meta, missing[at : at + WARM_TILES]).items():
            cache.put(keys[ij], t)
    return len(missing)


CELLS = 4  # a region's area is tested against the features in cells of a tile's side over this


def _cells(area: Any, side: float) -> NDArray[np.object_]:
    """The cells of a grid of ``side`` that ``area`` (a polygon) meets, as boxes: a feature that
    meets the area has a box that meets one of them."""
    x0, y0, x1, y1 = area.bounds
    i = np.arange(math.floor(x0 / side), math.floor(x1 / side) + 1)
    j = np.arange(math.floor(y0 / side), math.floor(y1 / side) + 1)
    if len(i) * len(j) > 64 * MAX_TILES:  # the cells would cost more than the tree saves
        return np.array([shapely.box(x0, y0, x1, y1)], dtype=object)
    ii, jj = (a.ravel() for a in np.meshgrid(i, j))
    cells = shapely.box(ii * side, jj * side, (ii + 1) * side, (jj + 1) * side)
    shapely.prepare(area)
    return cells[shapely.intersects(area, cells)]


def _box_of(tiles: list[tuple[int, int]], d: float) -> Box:
    i0 = min(i for i, _ in tiles)
    i1 = max(i for i, _ in tiles)
    j0 = min(j for _, j in tiles)
    j1 = max(j for _, j in tiles)
    return (i0 * d, j0 * d, (i1 + 1) * d, (j1 + 1) * d)


def _fetch_tiles(
    store: Store, meta: LayerMeta, missing: list[tuple[int, int]]
) -> dict[tuple[int, int], Tile]:
    """One store query over the box of the missing tiles, shared out among them."""
    d = meta.tile_deg
    rows = store.rows(meta, _box_of(missing, d))
    boxes = shapely.box(*np.array([(i * d, j * d, (i + 1) * d, (j + 1) * d) for i, j in missing]).T)
    tile_of, row = shapely.STRtree(rows.shapes()).query(boxes, predicate="intersects")
    return {ij: _tile(rows, row[tile_of == k]) for k, ij in enumerate(missing)}


__all__ = ["Fetched", "TileCache", "VersionGone", "region", "warm"]
