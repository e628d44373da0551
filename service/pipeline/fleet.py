"""Batches beyond one request: routes partitioned by space, solved in this
process or on a Dask cluster (``ston batch --workers N`` / ``--scheduler``).

A partition is a list of ``(index, route feature)`` in lon/lat.  Solving one
is a pure function of the partition and a :class:`Spec`, so a Dask worker
that dies takes nothing with it: the scheduler reruns its partitions
elsewhere, and each route is answered once, keyed by its index.  Each
process builds the obstacles of a spec once (a file's features, indexed; or
a stored layer's store and tile cache) and keeps them across the
partitions it runs.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geo.projection import WGS84
from ..settings import Settings, offline
from . import batch

Item = tuple[int, dict[str, Any]]
_BUILT: dict[tuple[Any, ...], tuple[Any, dict[str, Any], Any]] = {}  # per process, by Spec.source()


@dataclass(frozen=True)
class Spec:
    """What every partition shares: the mode, the options, and where the obstacles come from."""

    mode: str
    options: dict[str, Any] = field(default_factory=dict)
    obstacles_file: str | None = None
    obstacles_layer: str | None = None  # the file's layer
    layer: str | None = None  # a stored layer
    data_dir: str | None = None
    database_url: str | None = None
    server: str | None = None  # a STON service whose layer ``layer`` is
    inline: str | None = None  # the obstacles themselves, GeoJSON text in lon/lat (a job's inline obstacles)

    def source(self) -> tuple[Any, ...]:
        return (
            hash(self.inline),
            self.obstacles_file,
            self.obstacles_layer,
            self.layer,
            self.data_dir,
            self.database_url,
            self.server,
        )


def _settings() -> Settings:
    return offline()


def _obstacles(spec: Spec) -> tuple[Any, dict[str, Any], Any]:
    key = spec.source()
    if key not in _BUILT:
        if spec.inline is not None:
            import orjson

            from ..geo import geojson
            from .local import Local

            empty = {"type": "FeatureCollection", "features": []}  # stands in: the features are shared
            local = Local(geojson.layer(orjson.loads(spec.inline), "/obstacles"), WGS84)
            _BUILT[key] = (empty, {"/obstacles": local}, None)
        elif spec.layer is not None:
            from ..layers import open_layers

            _BUILT[key] = ({"layer": spec.layer}, {}, open_layers(spec.data_dir, spec.database_url))
        else:
            from ..layers.parts import as_layer
            from .imports import file_importer
            from .local import Local

            assert spec.obstacles_file is not None
            p = file_importer(spec.obstacles_file, spec.obstacles_layer, 50_000_000).collect()
            wgs84 = WGS84
            rows = np.arange(len(p), dtype=np.int64)
            layer = as_layer(p.geoms, rows, p.id_json(), spec.obstacles_file, "/obstacles")
            empty = {"type": "FeatureCollection", "features": []}  # stands in: the features are shared
            _BUILT[key] = (empty, {"/obstacles": Local(layer, wgs84)}, None)
    return _BUILT[key]


SERVER_LIMIT = 10_000  # features one GET /v1/layers/{name}/features answers
_MARGIN_DEG = 0.001  # about 100 m: beyond any route's grown hull for clearances under 50 m


def _from_server(spec: Spec, items: list[Item]) -> tuple[Any, dict[str, Any], Any]:
    """A server layer's features in the box of the partition's routes, as inline obstacles."""
    import urllib.parse
    import urllib.request

    import orjson

    from ..jsonio import kept_json
    from ..layers.parts import as_layer
    from .local import Local

    pts = np.array([p for _, f in items for p in _coords(f)] or [[0.0, 0.0]])
    lo, hi = pts.min(axis=0) - _MARGIN_DEG, pts.max(axis=0) + _MARGIN_DEG
    bbox = ",".join(f"{v:.7f}" for v in (max(lo[0], -180), max(lo[1], -90), min(hi[0], 180), min(hi[1], 90)))
    assert spec.server is not None and spec.layer is not None
    url = f"{spec.server.rstrip('/')}/v1/layers/{urllib.parse.quote(spec.layer)}/features?bbox={bbox}&limit={SERVER_LIMIT}"
    with urllib.request.urlopen(url, timeout=120) as r:
        doc = orjson.loads(r.read())
    if doc["truncated"]:
        raise RuntimeError(
            f"layer {spec.layer!r} on {spec.server} has more than {SERVER_LIMIT} features near these routes; "
            "import it into a local store (ston layer import) or use its PostGIS with --database-url"
        )
    import shapely

    geoms = np.array(
        [shapely.from_geojson(orjson.dumps(f["geometry"])) for f in doc["features"]], dtype=object
    )
    ids = [kept_json(f.get("id")) for f in doc["features"]]
    wgs84 = WGS84
    rows = np.arange(len(geoms), dtype=np.int64)
    layer = as_layer(geoms, rows, ids, f"layer {spec.layer!r} on {spec.server}", "/obstacles")
    return {"type": "FeatureCollection", "features": []}, {"/obstacles": Local(layer, wgs84)}, None


def _coords(feature: dict[str, Any]) -> list[Any]:
    g = feature.get("geometry") or {}
    c = g.get("coordinates") or []
    return [p for part in c for p in part] if g.get("type") == "MultiLineString" else list(c)


def solve(spec: Spec, items: list[Item]) -> list[tuple[int, dict[str, Any]]]:
    """Answer one partition; the same on any process, bit for bit."""
    value, shared, layers = _from_server(spec, items) if spec.server else _obstacles(spec)
    b = batch.Batch(
        spec.mode,
        [f for _, f in items],
        value,
        WGS84,
        spec.options,
        None,
        shared=shared,
        index=[i for i, _ in items],
    )
    answers = list(batch.run(b, _settings(), layers, stop=lambda: False))[:-1]
    return [(i, a) for (i, _), a in zip(items, answers, strict=True)]


def partitions(items: list[Item], count: int) -> list[list[Item]]:
    """``count`` partitions of nearby routes: by the Morton order of their mid-points."""
    if not items:
        return []
    mids = np.array([_mid(f) for _, f in items])
    lo, span = mids.min(axis=0), np.ptp(mids, axis=0)
    q = ((mids - lo) / np.where(span > 0, span, 1.0) * 65535).astype(np.uint64)
    order = np.argsort(_interleave(q[:, 0]) | (_interleave(q[:, 1]) << np.uint64(1)), kind="stable")
    size = math.ceil(len(items) / max(1, count))
    return [[items[int(k)] for k in order[s : s + size]] for s in range(0, len(items), size)]


def _mid(feature: dict[str, Any]) -> tuple[float, float]:
    g = feature.get("geometry") or {}
    c = g.get("coordinates") or [[0.0, 0.0]]
    if g.get("type") == "MultiLineString":
        c = [p for part in c for p in part] or [[0.0, 0.0]]
    a = np.asarray(c, dtype=float).reshape(-1, 2) if c else np.zeros((1, 2))
    return float(a[:, 0].mean()), float(a[:, 1].mean())


def _interleave(v: np.ndarray) -> np.ndarray:
    """Spread the 16 low bits of each value to the even bits."""
    v = v & np.uint64(0xFFFF)
    for shift, mask in ((8, 0x00FF00FF), (4, 0x0F0F0F0F), (2, 0x33333333), (1, 0x55555555)):
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def run_local(spec: Spec, items: list[Item]) -> Iterator[tuple[int, dict[str, Any]]]:
    for part in partitions(items, max(1, len(items) // 64)):
        yield from solve(spec, part)


def run_dask(
    spec: Spec, items: list[Item], client: Any, per_worker: int = 4
) -> Iterator[tuple[int, dict[str, Any]]]:
    """On a Dask cluster: a few partitions per worker, answered as they finish."""
    from distributed import as_completed

    workers = max(1, len(client.scheduler_info().get("workers", {})))
    futures = [
        client.submit(solve, spec, part, pure=False) for part in partitions(items, workers * per_worker)
    ]
    for fut in as_completed(futures):
        yield from fut.result()
