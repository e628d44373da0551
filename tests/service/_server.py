"""Start the service for real: ``python -m service`` (the container's entry command) on loopback."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Server:
    base: str
    port: int
    proc: subprocess.Popen

    log: Any = None  # the server's output: a file, never a pipe that could fill and block it

    def stop(self) -> str:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if self.log is None:
            return ""
        self.log.seek(0)
        out = self.log.read().decode(errors="replace")
        self.log.close()
        self.log = None
        return out


def start(env: dict[str, str] | None = None, *args: str) -> Server:
    port = free_port()
    # One worker unless asked: the tests read that process's RSS and CPU.
    full = {
        **os.environ,
        "STON_PORT": str(port),
        "STON_HOST": "127.0.0.1",
        "STON_WORKERS": "1",
        **(env or {}),
    }
    log = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", *args], env=full, stdout=log, stderr=subprocess.STDOUT
    )
    srv = Server(f"http://127.0.0.1:{port}", port, proc, log)
    deadline = time.monotonic() + 120  # a cold start compiles the planner: ample room on a busy machine
    while time.monotonic() < deadline:
        try:
            if httpx.get(srv.base + "/healthz", timeout=1).status_code == 200:
                return srv
        except httpx.HTTPError:
            time.sleep(0.05)
        if proc.poll() is not None:
            break
    raise AssertionError("the server did not start:\n" + srv.stop())


def _status_bytes(pid: int, key: str) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    raise AssertionError(f"no {key} for process {pid}")


def rss_bytes(pid: int) -> int:
    return _status_bytes(pid, "VmRSS")


def peak_rss_bytes(pid: int) -> int:
    return _status_bytes(pid, "VmHWM")


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of a process so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def records(response: httpx.Response):
    """RFC 8142 records as they arrive: RS, a JSON text, LF (str.splitlines would split at RS too)."""
    buf = b""
    for chunk in response.iter_bytes():
        buf += chunk
        while b"\n" in buf:
            text, buf = buf.split(b"\n", 1)
            assert text.startswith(b"\x1e"), text[:40]
            yield json.loads(text[1:])
    assert buf == b""
