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


def serve(host: str, port: int, workers: int) -> None:
    import uvicorn

    uvicorn.run(
        "service.main:app",
        host=host,
        port=port,
        workers=workers,
        limit_max_requests=get_settings().limit_max_requests,
        timeout_graceful_shutdown=30,
        proxy_headers=True,
        access_log=False,  # the service writes its own JSON access line
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m service", description="Serve the STON route service.")
    add_arguments(ap)
    args = ap.parse_args(argv)
    serve(args.host, args.port, args.workers)
