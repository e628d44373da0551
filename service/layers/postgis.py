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
from datetime import datetime, timezone
from typing import Any

import numpy as np
import orjson
import psycopg
import shapely
from psycopg import sql
from psycopg_pool import ConnectionPool, PoolTimeout

from .model import LayerMeta, Prepared, StoreUnavailable
from .store import Box, Rows, VersionGone

_SCHEMA = """
CREATE EXTENSION IF NOT EXISTS postgis;
CREATE TABLE IF NOT EXISTS ston_layers (
    name text PRIMARY KEY,
    version text NOT NULL,
    tbl text NOT NULL,
    previous_tbl text,
    meta jsonb NOT NULL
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

    def put(self, name: str, prepared: Prepared) -> tuple[LayerMeta, bool]:
        created = datetime.now(timezone.utc).isoformat(timespec="seconds")
        meta = prepared.meta(name, created, self.kind)
        tbl = f"ston_layer_{meta.version}_{uuid.uuid4().hex[:8]}"
        with self._conn() as c, c.transaction():
            c.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (name,))
            old = c.execute(
                "SELECT tbl, previous_tbl, meta FROM ston_layers WHERE name = %s", (name,)
            ).fetchone()
            if old is not None and old[2]["version"] == meta.version:
                return LayerMeta.load(old[2]), False  # the same features: the version in force stands
            t = sql.Identifier(tbl)
            c.execute(
                sql.SQL(
                    "CREATE TABLE {} (fid bigint PRIMARY KEY, feature_id jsonb, properties jsonb, "
                    "geom geometry(Geometry, 4326) NOT NULL)"
                ).format(t)
            )
            hexes = shapely.to_wkb(prepared.geoms, hex=True)
            with c.cursor().copy(
                sql.SQL("COPY {} (fid, feature_id, properties, geom) FROM STDIN").format(t)
            ) as cp:
                for i, (fid_json, props, h) in enumerate(
                    zip(prepared.id_json(), prepared.props, hexes, strict=True)
                ):
                    cp.write_row((i, fid_json.decode(), props.decode(), h))
            c.execute(sql.SQL("CREATE INDEX ON {} USING gist (geom)").format(t))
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
        return meta, old is None

    def meta(self, name: str) -> LayerMeta | None:
        with self._conn() as c:
            row = c.execute("SELECT meta FROM ston_layers WHERE name = %s", (name,)).fetchone()
        return LayerMeta.load(row[0]) if row else None

    def list(self) -> list[LayerMeta]:
        with self._conn() as c:
            rows = c.execute("SELECT meta FROM ston_layers ORDER BY name").fetchall()
        return [LayerMeta.load(r[0]) for r in rows]

    def delete(self, name: str) -> bool:
        with self._conn() as c, c.transaction():
            c.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (name,))
            row = c.execute(
                "DELETE FROM ston_layers WHERE name = %s RETURNING tbl, previous_tbl", (name,)
            ).fetchone()
            if row is None:
                return False
            for t in row:
                if t:
                    c.execute(sql.SQL("DROP TABLE IF EXISTS {}").format(sql.Identifier(t)))
        return True

    def rows(self, meta: LayerMeta, bbox: Box, *, props: bool = False, limit: int | None = None) -> Rows:
        with self._conn() as c:
            found = c.execute(
                "SELECT tbl FROM ston_layers WHERE name = %s AND version = %s "
                "UNION ALL SELECT previous_tbl FROM ston_layers WHERE name = %s AND previous_tbl LIKE %s",
                (meta.name, meta.version, meta.name, f"ston_layer_{meta.version}_%"),
            ).fetchone()
            if found is None:
                raise VersionGone(meta.version)
            cols = "fid, feature_id::text, ST_AsBinary(geom)" + (", properties::text" if props else "")
            q = sql.SQL(
                "SELECT "
                + cols
                + " FROM {} WHERE ST_Intersects(geom, ST_MakeEnvelope(%s, %s, %s, %s, 4326)) "
                "ORDER BY fid" + (" LIMIT %s" if limit is not None else "")
            ).format(sql.Identifier(found[0]))
            try:
                rows = c.execute(q, (*bbox, *([limit] if limit is not None else []))).fetchall()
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
        except StoreUnavailable as e:
            return {"store": self.kind, "ok": False, "detail": str(e)}
        return {"store": self.kind, "ok": True, "postgis": version}

    def close(self) -> None:
        self._pool.close()


class _Guarded:
    """A pooled connection whose connection failures become StoreUnavailable."""

    def __init__(self, pool: ConnectionPool) -> None:
        self._cm = pool.connection()

    def __enter__(self) -> psycopg.Connection[Any]:
        try:
            return self._cm.__enter__()
        except (PoolTimeout, psycopg.OperationalError) as e:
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
