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
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal, Protocol

import numpy as np
import shapely
from numpy.typing import NDArray

from ..errors import PreconditionFailed
from ..geo.repair import IMPORT_CROSSINGS, Budget
from ..jsonio import kept_json
from ..problems import invalid, problem, quote

NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")
# GEOS type ids the solver takes (a LinearRing is a closed line).
_TYPES = {0: "Point", 1: "LineString", 2: "LineString", 3: "Polygon", 4: "MultiPoint"}
_TYPES |= {5: "MultiLineString", 6: "MultiPolygon", 7: "GeometryCollection"}
TILE_FEATURES = 256  # features per cache tile, on average over the layer's box


def check_name(name: str) -> str:
    """A layer name, or 422.  Names never reach a file path or SQL as they are."""
    if not NAME.fullmatch(name):
        message = (
            f"layer name {quote(name)} must match [a-z0-9][a-z0-9_-]{{0,63}}: lower-case letters, "
            "digits, '_' and '-', starting with a letter or digit"
        )
        raise problem("Invalid layer name", message, errors=[{"parameter": "name", "message": message}])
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
    attribution: str = ""  # the data's credit line (plain text), shown wherever the layer is

    def doc(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("tile_deg")
        return out

    @classmethod
    def load(cls, raw: dict[str, Any]) -> LayerMeta:
        return cls(**{k: raw[k] for k in cls.__dataclass_fields__ if k in raw})


@dataclass
class Prepared:
    """Features ready to store: lon/lat geometries, their ids and properties.

    A whole small layer, or one chunk of an :class:`Importer`'s; a Prepared
    is also its own one-chunk source for a store's ``put``."""

    geoms: NDArray[np.object_]
    ids: list[Any]
    props: list[bytes]  # each feature's properties as JSON
    repairs: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.geoms)

    def id_json(self) -> list[bytes]:
        return [kept_json(i) for i in self.ids]

    def n_vertices(self) -> NDArray[np.int64]:
        return np.asarray(shapely.get_num_coordinates(self.geoms), dtype=np.int64)

    def chunks(self) -> Iterator[Prepared]:
        yield self

    def version(self) -> str:
        h = hashlib.sha256()
        _hash(h, self)
        return h.hexdigest()[:16]

    def meta(self, name: str, created: str, store: str) -> LayerMeta:
        running = _Running()
        running.add(self)
        running.repairs = self.repairs
        return running.meta(name, created, store, self.version())


def _hash(h: Any, p: Prepared) -> None:
    """The version hash: the stored features' WKB, ids and properties, in order."""
    for wkb, i, pr in zip(shapely.to_wkb(p.geoms), p.id_json(), p.props, strict=True):
        h.update(len(wkb).to_bytes(8, "little") + wkb + i + b"\0" + pr + b"\0")


@dataclass
class _Running:
    """What a layer's metadata counts, kept as its chunks go by."""

    features: int = 0
    vertices: int = 0
    types: dict[str, int] = field(default_factory=dict)
    lo: NDArray[np.float64] = field(default_factory=lambda: np.full(2, np.inf))
    hi: NDArray[np.float64] = field(default_factory=lambda: np.full(2, -np.inf))
    repairs: dict[str, Any] = field(default_factory=dict)

    def add(self, p: Prepared) -> None:
        self.features += len(p)
        if not len(p):
            return
        self.vertices += int(p.n_vertices().sum())
        kinds, counts = np.unique(shapely.get_type_id(p.geoms), return_counts=True)
        for k, n in zip(kinds.tolist(), counts.tolist(), strict=True):
            self.types[_TYPES[k]] = self.types.get(_TYPES[k], 0) + n
        x0, y0, x1, y1 = shapely.total_bounds(p.geoms)
        self.lo = np.minimum(self.lo, [x0, y0])
        self.hi = np.maximum(self.hi, [x1, y1])

    def meta(self, name: str, created: str, store: str, version: str) -> LayerMeta:
        if self.features:
            (x0, y0), (x1, y1) = self.lo.tolist(), self.hi.tolist()
        else:
            x0 = y0 = x1 = y1 = 0.0
        return LayerMeta(
            name=name,
            version=version,
            features=self.features,
            vertices=self.vertices,
            geometry_types=dict(sorted(self.types.items())),
            bbox=[x0, y0, x1, y1],
            created=created,
            repairs=self.repairs,
            tile_deg=tile_size(self.features, x1 - x0, y1 - y0),
            store=store,
        )


class Source(Protocol):
    """What a store's ``put`` drains: chunks of prepared features, then the metadata of them all."""

    def chunks(self) -> Iterator[Prepared]: ...

    def meta(self, name: str, created: str, store: str) -> LayerMeta: ...


MAX_ATTRIBUTION = 500  # characters of a layer's attribution


@dataclass
class Attributed:
    """A source whose layer carries an attribution: the same features, and the credit line in the
    metadata.  A version names the features and their attribution, so a new credit line is a new
    version; with none, the version is the features' alone, as before."""

    source: Source
    attribution: str

    def chunks(self) -> Iterator[Prepared]:
        return self.source.chunks()

    def meta(self, name: str, created: str, store: str) -> LayerMeta:
        m = self.source.meta(name, created, store)
        if not self.attribution:
            return m
        version = hashlib.sha256(f"{m.version}\0{self.attribution}".encode()).hexdigest()[:16]
        return replace(m, version=version, attribution=self.attribution)


Match = frozenset[str] | Literal["*"]  # an If-Match: the versions it names (strongly), or any version at all


