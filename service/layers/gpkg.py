"""The embedded store: one GeoPackage file per layer version, under ``STON_DATA_DIR``.

GeoPackage is the OGC format QGIS opens.  Files are written and read with
pyogrio (GDAL), whose GPKG driver builds the R-tree spatial index and uses
it for the box filter.  A layer is a directory::

    data/layers/<name>/<version>.gpkg   one per version, written once
    data/layers/<name>/current.json     the metadata of the version in force

A new version is written to a temporary file and renamed into place, then
``current.json`` is replaced with ``os.replace``: a reader sees the old
version or the new, never a part of one, and an import killed half-way
leaves only a temporary file behind.  The version before the current one is
kept, so a reader that opened the pointer just before a replace still finds
its file; older ones are removed.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pyogrio.raw
import shapely

from .model import LayerMeta, Prepared
from .store import Box, Rows, VersionGone

_PARTIAL = ".partial"


class GeoPackageStore:
    kind = "geopackage"

    def __init__(self, data_dir: str | os.PathLike[str]) -> None:
        self.root = Path(data_dir) / "layers"

    def _dir(self, name: str) -> Path:
        return self.root / name  # name is checked against model.NAME before it gets here

    def put(self, name: str, prepared: Prepared) -> tuple[LayerMeta, bool]:
        from datetime import datetime, timezone

        d = self._dir(name)
        d.mkdir(parents=True, exist_ok=True)
        old = self.meta(name)
        created = datetime.now(timezone.utc).isoformat(timespec="seconds")
        meta = prepared.meta(name, created, self.kind)
        if old is not None and old.version == meta.version:
            return old, False  # the same features: the version in force stands, created time and all
        target = d / f"{meta.version}.gpkg"
        if not target.exists():
            tmp = d / f"{meta.version}-{uuid.uuid4().hex}{_PARTIAL}.gpkg"
            try:
                _write(tmp, name, prepared)
                os.replace(tmp, target)
            finally:
                tmp.unlink(missing_ok=True)
        pointer = d / f"current-{uuid.uuid4().hex}{_PARTIAL}.json"
        pointer.write_bytes(orjson.dumps({**meta.__dict__, "previous": old.version if old else None}))
        os.replace(pointer, d / "current.json")
        keep = {meta.version, old.version if old else None}
        for f in d.iterdir():
            if f.suffix == ".gpkg" and f.stem not in keep and _PARTIAL not in f.name:
                f.unlink(missing_ok=True)
        return meta, old is None

    def meta(self, name: str) -> LayerMeta | None:
        try:
            raw = orjson.loads((self._dir(name) / "current.json").read_bytes())
        except FileNotFoundError:
            return None
        return LayerMeta.load(raw)

    def list(self) -> list[LayerMeta]:
        if not self.root.is_dir():
            return []
        metas = (self.meta(d.name) for d in sorted(self.root.iterdir()) if d.is_dir())
        return [m for m in metas if m is not None]

    def delete(self, name: str) -> bool:
        d = self._dir(name)
        if not (d / "current.json").exists():
            return False
        # The pointer goes first, so no reader is sent to a file being removed.
        trash = self.root / f".deleted-{name}-{uuid.uuid4().hex}"
        os.replace(d, trash)
        shutil.rmtree(trash, ignore_errors=True)
        return True

    def rows(self, meta: LayerMeta, bbox: Box, *, props: bool = False, limit: int | None = None) -> Rows:
        path = self._dir(meta.name) / f"{meta.version}.gpkg"
        columns = ["feature_id", "properties"] if props else ["feature_id"]
        try:
            _, fids, wkb, fields = pyogrio.raw.read(
                path, layer=meta.name, bbox=bbox, columns=columns, return_fids=True, max_features=limit
            )
        except pyogrio.errors.DataSourceError:
            if not path.exists():
                raise VersionGone(meta.version) from None
            raise
        # The R-tree gives features whose boxes meet the box; keep those whose shapes do.
        geoms = shapely.from_wkb(wkb)
        hit = shapely.intersects(geoms, shapely.box(*bbox))
        return Rows(
            np.asarray(fids, dtype=np.int64)[hit] - 1,  # GeoPackage rows count from 1
            [s.encode() for s in fields[0][hit]],
            list(wkb[hit]),
            [s.encode() for s in fields[1][hit]] if props else None,
            np.asarray(geoms, dtype=object)[hit],
        )

    def state(self) -> dict[str, Any]:
        # The directory is made on the first write; until then its nearest
        # existing parent must be writable.
        d = self.root
        while not d.exists() and d != d.parent:
            d = d.parent
        if not (d.is_dir() and os.access(d, os.W_OK | os.X_OK)):
            return {"store": self.kind, "ok": False, "detail": f"{d} is not a writable directory"}
        return {"store": self.kind, "ok": True, "path": str(self.root)}

    def close(self) -> None:
        pass


def _write(path: Path, name: str, prepared: Prepared) -> None:
    ids = np.array([b.decode() for b in prepared.id_json()], dtype=object)
    props = np.array([b.decode() for b in prepared.props], dtype=object)
    pyogrio.raw.write(
        path,
        geometry=np.array(shapely.to_wkb(prepared.geoms), dtype=object),
        field_data=[ids, props],
        fields=["feature_id", "properties"],
        layer=name,
        driver="GPKG",
        geometry_type="Unknown",
        crs="EPSG:4326",
        promote_to_multi=False,
        layer_options={"SPATIAL_INDEX": "YES"},
    )
