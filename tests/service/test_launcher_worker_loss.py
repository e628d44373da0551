"""A worker killed with connections waiting on its socket loses none of them: the launcher keeps
each worker's socket open, and the worker started in its place answers what was waiting."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import httpx

from . import _server
from ._server import Server

CONNECTIONS = 16  # each lands on one of two workers' sockets, as the kernel hashes it


def _workers(srv: Server) -> list[int]:
    """The launcher's worker processes (not multiprocessing's resource tracker)."""
    kids = Path(f"/proc/{srv.proc.pid}/task/{srv.proc.pid}/children").read_text().split()
    return [int(k) for k in kids if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes()]


def _started(srv: Server, n: int) -> None:
    """Wait until ``n`` workers have said their start-up is complete."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        srv.log.seek(0)
        if srv.log.read().count(b"Application startup complete") >= n:
            srv.log.seek(0, os.SEEK_END)
            return
        time.sleep(0.1)
    raise AssertionError("the workers did not start:\n" + srv.stop())


def _settled(answers: list[int | str]) -> None:
    """Wait until no answer has come for a second: the other worker has answered its share."""
    seen, still = -1, time.monotonic()
    while time.monotonic() - still < 1.0:
        if len(answers) != seen:
            seen, still = len(answers), time.monotonic()
        time.sleep(0.05)


def test_requests_waiting_on_a_killed_workers_socket_are_answered_by_its_replacement(tmp_path):
    srv = _server.start({"STON_WORKERS": "2", "STON_DATA_DIR": str(tmp_path)})
    try:
        _started(srv, 2)
        victim = _workers(srv)[0]
        os.kill(victim, signal.SIGSTOP)  # it accepts nothing more: what reaches its socket waits there
        answers: list[int | str] = []

        def ask() -> None:
            try:
                with httpx.Client(timeout=120) as client:  # a connection of its own
                    answers.append(client.get(srv.base + "/healthz").status_code)
            except httpx.HTTPError as e:
                answers.append(type(e).__name__)

        asks: list[threading.Thread] = []
        for _ in range(4):  # should every connection of a round reach the other worker, another round
            for _ in range(CONNECTIONS):
                asks.append(threading.Thread(target=ask))
                asks[-1].start()
            _settled(answers)
            if len(answers) < len(asks):
                break
        waiting = len(asks) - len(answers)
        os.kill(victim, signal.SIGKILL)
        for t in asks:
            t.join(150)
        assert waiting > 0, "every connection reached the other worker: the kill tested nothing"
        assert answers == [200] * len(asks), answers
        assert victim not in _workers(srv) and len(_workers(srv)) == 2
    finally:
        srv.stop()
