"""One way to start the service: ``python -m service`` and ``ston serve`` both come here.

Host, port and workers default to the settings (``STON_HOST``, default
127.0.0.1; ``STON_PORT``, default 8000; ``STON_WORKERS``, by default one per
core the process may use), so the two commands bind the same address unless
told otherwise.  Each worker runs one solve at a time (``STON_MAX_IN_FLIGHT``):
a solve is Python under the GIL, so more at once in one process only take
turns, each slower, and a worker per core is what uses the cores.  numpy's
BLAS and OpenMP pools are held to one thread a worker for the same reason,
unless the environment says otherwise.
"""

from __future__ import annotations

import argparse
import os
import socket
import threading
from typing import Any

from ..settings import get_settings, serve_arguments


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


_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _config(s: Any) -> dict[str, Any]:
    """uvicorn's settings, the same for one process or many."""
    return {
        "http": "service.web.protocol:GuardedH11Protocol",
        "limit_concurrency": _connection_cap(s.max_connections),
        "timeout_keep_alive": s.keep_alive_s,
        "limit_max_requests": s.limit_max_requests,
        # Workers that recycle at the same moment leave nobody to answer.
        "limit_max_requests_jitter": max(1, s.limit_max_requests // 5) if s.limit_max_requests else 0,
        "timeout_graceful_shutdown": 30,
        # A client's address (the owner of its jobs, in the access log) is the connection's, unless
        # the connection comes from a proxy the operator named.
        "proxy_headers": bool(s.trusted_proxies.strip()),
        "forwarded_allow_ips": s.trusted_proxies.strip() or None,
        "access_log": False,  # the service writes its own JSON access line
    }


def banner(host: str, port: int, workers: int, s: Any) -> str:
    """What a newcomer needs once the server is up: where the page, the docs and
    the API are, and whether layer writes are open."""
    from .routes.page import STATIC

    shown = "localhost" if host in ("0.0.0.0", "::", "") else (f"[{host}]" if ":" in host else host)
    base = f"http://{shown}:{port}"
    page = f"{base}/"
    if not (STATIC / "vendor" / "leaflet" / "leaflet.js").is_file():
        page += "  (answers 503: the page's scripts are not built; run `make static` with npm)"
    store = "PostGIS (STON_DATABASE_URL)" if s.database_url else f"GeoPackage files in {s.data_dir}"
    writes = (
        "on, with 'Authorization: Bearer $STON_ADMIN_TOKEN'"
        if s.admin_token
        else "off (they answer 403): set STON_ADMIN_TOKEN to open them"
    )
    return "\n".join(
        [
            f"ston: {workers} worker{'s' if workers != 1 else ''} on http://{host}:{port}",
            f"  map page      {page}",
            f"  API docs      {base}/docs  (ReDoc {base}/redoc, the OpenAPI document {base}/openapi.json)",
            f"  OGC API       {base}/ogc",
            f"  layers        {store}; writes {writes}",
        ]
    )


def serve(host: str, port: int, workers: int) -> None:
    for var in _ONE_THREAD:  # before any worker imports numpy
        os.environ.setdefault(var, "1")
    import uvicorn

    s = get_settings()
    _claim(host, port)  # a port another server holds fails here, once, whatever the workers
    if workers > 1 and hasattr(socket, "SO_REUSEPORT"):
        _supervise(host, port, workers, _config(s))
        return
    import sys

    print(banner(host, port, workers, s), file=sys.stderr, flush=True)
    uvicorn.run("service.main:app", host=host, port=port, workers=workers, **_config(s))


def _listener(host: str, port: int) -> socket.socket:
    """A listening socket for one worker, beside its siblings' on the same port.

    With SO_REUSEPORT the kernel spreads new connections over the workers'
    sockets.  With one socket shared by every worker, as uvicorn's own
    supervisor has it, whichever worker wakes first accepts every connection
    waiting: wrk's 16 connections all went to one of two workers in half the
    runs, and the other sat idle."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # IPPROTO_TCP named, not 0: asyncio sets TCP_NODELAY only on sockets that say they are TCP,
    # and without it every keep-alive answer waited 40 ms for a delayed ACK.
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def _claim(host: str, port: int) -> None:
    """Exit with status 1 and one line when another process listens on the port.

    The workers' sockets set SO_REUSEPORT to share it among themselves, and
    the kernel lets any process of the same user join such a group: a second
    server started on a busy port would silently answer part of its traffic
    with its own settings.  A probe without SO_REUSEPORT is refused by any
    socket already bound there (a group's, or a single server's), and is
    closed before the workers bind theirs."""
    import sys

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    probe = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed server's TIME_WAIT is no owner
        probe.bind((host, port))
    except OSError as e:
        print(
            f"ston: cannot serve on {host}:{port}: {e.strerror or e} (another server is there; stop it, "
            "or give another --port)",
            file=sys.stderr,
            flush=True,
        )
        raise SystemExit(1) from None
    finally:
        probe.close()


def _worker(
    sock: socket.socket, config: dict[str, Any], replaces: bool = False
) -> None:  # pragma: no cover - a child process
    import uvicorn

    if replaces:
        from .processes import replacing_a_worker

        replacing_a_worker()
    uvicorn.Server(uvicorn.Config("service.main:app", **config)).run(sockets=[sock])


def _supervise(host: str, port: int, workers: int, config: dict[str, Any]) -> None:
    """``workers`` processes, each with its own socket on the port; one that exits (a
    recycled worker, or a crash) is started again, and settles the jobs it left; SIGTERM and
    SIGINT stop them all, each finishing the requests it has.

    The sockets are made here and handed to the workers, and this process keeps each open
    while its worker lives and between one worker and the next.  So the connections waiting
    in a socket's queue when its worker dies, even by kill -9, are not reset with it: the
    kernel goes on queueing there, and the worker started in its place accepts them."""
    import multiprocessing
    import signal
    import sys

    ctx = multiprocessing.get_context("spawn")
    stopping = threading.Event()
    socks = [_listener(host, port) for _ in range(workers)]

    def spawn(k: int, replaces: bool = False) -> Any:
        p = ctx.Process(target=_worker, args=(socks[k], config, replaces), daemon=False)
        p.start()
        return p

    procs = [spawn(k) for k in range(workers)]

    def stop(signum: int, _frame: Any) -> None:
        stopping.set()
        for p in procs:
            if p.is_alive() and p.pid is not None:
                os.kill(p.pid, signal.SIGTERM)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(banner(host, port, workers, get_settings()), file=sys.stderr, flush=True)
    while not stopping.is_set():
        for k, p in enumerate(procs):
            if not p.is_alive() and not stopping.is_set():
                procs[k] = spawn(k, replaces=True)  # it settles the jobs the one before left
        stopping.wait(0.2)
    # Each worker holds its socket until it has stopped listening; once they all have, new
    # connections are refused rather than left waiting for a worker that is not coming.
    for sock in socks:
        sock.close()
    for p in procs:
        p.join(config["timeout_graceful_shutdown"] + 5)
        if p.is_alive():
            p.kill()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m service", description="Serve the STON route service.")
    serve_arguments(ap)
    args = ap.parse_args(argv)
    serve(args.host, args.port, args.workers)
