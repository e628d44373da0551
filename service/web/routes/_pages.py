"""Pages of a stored layer's features, bounded before any geometry is read.

Both ways of reading a layer page by page, ``/v1/layers/{name}/features``
and OGC API – Features' ``/ogc/collections/{name}/items``, take their pages
from here, and the layer version they page through (:func:`meta_or_404`,
:func:`pinned`).  A page holds at most ``limit`` features and ``PAGE_VERTICES``
vertices, both counted from the store's index before a geometry is read, and
about ``PAGE_BYTES`` of GeoJSON.  Pages are keyed on row numbers, so a page
read forward (``after`` a row) or backward (``before`` one) is the same
whatever was read before it, and a replaced layer is noticed, not mixed in.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import LayerChanged
from ...layers import LayerMeta, Layers, check_name
from ...layers.store import Box, Rows
from ...problems import from_service, problem

MAX_FEATURES_LIMIT = 10_000  # the largest ``limit`` of features a page is asked for
PAGE_BYTES = 4 * 1024 * 1024  # of GeoJSON in one page
PAGE_VERTICES = 200_000  # of the features of one page, counted from the index before any is read


def meta_or_404(layers: Layers, name: str) -> LayerMeta:
    """The layer in force named ``name``, or 404."""
    check_name(name)
    meta = layers.current(name)
    if meta is None:
        raise problem("Unknown layer", f"no layer named {name!r} is stored")
    return meta


def pinned(layers: Layers, meta: LayerMeta, version: str) -> LayerMeta:
    """The metadata of an earlier version that a next link pages through, while the store keeps it.

    A version is the 16 hex digits of a hash; anything else names none (and never reaches a file
    name or a table name)."""
    if version == meta.version:
        return meta
    if not _VERSION.fullmatch(version):
        raise from_service(
            LayerChanged(
                f"layer {meta.name!r} has no version {version[:20]!r}; start again from the first page"
            )
        )
    return LayerMeta(**{**meta.__dict__, "version": version})


_VERSION = re.compile(r"[0-9a-f]{16}")  # a version: 16 hex digits of a hash


@dataclass
class Page:
    """Features as GeoJSON bytes in row order; ``first`` and ``last`` are the rows a page before
    and a page after start from, and ``more`` says whether rows remain in the direction read."""

    features: list[bytes]
    first: int | None
    last: int | None
    more: bool


def extent(meta: Any) -> Box:
    """A layer's lon/lat box, from its metadata."""
    b = meta.bbox
    return float(b[0]), float(b[1]), float(b[2]), float(b[3])


def read(
    store: Any,
    meta: Any,
    box: Box | None,
    *,
    after: int | None,
    before: int | None,
    limit: int,
    encode: Callable[[Rows], list[bytes]],
) -> Page:
    """The page after row ``after`` (or before row ``before``) of the features whose shapes meet
    ``box``; ``encode`` turns the rows read into one GeoJSON Feature each.

    The index gives candidates whose boxes meet ``box``; those whose shapes do not are dropped
    and more candidates read, so that a page is full unless a bound or the layer ends first.
    Every candidate read counts against the vertex bound, kept or not."""
    backward = before is not None
    cursor = before if backward else after
    kept: list[tuple[int, bytes]] = []  # nearest the starting cursor first
    vertices = size = 0
    more = True
    while more and len(kept) < limit:
        need = limit - len(kept)
        cand = store.page(
            meta, box, after=None if backward else cursor, before=cursor if backward else None, limit=need + 1
        )
        more = len(cand) > need
        take: list[int] = []
        full = False
        for row, nv in cand[:need]:  # nearest the cursor first
            if nv > PAGE_VERTICES:
                raise problem(
                    "Feature too large",
                    f"feature {row} of layer {meta.name!r} has {nv} vertices, more than a page holds "
                    f"({PAGE_VERTICES}); read the layer's GeoPackage or PostGIS table instead",
                )
            if vertices + nv > PAGE_VERTICES:
                full = more = True
                break
            take.append(row)
            vertices += nv
        if not take:
            break
        rows = store.rows_of(meta, sorted(take), box)
        got = list(zip(rows.fids.tolist(), encode(rows) if len(rows.fids) else [], strict=True))
        if backward:
            got.reverse()
        cursor = take[-1]  # past every row read, kept or not
        for fid, feature in got:
            if kept and size + len(feature) > PAGE_BYTES:
                full = more = True
                cursor = kept[-1][0]
                break
            kept.append((fid, feature))
            size += len(feature)
        if full:
            break
    first: int | None
    last: int | None
    if backward:
        kept.reverse()
        assert before is not None
        first = cursor if cursor is not None else before
        last = kept[-1][0] if kept else before - 1
    else:
        first = kept[0][0] if kept else (None if after is None else after + 1)
        last = cursor
    return Page([f for _, f in kept], first, last, more)


class Either:
    """A store read through two boxes at once (a box across the antimeridian, cut at 180°): the
    rows whose boxes or shapes meet either, each once, in row order.  The ``box`` its callers pass
    is ignored for its own two."""

    def __init__(self, store: Any, boxes: list[Box]) -> None:
        self.store, self.boxes = store, boxes

    def page(
        self, meta: Any, _box: Box | None, *, after: int | None, limit: int, before: int | None = None
    ) -> list[tuple[int, int]]:
        got: dict[int, int] = {}
        for b in self.boxes:
            for row, nv in self.store.page(meta, b, after=after, limit=limit, before=before):
                got[row] = nv
        rows = sorted(got, reverse=before is not None)[:limit]
        return [(r, got[r]) for r in rows]

    def rows_of(self, meta: Any, rows: Sequence[int], _box: Box | None) -> Rows:
        parts = [self.store.rows_of(meta, rows, b) for b in self.boxes]
        seen: dict[int, tuple[int, int]] = {}
        for k, part in enumerate(parts):
            for j, fid in enumerate(part.fids.tolist()):
                seen.setdefault(fid, (k, j))
        order = sorted(seen)
        pick = [seen[f] for f in order]
        shapes = [parts[k].shapes()[j] for k, j in pick]
        props = [parts[k].props[j] for k, j in pick] if all(p.props is not None for p in parts) else None
        return Rows(
            np.asarray(order, dtype=np.int64),
            [parts[k].ids[j] for k, j in pick],
            [parts[k].wkb[j] for k, j in pick] if all(len(p.wkb) == len(p.fids) for p in parts) else [],
            props,
            np.asarray(shapes, dtype=object),
        )