def check_match(expected: Match | None, current: LayerMeta | None, name: str) -> None:
    """A write's If-Match against the version in force (RFC 9110 13.1.1, strong comparison)."""
    if expected is None:
        return
    if current is None:
        raise PreconditionFailed(f"layer {name!r} does not exist, so If-Match cannot hold", None)
    if expected != "*" and current.version not in expected:
        raise PreconditionFailed(
            f"layer {name!r} is at version {current.version}, which If-Match does not name", current.version
        )


def tile_size(n: int, width: float, height: float) -> float:
    """A tile side in degrees holding about TILE_FEATURES features on average."""
    if n <= TILE_FEATURES:
        return 1.0
    side = math.sqrt(max(width * height, 1e-12) * TILE_FEATURES / n)
    return float(min(1.0, max(side, 1e-4)))


Where = Callable[[int], str]  # a chunk's feature i, as the source names it (a JSON pointer, a file's feature)
Raw = tuple[NDArray[np.object_], Sequence[Any], Sequence[bytes], Where]  # geometries, ids, properties, names


class Importer:
    """Features arriving in chunks, each checked, repaired and deduplicated as it comes.

    ``chunks()`` yields each chunk prepared (a store writes it and lets it
    go), deduplicated against every feature before it; the version hash and
    the metadata are kept as they go, so no per-feature object outlives its
    chunk but a 16-byte digest for duplicates.  ``meta()`` answers once every
    chunk is through.  Repairs share one budget for the whole import.
    """

    def __init__(self, source: Iterable[Raw], limit: int, budget: Budget | None = None) -> None:
        self.source, self.limit = source, limit
        self.budget = budget or Budget(IMPORT_CROSSINGS)
        self._hash = hashlib.sha256()
        self._seen: set[int] = set()
        self._running = _Running()
        self._labels: dict[str, list[Any]] = {"made_valid_features": [], "duplicate_features": []}
        self._counts = {"made_valid": 0, "duplicates_merged": 0, "empty_dropped": 0}
        self._present = 0

    def collect(self) -> Prepared:
        """Every chunk in one Prepared, for a caller that keeps the whole layer in memory anyway."""
        parts = list(self.chunks())
        geoms = np.concatenate([p.geoms for p in parts]) if parts else np.empty(0, dtype=object)
        out = Prepared(geoms, [i for p in parts for i in p.ids], [b for p in parts for b in p.props])
        out.repairs = self.meta("", "", "").repairs
        return out

    def chunks(self) -> Iterator[Prepared]:
        for geoms, ids, props, where in self.source:
            p = self._prepare(geoms, ids, props, where)
            _hash(self._hash, p)
            self._running.add(p)
            yield p

    def meta(self, name: str, created: str, store: str) -> LayerMeta:
        repairs: dict[str, Any] = dict(self._counts)
        for k, v in self._labels.items():
            if v:
                repairs[k] = v
        self._running.repairs = repairs
        return self._running.meta(name, created, store, self._hash.hexdigest()[:16])

    def unreadable(self, names: list[Any]) -> None:
        """Shapes the source could not read even mended (an OpenStreetMap ring of two nodes): counted, named."""
        self._counts["unreadable_dropped"] = self._counts.get("unreadable_dropped", 0) + len(names)
        got = self._labels.setdefault("unreadable_features", [])
        got += names[: 20 - len(got)]

    def _prepare(
        self, geoms: NDArray[np.object_], ids: Sequence[Any], props: Sequence[bytes], where: Where
    ) -> Prepared:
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
        self._present += len(keep)
        self._counts["empty_dropped"] += len(geoms) - len(keep)
        if self._present > self.limit:
            raise problem(
                "Layer too large",
                f"more than {self.limit} features is above the layer limit (STON_MAX_LAYER_FEATURES)",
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
        broken = np.nonzero(~shapely.is_valid(g))[0]
        for k in broken.tolist():
            i = int(keep[k])
            g[k] = self.budget.mend(g[k], f"feature {_label(ids, i)!r}", where(i))
        self._counts["made_valid"] += len(broken)
        self._labels["made_valid_features"] += [_label(ids, int(keep[k])) for k in broken[:20]]
        del self._labels["made_valid_features"][20:]
        # Exact duplicates (the same shape, drawn from any vertex, either way round), across chunks.
        kept: list[int] = []
        for k, w in enumerate(shapely.to_wkb(shapely.normalize(g))):
            d = int.from_bytes(hashlib.blake2b(w, digest_size=16).digest(), "little")
            if d in self._seen:
                self._counts["duplicates_merged"] += 1
                if len(self._labels["duplicate_features"]) < 20:
                    self._labels["duplicate_features"].append(_label(ids, int(keep[k])))
                continue
            self._seen.add(d)
            kept.append(k)
        rows = keep[kept]
        return Prepared(g[kept], [ids[int(i)] for i in rows], [props[int(i)] for i in rows])


def prepare(
    geoms: NDArray[np.object_],
    ids: Sequence[Any],
    props: Sequence[bytes],
    where: Where,
    limit: int,
) -> Prepared:
    """Check, repair and deduplicate lon/lat features, all in one chunk; ``where(i)``
    names feature ``i`` as the source does (a JSON pointer, a file's feature)."""
    imp = Importer([(geoms, ids, props, where)], limit)
    (p,) = list(imp.chunks())
    p.repairs = imp.meta("", "", "").repairs
    return p


def _label(ids: Sequence[Any], i: int) -> Any:
    return ids[i] if ids[i] is not None else f"#{i}"
