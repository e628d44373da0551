"""The interface both layer stores keep, and what they answer with."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import orjson
import shapely
from numpy.typing import NDArray

from ..errors import VersionGone
from .model import LayerMeta, Match, Source

__all__ = ["MAX_ROW", "Box", "Rows", "Store", "VersionGone"]

Box = tuple[float, float, float, float]  # lon/lat: min lon, min lat, max lon, max lat
# Above any row number a store holds: a paging cursor past it is refused before a store sees it
# (SQLite's and PostgreSQL's integers are 64-bit, and a cursor is taken one past).
MAX_ROW = 2**62


@dataclass
class Rows:
    """Stored features: row numbers (the feature's index in the layer), ids as JSON, WKB.

    A store that parsed the shapes already (to test them against the box)
    passes them as ``geoms``, so nobody parses the WKB twice."""

    fids: NDArray[np.int64]
    ids: list[bytes]
    wkb: list[bytes]
    props: list[bytes] | None = None
    geoms: NDArray[np.object_] | None = None

    def shapes(self) -> NDArray[np.object_]:
        """The shapes as shapely geometries, parsed at most once."""
        if self.geoms is None:
            parsed = shapely.from_wkb(self.wkb) if self.wkb else []
            self.geoms = np.asarray(parsed, dtype=object)
        return self.geoms

    def feature_ids(self) -> list[bytes]:
        """Each feature's one id, as JSON: :func:`feature_id`."""
        return [feature_id(r, i) for r, i in zip(self.fids.tolist(), self.ids, strict=True)]


def feature_id(row: int, stored: bytes) -> bytes:
    """A feature's id, as JSON, the same in every answer and message: the id it came with
    (the GeoJSON ``id``, the file's id field or FID), or else its row in the layer."""
    return stored if stored != b"null" else b"%d" % row


def id_candidates(text: str) -> list[str]:
    """The stored forms (JSON) an id written in a URL may have: the string itself, and the
    number it spells, if it spells one.  A row stands for a feature with no id of its own."""
    out = [orjson.dumps(text).decode()]
    try:
        value = orjson.loads(text)
    except orjson.JSONDecodeError:
        return out
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        out.append(orjson.dumps(value).decode())
    return out


def as_row(text: str) -> int | None:
    """The row an id written in a URL names, for a feature with no id of its own."""
    return int(text) if text.isascii() and text.isdigit() and len(text) < 19 else None


class Store(Protocol):
    kind: str

    def put(self, name: str, source: Source, *, if_match: Match | None = None) -> tuple[LayerMeta, bool]:
        """Store a new version from ``source``'s chunks atomically, as the one writer of the layer;
        True when the layer is new.  PreconditionFailed when ``if_match`` does not hold."""

    def meta(self, name: str) -> LayerMeta | None: ...

    def list(self) -> list[LayerMeta]: ...

    def delete(self, name: str, *, if_match: Match | None = None) -> bool: ...

    def count(self, meta: LayerMeta, bbox: Box) -> tuple[int, int]:
        """Features whose boxes meet the lon/lat box, and their vertices, from the spatial index
        alone: no geometry is read."""

    def page(
        self, meta: LayerMeta, bbox: Box | None, *, after: int | None, limit: int, before: int | None = None
    ) -> Sequence[tuple[int, int]]:
        """The next ``limit`` rows in row order after row ``after`` whose boxes meet the lon/lat
        box, each with its vertex count, from the index alone; with ``before``, the last ``limit``
        rows before that one, nearest first."""

    def rows_of(self, meta: LayerMeta, rows: Sequence[int], bbox: Box | None) -> Rows:
        """Those rows' features whose shapes meet the box, with their properties."""

    def with_id(self, meta: LayerMeta, feature_id: str) -> Rows:
        """The features whose id (:func:`feature_id`) is ``feature_id`` as a URL writes it,
        with their properties: one, unless the data gave several the same id."""

    def rows(
        self,
        meta: LayerMeta,
        bbox: Box,
        *,
        props: bool = False,
        limit: int | None = None,
    ) -> Rows:
        """Features of ``meta``'s version whose geometry meets the lon/lat box, in row order,
        through the spatial index (what the tile cache reads; pages go through :meth:`page`)."""

    def mesh(self, meta: LayerMeta) -> bytes | None:
        """The navigation mesh stored beside ``meta``'s version (:mod:`.meshes` writes and reads
        it), or None."""

    def put_mesh(self, meta: LayerMeta, blob: bytes) -> None:
        """Store the mesh of ``meta``'s version beside it, while that version is in force; the
        meshes of versions gone go with them."""

    def state(self) -> dict[str, Any]:
        """For ``/readyz``: ``{"store": kind, "ok": bool, ...}``."""

    def close(self) -> None: ...
