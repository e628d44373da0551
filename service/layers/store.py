"""The interface both layer stores keep, and what they answer with."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .model import LayerMeta, Prepared

Box = tuple[float, float, float, float]  # lon/lat: min lon, min lat, max lon, max lat


class VersionGone(Exception):
    """The version a reader was sent to has been replaced twice since: read the layer again."""


@dataclass
class Rows:
    """Stored features: row numbers (the feature's index in the layer), ids as JSON, WKB."""

    fids: NDArray[np.int64]
    ids: list[bytes]
    wkb: list[bytes]
    props: list[bytes] | None = None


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
