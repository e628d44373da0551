"""The embedded store: one GeoPackage file per layer version, under ``STON_DATA_DIR``.

GeoPackage is the OGC format QGIS opens.  Files are written and read with
pyogrio (GDAL), whose GPKG driver builds the R-tree spatial index and uses
it for the box filter.  A layer is a directory::

    data/layers/<name>/<version>.gpkg   one per version, written once
    data/layers/<name>/<version>.mesh.npz  its navigation mesh, once a worker has built it
    data/layers/<name>/current.json     the metadata of the version in force
    data/layers/.locks/<name>.lock      held by the one writer of the layer

Writes of one layer are serialised by an exclusive ``flock`` on its lock
file, across threads, workers and processes (``ston layer import`` beside a
server).  Under the lock a new version is written to a partial file chunk
by chunk, renamed into place, and then ``current.json`` is replaced with
``os.replace``: a reader sees the old version or the new, never a part of
one, and a write killed half-way leaves only a partial file, which the next
writer (or the next start) removes.  The version before the current one is
kept, so a reader that opened the pointer just before a replace still finds
its file; older ones are removed.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import math
import os
import shutil
import sqlite3
import uuid
from collections.abc import Iterator, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pyogrio.errors
import pyogrio.raw
import shapely

from ..errors import PreconditionFailed, StoreFull
from ..units import LONLAT_CRS
from .model import LayerMeta, Match, Prepared, Source, check_match
from .store import Box, Rows, VersionGone, as_row, id_candidates

_PARTIAL = ".partial"
_MESH = ".mesh.npz"  # beside <version>.gpkg: that version's navigation mesh


_PROBE = 4 << 20  # bytes a failed write must still find room for, to have failed for another reason


def _full(e: BaseException, partial: Path) -> bool:
    """Whether a failed write failed for want of room.  GDAL often says only 'Failed to
    commit transaction', so the disk is asked too, by reserving as much room as the
    file being written holds (4 MB at least) beside it, and giving it back."""
    if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    text = str(e).lower()
    if "no space left" in text or "disk is full" in text or "disk full" in text:
        return True
    probe = partial.with_name(f"room-{uuid.uuid4().hex}{_PARTIAL}")
    try:
        size = max(_PROBE, partial.stat().st_size if partial.exists() else 0)
        fd = os.open(probe, os.O_CREAT | os.O_WRONLY | os.O_EXCL, 0o600)
        try:
            os.posix_fallocate(fd, 0, size)
        finally:
            os.close(fd)
    except OSError as probed:
        return probed.errno in (errno.ENOSPC, errno.EDQUOT)
    finally:
        probe.unlink(missing_ok=True)
    return False


class GeoPackageStore:
    kind = "geopackage"

    def __init__(self, data_dir: str | os.PathLike[str]) -> None:
        self.root = Path(data_dir) / "layers"
        self._sweep_debris()

    def _dir(self, name: str) -> Path:
        return self.root / name  # name is checked against model.NAME before it gets here

    @contextlib.contextmanager
    def _locked(self, name: str, wait: bool = True) -> Iterator[bool]:
        """The layer's write lock, across processes; with ``wait=False`` only if free (yields whether held)."""
        locks = self.root / ".locks"
        locks.mkdir(parents=True, exist_ok=True)
        with open(locks / f"{name}.lock", "a+b") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
            except BlockingIOError:
                yield False
                return
            try:
                yield True
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def _sweep_debris(self) -> None:
        """At start: partial files of writes that were killed, and trash of interrupted deletes."""
        if not self.root.is_dir():
            return
        for d in self.root.iterdir():
            if d.name.startswith(".deleted-"):
                shutil.rmtree(d, ignore_errors=True)
            elif d.is_dir() and not d.name.startswith("."):
                with self._locked(d.name, wait=False) as held:
                    if held:  # nobody is writing it: every partial file there is debris
                        _clean(d)

    def put(self, name: str, source: Source, *, if_match: Match | None = None) -> tuple[LayerMeta, bool]:
        with self._locked(name):
            d = self._dir(name)
            d.mkdir(parents=True, exist_ok=True)
            _clean(d)
            old = self.meta(name)
            check_match(if_match, old, name)
            tmp = d / f"{uuid.uuid4().hex}{_PARTIAL}.gpkg"
            try:
                written = 0
                for chunk in source.chunks():
                    if len(chunk) or not written:
                        _write(tmp, name, chunk, append=written > 0)
                        written += 1
                if not written:
                    _write(tmp, name, Prepared(np.empty(0, dtype=object), [], []), append=False)
                _index_ids(tmp, name)
                created = datetime.now(UTC).isoformat(timespec="seconds")
                meta = source.meta(name, created, self.kind)
                if old is not None and old.version == meta.version:
                    return old, False  # the same features: the version in force stands, created time and all
                target = d / f"{meta.version}.gpkg"
                if not target.exists():
                    os.replace(tmp, target)
                pointer = d / f"current-{uuid.uuid4().hex}{_PARTIAL}.json"
                pointer.write_bytes(orjson.dumps({**meta.__dict__, "previous": old.version if old else None}))
                os.replace(pointer, d / "current.json")
            except (OSError, pyogrio.errors.DataSourceError, RuntimeError) as e:
                if _full(e, tmp):
                    raise StoreFull(
                        f"the layer store has no room left for layer {name!r} ({str(e)[:120]}); "
                        "the version in force is untouched"
                    ) from None
                raise
            finally:
                _clean(d)
            keep = {meta.version, old.version if old else None}
            for f in d.iterdir():
                if (f.suffix == ".gpkg" and f.stem not in keep) or (
                    f.name.endswith(_MESH) and f.name[: -len(_MESH)] not in keep
                ):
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

    def delete(self, name: str, *, if_match: Match | None = None) -> bool:
        with self._locked(name):
            d = self._dir(name)
            old = self.meta(name)
            if old is None:
                if if_match is not None:
                    raise PreconditionFailed(f"layer {name!r} does not exist; If-Match cannot hold", None)
                return False
            check_match(if_match, old, name)
            # The pointer goes first, so no reader is sent to a file being removed.
            trash = self.root / f".deleted-{name}-{uuid.uuid4().hex}"
            os.replace(d, trash)
            shutil.rmtree(trash, ignore_errors=True)
            return True

    def _path(self, meta: LayerMeta) -> Path:
        return self._dir(meta.name) / f"{meta.version}.gpkg"

    def mesh(self, meta: LayerMeta) -> bytes | None:
        try:
            return (self._dir(meta.name) / f"{meta.version}{_MESH}").read_bytes()
        except FileNotFoundError:
            return None

    def put_mesh(self, meta: LayerMeta, blob: bytes) -> None:
        """Written whole to a partial file and renamed into place, so a reader finds all of it or
        none; a version no longer stored gets none (its file is gone)."""
        d = self._dir(meta.name)
        if not self._path(meta).exists():
            return
        tmp = d / f"{uuid.uuid4().hex}{_PARTIAL}.mesh"
        try:
            tmp.write_bytes(blob)
            os.replace(tmp, d / f"{meta.version}{_MESH}")
        except FileNotFoundError:  # the layer written or deleted meanwhile, its partial files swept
            tmp.unlink(missing_ok=True)

    def count(self, meta: LayerMeta, bbox: Box) -> tuple[int, int]:
        """Features whose index boxes meet ``bbox``, and their vertices, from the R-tree alone."""
        path = self._path(meta)
        if not path.exists():
            raise VersionGone(meta.version)
        x0, y0, x1, y1 = bbox
        try:
            with contextlib.closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as db:
                rtree = f'"rtree_{meta.name}_geom"'
                box = (x0, x1, y0, y1)
                try:
                    n, v = db.execute(
                        f'SELECT count(*), total(t.n_vertices) FROM {rtree} r JOIN "{meta.name}" t ON t.fid = r.id '
                        "WHERE r.maxx >= ? AND r.minx <= ? AND r.maxy >= ? AND r.miny <= ?",
                        box,
                    ).fetchone()
                    return int(n), int(v)
                except sqlite3.OperationalError:  # a version written before vertices were counted
                    (n,) = db.execute(
                        f"SELECT count(*) FROM {rtree} r WHERE r.maxx >= ? AND r.minx <= ? AND r.maxy >= ? AND r.miny <= ?",
                        box,
                    ).fetchone()
                    return int(n), int(n * meta.vertices / max(meta.features, 1))
        except sqlite3.OperationalError:
            if not path.exists():
                raise VersionGone(meta.version) from None
            raise

    def page(
        self, meta: LayerMeta, bbox: Box | None, *, after: int | None, limit: int, before: int | None = None
    ) -> Sequence[tuple[int, int]]:
        """The next ``limit`` candidates in row order after row ``after`` (or, with ``before``, the
        last ``limit`` before that row, nearest first): (row, vertices) each, from the R-tree and
        the vertex counts alone, no geometry read; every row without ``bbox``."""
        path = self._path(meta)
        if not path.exists():
            raise VersionGone(meta.version)
        x0, y0, x1, y1 = bbox if bbox is not None else (-math.inf, -math.inf, math.inf, math.inf)
        if before is None:  # GeoPackage rows count from 1
            cut, order, bound = "r.id > ?", "r.id", (-1 if after is None else int(after)) + 1
        else:
            cut, order, bound = "r.id < ?", "r.id DESC", int(before) + 1
        with contextlib.closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as db:
            rtree = f'"rtree_{meta.name}_geom"'
            where = f"r.maxx >= ? AND r.minx <= ? AND r.maxy >= ? AND r.miny <= ? AND {cut}"
            args = (x0, x1, y0, y1, bound, limit)
            try:
                if bbox is None:
                    # Every row: a range of the table's own key, not a walk of the whole R-tree
                    # (which took 0.47 s a page at 1e6 rows).
                    got = db.execute(
                        f'SELECT r.fid, r.n_vertices FROM "{meta.name}" r WHERE {cut.replace("r.id", "r.fid")} '
                        f"ORDER BY {order.replace('r.id', 'r.fid')} LIMIT ?",
                        (bound, limit),
                    ).fetchall()
                else:
                    got = db.execute(
                        f'SELECT r.id, t.n_vertices FROM {rtree} r JOIN "{meta.name}" t ON t.fid = r.id '
                        f"WHERE {where} ORDER BY {order} LIMIT ?",
                        args,
                    ).fetchall()
            except sqlite3.OperationalError:  # written before vertices were counted: the layer's mean
                mean = int(meta.vertices / max(meta.features, 1)) + 1
                got = [
                    (r, mean)
                    for (r,) in db.execute(
                        f"SELECT r.id FROM {rtree} r WHERE {where} ORDER BY {order} LIMIT ?", args
                    )
                ]
        return [(int(fid) - 1, int(nv)) for fid, nv in got]

    def rows_of(self, meta: LayerMeta, rows: Sequence[int], bbox: Box | None) -> Rows:
        """The features of the given rows (as :meth:`page` names them) whose shapes meet the box."""
        if not rows:
            return Rows(np.zeros(0, dtype=np.int64), [], [], [], np.zeros(0, dtype=object))
        return self._where(meta, f"fid IN ({','.join(str(r + 1) for r in rows)})", bbox)

    def with_id(self, meta: LayerMeta, feature_id: str) -> Rows:
        # OGR SQL string literals, quotes doubled: the id never leaves a literal.
        wanted = ", ".join("'" + c.replace("'", "''") + "'" for c in id_candidates(feature_id))
        where = f"feature_id IN ({wanted})"
        row = as_row(feature_id)
        if row is not None:
            where += f" OR (feature_id = 'null' AND fid = {row + 1})"
        return self._where(meta, where, None)

    def _where(self, meta: LayerMeta, where: str, bbox: Box | None) -> Rows:
        path = self._path(meta)
        try:
            _, fids, wkb, fields = pyogrio.raw.read(
                path, layer=meta.name, columns=["feature_id", "properties"], return_fids=True, where=where
            )
        except pyogrio.errors.DataSourceError:
            if not path.exists():
                raise VersionGone(meta.version) from None
            raise
        order = np.argsort(fids, kind="stable")
        fids, wkb = np.asarray(fids)[order], wkb[order]
        ids, props = fields[0][order], fields[1][order]
        geoms = shapely.from_wkb(wkb)
        hit = shapely.intersects(geoms, shapely.box(*bbox)) if bbox is not None else np.ones(len(geoms), bool)
        return Rows(
            np.asarray(fids, dtype=np.int64)[hit] - 1,
            [s.encode() for s in ids[hit]],
            list(wkb[hit]),
            [s.encode() for s in props[hit]],
            np.asarray(geoms, dtype=object)[hit],
        )

    def rows(
        self,
        meta: LayerMeta,
        bbox: Box,
        *,
        props: bool = False,
        limit: int | None = None,
    ) -> Rows:
        """Features whose shapes meet the box, in row order."""
        path = self._path(meta)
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
            np.asarray(fids, dtype=np.int64)[hit] - 1,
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


