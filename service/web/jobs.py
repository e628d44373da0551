"""Jobs of OGC API – Processes, kept where the layers are kept.

A job is a request to one of the processes (tighten, smooth, hull and the
batches), run later and answered from here: its status, its progress, and
its result once it has one.  Jobs live in the layer store, so any worker,
and on PostGIS any replica, answers for any job, and a worker's restart
loses none of them:

- with GeoPackage layers, in ``STON_DATA_DIR/jobs.sqlite`` (one SQLite
  file, WAL, shared by the workers of one host);
- with PostGIS, in the table ``ston_jobs`` of the same database.

The worker running a job touches it every :data:`HEARTBEAT_S`.  A job left
``accepted`` or ``running`` without a touch for ``stale_s`` belonged to a
worker that stopped (a restart, a crash): whoever reads it next says so,
and marks it failed, rather than keep it running forever.  A worker the
launcher starts in place of one that exited does so at once for every job
untouched for :data:`DEAD_AFTER_S` (a few missed heartbeats), so that the
jobs of a worker killed with SIGKILL hold no client's cap for ``stale_s``.
"""

from __future__ import annotations

import sqlite3
import threading
import time
import uuid
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import orjson

HEARTBEAT_S = 2.0
DEAD_AFTER_S = 3 * HEARTBEAT_S  # untouched this long, after a worker was seen to exit: its job
ACTIVE = ("accepted", "running")
DONE = ("successful", "failed", "dismissed")


def now() -> float:
    return time.time()


def iso(t: float | None) -> str | None:
    return (
        None
        if t is None
        else datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
    )


@dataclass
class Job:
    """One job: what it runs, for whom, and how far it got (OGC API – Processes' statusInfo)."""

    id: str
    process: str
    owner: str  # who asked (``auth.owner``): their client, and the key they sent
    status: str = "accepted"
    message: str = "queued"
    progress: int = 0  # per cent
    created: float = field(default_factory=now)
    started: float | None = None
    finished: float | None = None
    updated: float = field(default_factory=now)
    media: str = "application/geo+json"  # of the result
    response: str = "raw"  # the result as it is, or in a results document {"result": ...}
    problem: dict[str, Any] | None = None  # why it failed, as a problem document

    @classmethod
    def new(cls, process: str, owner: str, response: str = "raw") -> Job:
        return cls(uuid.uuid4().hex, process, owner, response=response)

    def status_info(self, base: str) -> dict[str, Any]:
        here = f"{base}/jobs/{self.id}"
        links = [{"rel": "self", "type": "application/json", "href": here, "title": "this job"}]
        if self.status == "successful":
            links.append(
                {
                    "rel": "http://www.opengis.net/def/rel/ogc/1.0/results",
                    "type": self.media if self.response == "raw" else "application/json",
                    "href": f"{here}/results",
                    "title": "its result",
                }
            )
        doc: dict[str, Any] = {
            "jobID": self.id,
            "processID": self.process,
            "type": "process",
            "status": self.status,
            "message": self.message,
            "progress": self.progress,
            "created": iso(self.created),
            "updated": iso(self.updated),
            "links": links,
        }
        if self.started is not None:
            doc["started"] = iso(self.started)
        if self.finished is not None:
            doc["finished"] = iso(self.finished)
        if self.problem is not None:
            doc["problem"] = self.problem
        return doc


class Jobs(Protocol):
    """What both job stores do."""

    def create(self, job: Job) -> None: ...

    def get(self, job_id: str) -> Job | None: ...

    def save(self, job: Job) -> bool:
        """Write the job's status fields (not its result); False when the job is gone (dismissed)."""

    def finish(self, job: Job, result: bytes | None) -> None:
        """Write its final status, and its result when it has one."""

    def result_size(self, job_id: str) -> int | None:
        """Bytes of the job's result, None when it has none."""

    def result_part(self, job_id: str, start: int, size: int) -> bytes:
        """``size`` bytes of the result from byte ``start`` (0-based): a read a piece at a time."""

    def kept(self, client: str) -> tuple[int, int]:
        """The client's jobs not yet dismissed or forgotten, and the bytes of their results."""

    def kept_bytes(self) -> int:
        """Bytes of every job's result."""

    def owned(self, owner: str, limit: int) -> list[Job]: ...

    def active(self, client: str) -> int: ...

    def delete(self, job_id: str) -> None: ...

    def purge(self, before: float) -> int:
        """Drop jobs that ended before ``before``; how many."""

    def touch(self, ids: list[str]) -> None:
        """A running worker's heartbeat for its jobs."""

    def untouched(self, before: float, limit: int) -> list[Job]:
        """Jobs accepted or running whose heartbeat stopped before ``before``, oldest first."""


