"""Service settings: one class, read from ``STON_*`` environment variables."""

from __future__ import annotations

import argparse
import logging
import math
from functools import lru_cache
from typing import Any

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Limits and defaults in force.  Every field is ``STON_<NAME>`` in the environment."""

    model_config = SettingsConfigDict(env_prefix="STON_")

    host: str = "127.0.0.1"
    port: int = 8000
    workers: int | None = Field(
        None, ge=1, description="worker processes; by default one per core the process may use (cgroup-aware)"
    )
    max_body_bytes: int = Field(20 * 1024 * 1024, ge=1024, description="request bodies above this get 413")
    max_obstacle_vertices: int = Field(200_000, ge=1, description="obstacle vertices above this get 422")
    max_route_vertices: int = Field(20_000, ge=2)
    max_snapshot_vertices: int = Field(
        1_000_000, ge=1, description="vertices of all snapshots in one answer; more asked gets 422"
    )
    default_deadline_ms: int = Field(10_000, ge=1)
    max_deadline_ms: int = Field(30_000, ge=1)
    max_in_flight: int = Field(
        1,
        ge=1,
        description="solves one worker runs at once: one, as a solve is Python under the GIL (run a worker "
        "per core instead)",
    )
    max_queue: int = Field(64, ge=0, description="requests that may wait for a solve slot in one worker")
    max_queue_wait_ms: int = Field(
        1000, ge=0, description="longest a request waits for a slot before it gets 503 with Retry-After"
    )
    batch_share: float = Field(
        0.5,
        gt=0,
        le=1,
        description="the share of a worker's solve slots that batches together may hold (at least 1)",
    )
    header_timeout_s: float = Field(5.0, gt=0, description="request headers must arrive within this")
    body_timeout_s: float = Field(30.0, gt=0, description="the whole request body must arrive within this")
    write_timeout_s: float = Field(30.0, gt=0, description="a client that reads nothing this long is dropped")
    keep_alive_s: int = Field(5, ge=1, description="idle keep-alive connections close after this")
    max_connections: int = Field(
        1000, ge=1, description="open connections per worker; more get 503 (capped below the fd limit)"
    )
    limit_max_requests: int | None = Field(None, ge=1, description="recycle a worker after this many")
    cors_origins: list[str] = Field(
        default_factory=list,
        description="origins whose pages may call the API (a JSON list); none by default",
    )
    tile_url: str | None = Field(None, description="optional XYZ tile URL for the map page background")
    public_url: str | None = Field(
        None,
        description="the service's address as clients reach it (https://host/prefix), for the absolute links "
        "of the OGC API; by default the address each request was sent to",
    )
    tile_attribution: str | None = Field(None, description="the tiles' attribution, shown on the map")
    trusted_proxies: str = Field(
        "",
        description="comma-separated addresses or networks (10.0.0.0/8) of the reverse proxies whose "
        "X-Forwarded-For and X-Forwarded-Proto are believed; by default none, and a client is the address "
        "that connected",
    )
    max_batch_routes: int = Field(10_000, ge=1, description="routes in one batch; more get 422")
    default_batch_deadline_ms: int = Field(
        60_000, ge=1, description="a batch's whole deadline when it sends no deadline_ms"
    )
    max_batch_deadline_ms: int = Field(
        300_000, ge=1, description="a batch's whole deadline; routes not started by then are skipped"
    )
    data_dir: str = Field("./data", description="where the embedded store keeps layers (GeoPackage files)")
    database_url: SecretStr | None = Field(
        None, description="postgresql://... : keep layers in PostGIS, shared by every replica, instead"
    )
    admin_token: SecretStr | None = Field(
        None, description="layer writes need 'Authorization: Bearer <token>'; without one they answer 403"
    )

    @field_validator("admin_token", mode="before")
    @classmethod
    def _blank_token_is_none(cls, value: Any) -> Any:
        """An empty or blank token is no token: writes stay closed, and the start-up log says so."""
        raw = value.get_secret_value() if isinstance(value, SecretStr) else value
        if isinstance(raw, str):
            if not raw.strip():
                logging.getLogger("ston.error").warning(
                    "STON_ADMIN_TOKEN is set but empty: layer writes are disabled (they answer 403)"
                )
                return None
            return raw.strip()
        return value

    layer_cache_bytes: int = Field(256 * 1024 * 1024, ge=0, description="each worker's layer tile cache")
    mesh_cache_bytes: int = Field(
        512 * 1024 * 1024, ge=0, description="each worker's navigation meshes of layers, one per version"
    )
    recent_mesh_bytes: int = Field(
        64 * 1024 * 1024,
        ge=0,
        description="each worker's navigation meshes of inline obstacles that a plan sends again as "
        "they were (a map client at every drag), built when they come the second time; 0: none",
    )
    mesh_on_write: bool = Field(
        True,
        description="begin a version's navigation mesh in the background when a PUT writes it; "
        "off, a mesh is built on the version's first plan",
    )
    max_mesh_vertices: int = Field(
        2_000_000, ge=0, description="a layer of more vertices is planned through by corridors, not meshed"
    )
    job_workers: int = Field(
        1,
        ge=1,
        description="jobs of OGC API – Processes one worker runs at once (each solve still takes a slot)",
    )
    max_jobs_per_client: int = Field(
        4, ge=1, description="jobs one client may have accepted or running at once; more get 429"
    )
    job_retention_s: int = Field(
        86_400, ge=60, description="a finished job and its result are kept this long"
    )
    max_job_result_bytes: int = Field(
        64 * 2**20, ge=1, description="a job whose result is larger fails, saying so, and keeps none"
    )
    max_jobs_kept_per_client: int = Field(
        100, ge=1, description="jobs one client may have kept (not yet dismissed or forgotten); more get 429"
    )
    max_job_bytes_per_client: int = Field(
        512 * 2**20,
        ge=1,
        description="bytes of results one client may have kept; past them, new jobs get 429",
    )
    max_job_bytes: int = Field(
        4 * 2**30, ge=1, description="bytes of results all clients together may have kept; past them, 507"
    )
    job_stale_s: float = Field(
        30.0, gt=0, description="a running job untouched this long belonged to a worker that stopped: failed"
    )
    max_job_deadline_ms: int = Field(
        3_600_000,
        ge=1,
        description="an asynchronous batch job's whole deadline (a request's is max_batch_deadline_ms)",
    )
    dask_scheduler: str | None = Field(
        None,
        description="tcp://host:8786: run batch jobs on this Dask cluster, partitioned as ston batch does",
    )
    max_layer_features: int = Field(2_000_000, ge=1, description="layers above this get 413")
    max_layer_body_bytes: int = Field(
        200 * 1024 * 1024, ge=1024, description="PUT /v1/layers bodies above this get 413"
    )


def worker_count(s: Settings) -> int:
    """Worker processes: STON_WORKERS, or one per core the process may use."""
    if s.workers is not None:
        return s.workers
    return cores()


def cores() -> int:
    """The cores this process may use: its CPU affinity, capped by a cgroup CPU limit
    (a Kubernetes ``resources.limits.cpu``), rounded up."""
    import os
    from pathlib import Path

    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:  # cgroup v2
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            n = min(n, math.ceil(int(quota) / int(period)))
    except (OSError, ValueError):
        try:  # cgroup v1
            q = int(Path("/sys/fs/cgroup/cpu/cpu.cfs_quota_us").read_text())
            p = int(Path("/sys/fs/cgroup/cpu/cpu.cfs_period_us").read_text())
            if q > 0 and p > 0:
                n = min(n, math.ceil(q / p))
        except (OSError, ValueError):
            pass
    return max(1, n)


def serve_arguments(ap: argparse.ArgumentParser) -> None:
    """``--host``, ``--port`` and ``--workers``, for ``python -m service`` and ``ston serve`` alike."""
    s = get_settings()
    ap.add_argument("--host", default=s.host, help=f"bind address (STON_HOST, default {s.host})")
    ap.add_argument("--port", type=int, default=s.port, help=f"port (STON_PORT, default {s.port})")
    n = worker_count(s)
    ap.add_argument(
        "--workers",
        type=int,
        default=n,
        help=f"worker processes (STON_WORKERS; by default one per core this process may use: {n})",
    )


OFFLINE_DEADLINE_MS = 3_600_000  # an hour: a request's budget on the command line and in the fleet
OFFLINE_MAX_DEADLINE_MS = 86_400_000  # a day, the most --deadline-ms may ask for
OFFLINE_MAX_OBSTACLE_VERTICES = 50_000_000  # a whole city's footprints, read from a file or a store


def offline() -> Settings:
    """The one profile for work off the web, the CLI's and the fleet's: no client waits on a
    connection, so the budgets are an hour by default and a day at most, and the obstacle limit
    is what a machine's memory holds rather than what one request should send."""
    return Settings(
        default_deadline_ms=OFFLINE_DEADLINE_MS,
        max_deadline_ms=OFFLINE_MAX_DEADLINE_MS,
        max_obstacle_vertices=OFFLINE_MAX_OBSTACLE_VERTICES,
    )


@lru_cache
def get_settings() -> Settings:
    return Settings()