def _clean(d: Path) -> None:
    """Remove the partial files in ``d``, with the journals SQLite leaves beside them (under the lock)."""
    for f in d.iterdir():
        if _PARTIAL in f.name:
            f.unlink(missing_ok=True)


def _index_ids(path: Path, name: str) -> None:
    """An index on the features' ids, which OGC API item requests look them up by.  (The
    name is checked by :func:`~.model.check_name`: it is safe inside quotes.)"""
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute(f'CREATE INDEX IF NOT EXISTS "{name}_feature_id" ON "{name}" (feature_id)')
        db.commit()


def _write(path: Path, name: str, prepared: Prepared, *, append: bool) -> None:
    ids = np.array([b.decode() for b in prepared.id_json()], dtype=object)
    props = np.array([b.decode() for b in prepared.props], dtype=object)
    pyogrio.raw.write(
        path,
        geometry=np.array(shapely.to_wkb(prepared.geoms), dtype=object),
        field_data=[ids, props, prepared.n_vertices()],
        fields=["feature_id", "properties", "n_vertices"],
        layer=name,
        driver="GPKG",
        geometry_type="Unknown",
        crs=LONLAT_CRS,
        promote_to_multi=False,
        append=append,
        layer_options={} if append else {"SPATIAL_INDEX": "YES"},
    )
