"""``python -m service``: run uvicorn with the settings' host, port and workers."""

from __future__ import annotations

import argparse

import uvicorn

from .settings import get_settings


def main() -> None:
    s = get_settings()
    ap = argparse.ArgumentParser(prog="python -m service", description="Serve the STON route service.")
    ap.add_argument("--host", default=s.host)
    ap.add_argument("--port", type=int, default=s.port)
    ap.add_argument("--workers", type=int, default=s.workers)
    args = ap.parse_args()
    uvicorn.run(
        "service.main:app",
        host=args.host,
        port=args.port,
        workers=args.workers,
        limit_max_requests=s.limit_max_requests,
        timeout_graceful_shutdown=30,
        proxy_headers=True,
        access_log=False,  # the service writes its own JSON access line
    )


if __name__ == "__main__":
    main()
