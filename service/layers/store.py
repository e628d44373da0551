"""The interface both layer stores keep, and what they answer with."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import shapely
from numpy.typing import NDArray

from .model import LayerMeta, Prepared

Box = tuple[float, float, float, float]  # lon/lat: min lon, min lat, max lon, max lat


class VersionGone(Exception):
    """The version a reader was sent to has been replaced twice since: read the layer again."""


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


class Store(Protocol):
    kind: str

    def put(self, name: str, prepared: Prepared) -> tuple[LayerMeta, bool]:
        """Store a new version atomically; True when the layer is new."""

    def meta(self, name: str) -> LayerMeta | None: ...

    def list(self) -> list[LayerMeta]: ...

    def delete(self, name: str) -> bool: ...

    def rows(self, meta: LayerMeta, bbox: Box, *, props: bool = False, limit: int | None = None) -> Rows:
        """Features of ``meta``'s version whose geometry meets the lon/lat box, through the spatial index."""

    def state(self) -> dict[str, Any]:
        """For ``/readyz``: ``{"store": kind, "ok": bool, ...}``."""

    def close(self) -> None: ...
