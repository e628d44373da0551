"""The shared store: PostGIS, for replicas behind a load balancer.

Each layer version is a table of its own with a GiST index, written in one
transaction with ``COPY`` and named after the version, never after the
layer; the catalogue table ``ston_layers`` says which table is in force.
Because PostgreSQL's DDL is transactional, an import that fails or is
killed leaves nothing behind and the previous version in force.  The table
of the version before the current one is kept, so a reader that looked the
layer up just before a replace still finds its rows; older ones are dropped.

Queries run through a psycopg 3 connection pool; the box test is
``ST_Intersects`` on the server, through the index.
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np
import orjson
import psycopg
import shapely
from psycopg import sql
from psycopg_pool import ConnectionPool, PoolTimeout

from ..errors import PreconditionFailed, StoreBusy, StoreFull, StoreUnavailable
from .model import LayerMeta, Match, Source, check_match
from .store import Box, Rows, VersionGone, as_row, id_candidates

_SCHEMA = """
CREATE EXTENSION IF NOT EXISTS postgis;
CREATE TABLE IF NOT EXISTS ston_layers (
    name text PRIMARY KEY,
    version text NOT NULL,
    tbl text NOT NULL,
    previous_tbl text,
    meta jsonb NOT NULL
);
CREATE TABLE IF NOT EXISTS ston_meshes (
    name text NOT NULL,
    version text NOT NULL,
    data bytea NOT NULL,
    PRIMARY KEY (name, version)
);
"""


class PostGISStore:
    kind = "postgis"

    def __init__(self, url: str, *, timeout_s: float = 3.0, max_size: int = 4) -> None:
        self.url = url
        self._pool = ConnectionPool(
            url,
            min_size=0,
            max_size=max_size,
            timeout=timeout_s,
            open=False,
            check=ConnectionPool.check_connection,
            kwargs={"connect_timeout": max(1, int(timeout_s)), "autocommit": True},
            reconnect_timeout=timeout_s,
        )
        self._ready = False

    def _conn(self) -> Any:
        if not self._ready:
            self._pool.open(wait=False)
            try:
                with self._pool.connection() as c, c.transaction():
                    # Two replicas starting at once: one creates, the other waits.
                    c.execute("SELECT pg_advisory_xact_lock(7501)")
                    c.execute(_SCHEMA)
            except (PoolTimeout, psycopg.OperationalError) as e:
                raise StoreUnavailable(_reason(e)) from None
            self._ready = True
        return _Guarded(self._pool)

    def put(self, name: str, source: Source, *, if_match: Match | None = None) -> tuple[LayerMeta, bool]:
        # Written under a name of its own, then named after its version, known only at the end.
        tmp = f"ston_layer_partial_{uuid.uuid4().hex[:16]}"
        try:
            with self._conn() as c, c.transaction():
                # One writer per layer, whatever replica it runs on: the others wait here.
                c.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (name,))
                old = c.execute(
                    "SELECT tbl, previous_tbl, meta FROM ston_layers WHERE name = %s", (name,)
                ).fetchone()
                check_match(if_match, LayerMeta.load(old[2]) if old else None, name)
                t = sql.Identifier(tmp)
                # json, not jsonb: it keeps the text as it came, \u0000 included, as GeoPackage does.
                c.execute(
                    sql.SQL(
                        "CREATE TABLE {} (fid bigint PRIMARY KEY, feature_id json, properties json, "
                        "n_vertices integer NOT NULL, geom geometry(Geometry, 4326) NOT NULL)"
                    ).format(t)
                )
                i = 0
                with c.cursor().copy(
                    sql.SQL("COPY {} (fid, feature_id, properties, n_vertices, geom) FROM STDIN").format(t)
                ) as cp:
                    for chunk in source.chunks():
                        hexes = shapely.to_wkb(chunk.geoms, hex=True)
                        nv = chunk.n_vertices().tolist()
                        for fid_json, props, n, h in zip(
                            chunk.id_json(), chunk.props, nv, hexes, strict=True
                        ):
                            cp.write_row((i, fid_json.decode(), props.decode(), n, h))
                            i += 1
                created = datetime.now(UTC).isoformat(timespec="seconds")
                meta = source.meta(name, created, self.kind)
                if old is not None and old[2]["version"] == meta.version:
                    c.execute(sql.SQL("DROP TABLE {}").format(t))
                    return LayerMeta.load(old[2]), False  # the same features: the version in force stands
                tbl = f"ston_layer_{meta.version}_{uuid.uuid4().hex[:8]}"
                c.execute(sql.SQL("ALTER TABLE {} RENAME TO {}").format(t, sql.Identifier(tbl)))
                t = sql.Identifier(tbl)
                c.execute(sql.SQL("CREATE INDEX ON {} USING gist (geom)").format(t))
                c.execute(sql.SQL("CREATE INDEX ON {} ((feature_id::text))").format(t))  # OGC item lookups
                c.execute(sql.SQL("ANALYZE {}").format(t))
                doc = orjson.dumps(meta.__dict__).decode()
                c.execute(
                    "INSERT INTO ston_layers (name, version, tbl, previous_tbl, meta) VALUES (%s, %s, %s, NULL, %s) "
                    "ON CONFLICT (name) DO UPDATE SET version = EXCLUDED.version, tbl = EXCLUDED.tbl, "
                    "previous_tbl = ston_layers.tbl, meta = EXCLUDED.meta",
                    (name, meta.version, tbl, doc),
                )
                if old is not None and old[1]:
                    c.execute(sql.SQL("DROP TABLE IF EXISTS {}").format(sql.Identifier(old[1])))
                c.execute("DELETE FROM ston_meshes WHERE name = %s AND version <> %s", (name, meta.version))
        except psycopg.errors.DiskFull as e:
            raise StoreFull(
                f"the PostGIS store has no room left for layer {name!r} ({str(e).strip()[:120]}); "
                "the version in force is untouched"
            ) from None
        return meta, old is None

    def meta(self, name: str) -> LayerMeta | None:
        with self._conn() as c:
            row = c.execute("SELECT meta FROM ston_layers WHERE name = %s", (name,)).fetchone()
        return LayerMeta.load(row[0]) if row else None

    def list(self) -> list[LayerMeta]:
        with self._conn() as c:
            rows = c.execute("SELECT meta FROM ston_layers ORDER BY name").fetchall()
        return [LayerMeta.load(r[0]) for r in rows]

    def delete(self, name: str, *, if_match: Match | None = None) -> bool:
        with self._conn() as c, c.transaction():
            c.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (name,))
            row = c.execute(
                "SELECT tbl, previous_tbl, meta FROM ston_layers WHERE name = %s", (name,)
            ).fetchone()
            if row is None:
                if if_match is not None:
                    raise PreconditionFailed(f"layer {name!r} does not exist; If-Match cannot hold", None)
                return False
            check_match(if_match, LayerMeta.load(row[2]), name)
            c.execute("DELETE FROM ston_layers WHERE name = %s", (name,))
            c.execute("DELETE FROM ston_meshes WHERE name = %s", (name,))
            for t in row[:2]:
                if t:
                    c.execute(sql.SQL("DROP TABLE IF EXISTS {}").format(sql.Identifier(t)))
        return True

    def mesh(self, meta: LayerMeta) -> bytes | None:
        with self._conn() as c:
            row = c.execute(
                "SELECT data FROM ston_meshes WHERE name = %s AND version = %s", (meta.name, meta.version)
            ).fetchone()
        return bytes(row[0]) if row else None

    def put_mesh(self, meta: LayerMeta, blob: bytes) -> None:
        """Under the layer's lock, only while its version is in force; the other versions' go."""
        with self._conn() as c, c.transaction():
            c.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (meta.name,))
            current = c.execute("SELECT version FROM ston_layers WHERE name = %s", (meta.name,)).fetchone()
            if current is None or current[0] != meta.version:
                return
            c.execute("DELETE FROM ston_meshes WHERE name = %s AND version <> %s", (meta.name, meta.version))
            c.execute(
                "INSERT INTO ston_meshes (name, version, data) VALUES (%s, %s, %s) ON CONFLICT DO NOTHING",
                (meta.name, meta.version, blob),
            )

    def _table(self, c: Any, meta: LayerMeta) -> str:
        found = c.execute(
            "SELECT tbl FROM ston_layers WHERE name = %s AND version = %s "
            "UNION ALL SELECT previous_tbl FROM ston_layers WHERE name = %s AND previous_tbl LIKE %s",
            (meta.name, meta.version, meta.name, f"ston_layer_{meta.version}_%"),
        ).fetchone()
        if found is None or found[0] is None:
            raise VersionGone(meta.version)
        return str(found[0])

    def count(self, meta: LayerMeta, bbox: Box) -> tuple[int, int]:
        """Features whose boxes meet ``bbox``, and their vertices, through the GiST index alone."""
        with self._conn() as c:
            t = sql.Identifier(self._table(c, meta))
            env = "geom && ST_MakeEnvelope(%s, %s, %s, %s, 4326)"
            try:
                with c.transaction():
                    n, v = c.execute(
                        sql.SQL("SELECT count(*), coalesce(sum(n_vertices), 0) FROM {} WHERE " + env).format(
                            t
                        ),
                        bbox,
                    ).fetchone()
                return int(n), int(v)
            except psycopg.errors.UndefinedColumn:  # a version written before vertices were counted
                (n,) = c.execute(sql.SQL("SELECT count(*) FROM {} WHERE " + env).format(t), bbox).fetchone()
                return int(n), int(n * meta.vertices / max(meta.features, 1))
            except psycopg.errors.UndefinedTable:
                raise VersionGone(meta.version) from None

    def page(
        self, meta: LayerMeta, bbox: Box | None, *, after: int | None, limit: int, before: int | None = None
    ) -> Sequence[tuple[int, int]]:
        """The next ``limit`` candidates in row order after row ``after`` (or, with ``before``, the
        last ``limit`` before that row, nearest first): (row, vertices), no geometry read; every
        row without ``bbox``."""
        if before is None:
            cut, order, bound = "fid > %s", "fid", -1 if after is None else int(after)
        else:
            cut, order, bound = "fid < %s", "fid DESC", int(before)
        with self._conn() as c:
            t = sql.Identifier(self._table(c, meta))
            where = ("geom && ST_MakeEnvelope(%s, %s, %s, %s, 4326) AND " if bbox is not None else "") + cut
            args = (*(bbox or ()), bound, limit)
            try:
                with c.transaction():
                    got = c.execute(
                        sql.SQL(
                            "SELECT fid, n_vertices FROM {} WHERE "
                            + where
                            + " ORDER BY "
                            + order
                            + " LIMIT %s"
                        ).format(t),
                        args,
                    ).fetchall()
            except psycopg.errors.UndefinedColumn:
                mean = int(meta.vertices / max(meta.features, 1)) + 1
                got = [
                    (r, mean)
                    for (r,) in c.execute(
                        sql.SQL(
                            "SELECT fid FROM {} WHERE " + where + " ORDER BY " + order + " LIMIT %s"
                        ).format(t),
                        args,
                    ).fetchall()
                ]
            except psycopg.errors.UndefinedTable:
                raise VersionGone(meta.version) from None
        return [(int(f), int(n)) for f, n in got]

    def rows_of(self, meta: LayerMeta, rows: Sequence[int], bbox: Box | None) -> Rows:
        """The features of the given rows whose shapes meet the box (all of them without one)."""
        shape = " AND ST_Intersects(geom, ST_MakeEnvelope(%s, %s, %s, %s, 4326))" if bbox is not None else ""
        return self._where(meta, "fid = ANY(%s)" + shape, (list(rows), *(bbox or ())))

    def with_id(self, meta: LayerMeta, feature_id: str) -> Rows:
        row = as_row(feature_id)
        return self._where(
            meta,
            "feature_id::text = ANY(%s) OR (feature_id::text = 'null' AND fid = %s)",
            (id_candidates(feature_id), -1 if row is None else row),
        )

    def _where(self, meta: LayerMeta, where: str, args: tuple[Any, ...]) -> Rows:
        with self._conn() as c:
            t = sql.Identifier(self._table(c, meta))
            q = sql.SQL(
                "SELECT fid, feature_id::text, ST_AsBinary(geom), properties::text FROM {} WHERE "
                + where
                + " ORDER BY fid"
            ).format(t)
            try:
                got = c.execute(q, args).fetchall()
            except psycopg.errors.UndefinedTable:
                raise VersionGone(meta.version) from None
        return Rows(
            np.array([r[0] for r in got], dtype=np.int64),
            [r[1].encode() for r in got],
            [bytes(r[2]) for r in got],
            [r[3].encode() for r in got],
        )

    def rows(
        self,
        meta: LayerMeta,
        bbox: Box,
        *,
        props: bool = False,
        limit: int | None = None,
    ) -> Rows:
        with self._conn() as c:
            tbl = self._table(c, meta)
            cols = "fid, feature_id::text, ST_AsBinary(geom)" + (", properties::text" if props else "")
            where = "ST_Intersects(geom, ST_MakeEnvelope(%s, %s, %s, %s, 4326))"
            args: list[Any] = [*bbox]
            q = sql.SQL(
                "SELECT "
                + cols
                + " FROM {} WHERE "
                + where
                + " ORDER BY fid"
                + (" LIMIT %s" if limit is not None else "")
            ).format(sql.Identifier(tbl))
            try:
                rows = c.execute(q, (*args, *([limit] if limit is not None else []))).fetchall()
            except psycopg.errors.UndefinedTable:
                raise VersionGone(meta.version) from None
        return Rows(
            np.array([r[0] for r in rows], dtype=np.int64),
            [r[1].encode() for r in rows],
            [bytes(r[2]) for r in rows],
            [r[3].encode() for r in rows] if props else None,
        )

    def state(self) -> dict[str, Any]:
        try:
            with self._conn() as c:
                version = c.execute("SELECT postgis_lib_version()").fetchone()[0]
        except StoreBusy:
            # Every connection in use is a busy store, not a broken one: still ready.
            return {"store": self.kind, "ok": True, "busy": True}
        except StoreUnavailable as e:
            return {"store": self.kind, "ok": False, "detail": str(e)}
        return {"store": self.kind, "ok": True, "postgis": version}

    def close(self) -> None:
        self._pool.close()


class _Guarded:
    """A pooled connection whose failures become the store's own: busy or unreachable."""

    def __init__(self, pool: ConnectionPool) -> None:
        self._pool = pool
        self._cm = pool.connection()

    def __enter__(self) -> psycopg.Connection[Any]:
        try:
            return self._cm.__enter__()
        except PoolTimeout as e:
            stats = self._pool.get_stats()
            if stats.get("pool_size", 0) >= self._pool.max_size and not stats.get("connections_errors", 0):
                raise StoreBusy(
                    f"all {self._pool.max_size} connections to the PostGIS store are in use; retry in a moment"
                ) from None
            raise StoreUnavailable(_reason(e)) from None
        except psycopg.OperationalError as e:
            raise StoreUnavailable(_reason(e)) from None

    def __exit__(self, *exc: Any) -> None:
        try:
            self._cm.__exit__(*exc)
        except psycopg.OperationalError as e:
            raise StoreUnavailable(_reason(e)) from None
        if exc[0] is not None and issubclass(exc[0], psycopg.OperationalError):
            raise StoreUnavailable(_reason(exc[1])) from None


def _reason(e: BaseException | None) -> str:
    text = str(e).strip().splitlines()[0] if e is not None and str(e).strip() else type(e).__name__
    return f"the PostGIS store is unreachable: {text[:200]}"
