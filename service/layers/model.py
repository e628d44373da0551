"""What a stored obstacle layer is: its name, its metadata, and the import
that turns features in any CRS into what both stores hold.

A layer is kept in WGS 84 lon/lat.  Repairs happen once, here, at import:
invalid polygons get ``make_valid``, exact duplicates are merged into the
first, empty geometries are dropped, and a geometry type the solver cannot
use is refused with its feature index.  The version is a hash of what is
stored, so the same features give the same version in either store.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import orjson
import shapely
from numpy.typing import NDArray

from ..problems import Problem, invalid, quote

NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")
# GEOS type ids the solver takes (a LinearRing is a closed line).
_TYPES = {0: "Point", 1: "LineString", 2: "LineString", 3: "Polygon", 4: "MultiPoint"}
_TYPES |= {5: "MultiLineString", 6: "MultiPolygon", 7: "GeometryCollection"}
TILE_FEATURES = 256  # features per cache tile, on average over the layer's box


class StoreUnavailable(Exception):
    """The layer store cannot be reached: layer requests get 503, inline ones go on."""


def check_name(name: str) -> str:
    """A layer name, or 422.  Names never reach a file path or SQL as they are."""
    if not NAME.fullmatch(name):
        message = (
            f"layer name {quote(name)} must match [a-z0-9][a-z0-9_-]{{0,63}}: lower-case letters, "
            "digits, '_' and '-', starting with a letter or digit"
        )
        raise Problem(422, "Invalid layer name", message, errors=[{"parameter": "name", "message": message}])
    return name


@dataclass(frozen=True)
class LayerMeta:
    """A layer's metadata, as ``GET /v1/layers/{name}`` answers it."""

    name: str
    version: str
    features: int
    vertices: int
    geometry_types: dict[str, int]
    bbox: list[float]  # lon/lat: min lon, min lat, max lon, max lat
    created: str  # ISO 8601, UTC
    repairs: dict[str, Any]
    tile_deg: float  # the cache's tile size for this layer
    store: str = ""

    def doc(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("tile_deg")
        return out

    @classmethod
    def load(cls, raw: dict[str, Any]) -> LayerMeta:
        return cls(**{k: raw[k] for k in cls.__dataclass_fields__ if k in raw})


@dataclass
class Prepared:
    """Features ready to store: lon/lat geometries, their ids and properties."""

    geoms: NDArray[np.object_]
    ids: list[Any]
    props: list[bytes]  # each feature's properties as JSON
    repairs: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.geoms)

    def id_json(self) -> list[bytes]:
        return [orjson.dumps(i) for i in self.ids]

    def version(self) -> str:
        h = hashlib.sha256()
        for wkb, i, p in zip(shapely.to_wkb(self.geoms), self.id_json(), self.props, strict=True):
            h.update(len(wkb).to_bytes(8, "little") + wkb + i + b"\0" + p + b"\0")
        return h.hexdigest()[:16]

    def meta(self, name: str, created: str, store: str) -> LayerMeta:
        kinds = shapely.get_type_id(self.geoms)
        types = {_TYPES[int(k)]: int(n) for k, n in zip(*np.unique(kinds, return_counts=True), strict=True)}
        if len(self):
            x0, y0, x1, y1 = (float(v) for v in shapely.total_bounds(self.geoms))
        else:
            x0 = y0 = x1 = y1 = 0.0
        return LayerMeta(
            name=name,
            version=self.version(),
            features=len(self),
            vertices=int(shapely.get_num_coordinates(self.geoms).sum()),
            geometry_types=types,
            bbox=[x0, y0, x1, y1],
            created=created,
            repairs=self.repairs,
            tile_deg=tile_size(len(self), x1 - x0, y1 - y0),
            store=store,
        )


def tile_size(n: int, width: float, height: float) -> float:
    """A tile side in degrees holding about TILE_FEATURES features on average."""
    if n <= TILE_FEATURES:
        return 1.0
    side = math.sqrt(max(width * height, 1e-12) * TILE_FEATURES / n)
    return float(min(1.0, max(side, 1e-4)))


def prepare(
    geoms: NDArray[np.object_],
    ids: Sequence[Any],
    props: Sequence[bytes],
    where: Callable[[int], str],
    limit: int,
) -> Prepared:
    """Check, repair and deduplicate lon/lat features; ``where(i)`` names
    feature ``i`` as the source does (a JSON pointer, a file's feature)."""
    present = ~(shapely.is_missing(geoms) | shapely.is_empty(geoms))
    kinds = shapely.get_type_id(geoms)
    bad = np.nonzero(present & ~np.isin(kinds, list(_TYPES)))[0]
    if len(bad):
        i = int(bad[0])
        raise invalid(
            where(i),
            f"geometry type {shapely.get_type_id(geoms[i])} ({geoms[i].geom_type}) is not supported; "
            "a layer holds points, lines and polygons",
            "Unsupported geometry type",
        )
    keep = np.nonzero(present)[0]
    if len(keep) > limit:
        raise Problem(
            413,
            "Layer too large",
            f"{len(keep)} features is above the layer limit of {limit} (STON_MAX_LAYER_FEATURES)",
        )
    g = shapely.force_2d(geoms[keep])
    coords = shapely.get_coordinates(g)
    out = np.nonzero(
        (np.abs(coords[:, 0]) > 180) | (np.abs(coords[:, 1]) > 90) | ~np.isfinite(coords).all(1)
    )[0]
    if len(out):
        which = int(np.searchsorted(np.cumsum(shapely.get_num_coordinates(g)), out[0], side="right"))
        lon, lat = coords[out[0]]
        raise invalid(
            where(int(keep[which])),
            f"position [{lon:.9g}, {lat:.9g}] is not a WGS 84 longitude and latitude",
            "Coordinate out of range",
        )
    invalid_ = np.nonzero(~shapely.is_valid(g))[0]
    if len(invalid_):
        g[invalid_] = shapely.make_valid(g[invalid_])
    # Exact duplicates (the same shape, drawn from any vertex, either way round).
    norm = shapely.to_wkb(shapely.normalize(g))
    first: dict[bytes, int] = {}
    dup: list[int] = []
    for k, w in enumerate(norm):
        if w in first:
            dup.append(k)
        else:
            first[w] = k
    kept = np.setdiff1d(np.arange(len(g)), dup)
    repairs: dict[str, Any] = {
        "made_valid": len(invalid_),
        "duplicates_merged": len(dup),
        "empty_dropped": len(geoms) - len(keep),
    }
    if len(invalid_):
        repairs["made_valid_features"] = [_label(ids, int(keep[k])) for k in invalid_[:20]]
    if dup:
        repairs["duplicate_features"] = [_label(ids, int(keep[k])) for k in dup[:20]]
    rows = keep[kept]
    return Prepared(g[kept], [ids[int(i)] for i in rows], [props[int(i)] for i in rows], repairs)


def _label(ids: Sequence[Any], i: int) -> Any:
    return ids[i] if ids[i] is not None else f"#{i}"
