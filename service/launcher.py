"""One way to start the service: ``python -m service`` and ``ston serve`` both come here.

Host, port and workers default to the settings (``STON_HOST``, default
127.0.0.1; ``STON_PORT``, default 8000; ``STON_WORKERS``, default 1), so
the two commands bind the same address unless told otherwise.
"""

from __future__ import annotations

import argparse

from .settings import get_settings


def add_arguments(ap: argparse.ArgumentParser) -> None:
    s = get_settings()
    ap.add_argument("--host", default=s.host, help=f"bind address (STON_HOST, default {s.host})")
    ap.add_argument("--port", type=int, default=s.port, help=f"port (STON_PORT, default {s.port})")
    ap.add_argument(
        "--workers", type=int, default=s.workers, help=f"worker processes (STON_WORKERS, default {s.workers})"
    )


def _connection_cap(wanted: int) -> int:
    """Raise the open-file limit as far as allowed and keep the connection cap
    below it, so that running out of descriptors never stops /healthz."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or hard > soft:
        target = 65536 if hard == resource.RLIM_INFINITY else hard
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):  # pragma: no cover - not allowed here: keep the soft limit
            pass
    return max(1, min(wanted, soft - 64))


def serve(host: str, port: int, workers: int) -> None:
    import uvicorn

    s = get_settings()
    uvicorn.run(
        "service.main:app",
        host=host,
        port=port,
        workers=workers,
        http="service.protocol:GuardedH11Protocol",
        limit_concurrency=_connection_cap(s.max_connections),
        timeout_keep_alive=s.keep_alive_s,
        limit_max_requests=s.limit_max_requests,
        # Workers that recycle at the same moment leave nobody to answer.
        limit_max_requests_jitter=max(1, s.limit_max_requests // 5) if s.limit_max_requests else 0,
        timeout_graceful_shutdown=30,
        proxy_headers=True,
        access_log=False,  # the service writes its own JSON access line
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m service", description="Serve the STON route service.")
    add_arguments(ap)
    args = ap.parse_args(argv)
    serve(args.host, args.port, args.workers)