_FIELDS = ("status", "message", "progress", "started", "finished", "updated", "media", "problem", "response")


def _row(job: Job) -> dict[str, Any]:
    d = asdict(job)
    d["problem"] = orjson.dumps(job.problem).decode() if job.problem is not None else None
    return d


def _job(d: dict[str, Any]) -> Job:
    d = dict(d)
    if d.get("problem"):
        d["problem"] = orjson.loads(d["problem"])
    return Job(**{k: d[k] for k in Job.__dataclass_fields__})


class _SqlJobs:
    """The jobs table's queries, written once for both databases: ``?`` for each value and
    ``{t}`` for the table, which each store's ``_fetch`` and ``_run`` turn into its own."""

    _NAMES = ", ".join(Job.__dataclass_fields__)
    _SETS = ", ".join(f"{k} = ?" for k in _FIELDS)

    def _fetch(self, sql: str, args: tuple[Any, ...]) -> list[tuple[Any, ...]]:
        raise NotImplementedError

    def _run(self, sql: str, args: tuple[Any, ...]) -> int:
        raise NotImplementedError

    def _job_of(self, row: tuple[Any, ...]) -> Job:
        return _job(dict(zip(Job.__dataclass_fields__, row, strict=True)))

    def create(self, job: Job) -> None:
        d = _row(job)
        self._run(f"INSERT INTO {{t}} ({', '.join(d)}) VALUES ({', '.join('?' * len(d))})", tuple(d.values()))

    def get(self, job_id: str) -> Job | None:
        rows = self._fetch(f"SELECT {self._NAMES} FROM {{t}} WHERE id = ?", (job_id,))
        return self._job_of(rows[0]) if rows else None

    def save(self, job: Job) -> bool:
        d = _row(job)
        return (
            self._run(f"UPDATE {{t}} SET {self._SETS} WHERE id = ?", (*(d[k] for k in _FIELDS), job.id)) > 0
        )

    def finish(self, job: Job, result: bytes | None) -> None:
        d = _row(job)
        self._run(
            f"UPDATE {{t}} SET {self._SETS}, result = ? WHERE id = ?",
            (*(d[k] for k in _FIELDS), result, job.id),
        )

    def owned(self, owner: str, limit: int) -> list[Job]:
        rows = self._fetch(
            f"SELECT {self._NAMES} FROM {{t}} WHERE owner = ? ORDER BY created DESC LIMIT ?", (owner, limit)
        )
        return [self._job_of(r) for r in rows]

    def result_size(self, job_id: str) -> int | None:
        rows = self._fetch("SELECT length(result) FROM {t} WHERE id = ?", (job_id,))
        return None if not rows or rows[0][0] is None else int(rows[0][0])

    def result_part(self, job_id: str, start: int, size: int) -> bytes:
        rows = self._fetch("SELECT substr(result, ?, ?) FROM {t} WHERE id = ?", (start + 1, size, job_id))
        return bytes(rows[0][0]) if rows and rows[0][0] is not None else b""

    _CLIENTS = "(owner = ? OR substr(owner, 1, ?) = ?)"  # a client's jobs, under every key it sent

    @staticmethod
    def _client(client: str) -> tuple[str, int, str]:
        """The values of ``_CLIENTS`` for ``client``: itself, or itself and a key after a space."""
        return client, len(client) + 1, client + " "

    def kept(self, client: str) -> tuple[int, int]:
        rows = self._fetch(
            f"SELECT count(*), coalesce(sum(length(result)), 0) FROM {{t}} WHERE {self._CLIENTS} "
            "AND status <> 'dismissed'",
            self._client(client),
        )
        return int(rows[0][0]), int(rows[0][1])

    def kept_bytes(self) -> int:
        rows = self._fetch("SELECT coalesce(sum(length(result)), 0) FROM {t}", ())
        return int(rows[0][0])

    def active(self, client: str) -> int:
        """The client's jobs accepted or running, under every key it used (see ``auth.owner``)."""
        rows = self._fetch(
            f"SELECT count(*) FROM {{t}} WHERE {self._CLIENTS} AND status IN ('accepted', 'running')",
            self._client(client),
        )
        return int(rows[0][0])

    def delete(self, job_id: str) -> None:
        self._run("DELETE FROM {t} WHERE id = ?", (job_id,))

    def purge(self, before: float) -> int:
        return self._run(
            "DELETE FROM {t} WHERE status IN ('successful', 'failed', 'dismissed') AND finished < ?",
            (before,),
        )

    def untouched(self, before: float, limit: int) -> list[Job]:
        rows = self._fetch(
            f"SELECT {self._NAMES} FROM {{t}} WHERE status IN ('accepted', 'running') AND updated < ? "
            "ORDER BY updated LIMIT ?",
            (before, limit),
        )
        return [self._job_of(r) for r in rows]

    def touch(self, ids: list[str]) -> None:
        if ids:
            self._run(
                f"UPDATE {{t}} SET updated = ? WHERE id IN ({', '.join('?' * len(ids))}) "
                "AND status IN ('accepted', 'running')",
                (now(), *ids),
            )


class SqliteJobs(_SqlJobs):
    """Jobs in one SQLite file beside the GeoPackage layers."""

    def __init__(self, data_dir: str | Path) -> None:
        self.path = Path(data_dir) / "jobs.sqlite"
        self._ready = False
        self._lock = threading.Lock()

    def _db(self) -> sqlite3.Connection:
        if not self._ready:
            with self._lock:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                with sqlite3.connect(self.path, timeout=10) as c:
                    c.execute("PRAGMA journal_mode=WAL")
                    c.execute(
                        "CREATE TABLE IF NOT EXISTS jobs (id TEXT PRIMARY KEY, process TEXT, owner TEXT, "
                        "status TEXT, message TEXT, progress INTEGER, created REAL, started REAL, "
                        "finished REAL, updated REAL, media TEXT, problem TEXT, response TEXT, result BLOB)"
                    )
                    c.execute("CREATE INDEX IF NOT EXISTS jobs_owner ON jobs (owner, created)")
                self._ready = True
        return sqlite3.connect(self.path, timeout=10, isolation_level=None)

    def _fetch(self, sql: str, args: tuple[Any, ...]) -> list[tuple[Any, ...]]:
        c = self._db()
        try:
            return list(c.execute(sql.format(t="jobs"), args).fetchall())
        finally:
            c.close()

    def _run(self, sql: str, args: tuple[Any, ...]) -> int:
        c = self._db()
        try:
            return int(c.execute(sql.format(t="jobs"), args).rowcount)
        finally:
            c.close()


_PG_SCHEMA = """
CREATE TABLE IF NOT EXISTS ston_jobs (
    id text PRIMARY KEY, process text NOT NULL, owner text NOT NULL, status text NOT NULL,
    message text, progress integer, created double precision, started double precision,
    finished double precision, updated double precision, media text, problem text, response text,
    result bytea
);
CREATE INDEX IF NOT EXISTS ston_jobs_owner ON ston_jobs (owner, created);
"""


class PostgresJobs(_SqlJobs):
    """Jobs in the PostGIS store's database, through its connection pool: any replica answers."""

    def __init__(self, store: Any) -> None:
        self.store = store
        self._ready = False

    def _conn(self) -> Any:
        conn = self.store._conn()
        if not self._ready:
            with conn as c, c.transaction():
                c.execute("SELECT pg_advisory_xact_lock(7502)")
                c.execute(_PG_SCHEMA)
            self._ready = True
            conn = self.store._conn()
        return conn

    @staticmethod
    def _sql(sql: str) -> str:
        return sql.format(t="ston_jobs").replace("?", "%s")

    def _fetch(self, sql: str, args: tuple[Any, ...]) -> list[tuple[Any, ...]]:
        with self._conn() as c:
            return list(c.execute(self._sql(sql), args).fetchall())

    def _run(self, sql: str, args: tuple[Any, ...]) -> int:
        with self._conn() as c:
            return int(c.execute(self._sql(sql), args).rowcount)


def open_jobs(store: Any, data_dir: str) -> Jobs:
    """The job store beside the layer store ``store``."""
    if getattr(store, "kind", "") == "postgis":
        return PostgresJobs(store)
    return SqliteJobs(data_dir)
