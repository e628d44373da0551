"""Shared helpers for the benchmark scripts: cases, tables and JSON output."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = RESULTS.parents[1]


@contextlib.contextmanager
def worktree(rev: str | None) -> Iterator[Path | None]:
    """A detached git worktree of ``rev`` while the block runs, removed after; None for no rev.
    (The page's vendored assets are not in git; the API does not need them.)"""
    if rev is None:
        yield None
        return
    d = Path(tempfile.mkdtemp(prefix="ston-before-"))
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(d), rev], check=True, capture_output=True
    )
    try:
        yield d
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(d)], check=False)


def serve(env: dict[str, str], tree: Path | None = None) -> Any:
    """``python -m service`` on loopback (the suite's own starter) of ``tree``, or of this tree."""
    sys.path.insert(0, str(ROOT))
    from tests.service import _server

    if tree is None:
        return _server.start(env)
    old = os.getcwd()
    os.chdir(tree)
    try:
        return _server.start({**env, "PYTHONPATH": str(tree)})
    finally:
        os.chdir(old)


def best_answers(
    client: Any, bodies: dict[str, bytes], repeat: int, path: str = "/v1/tighten"
) -> dict[str, Any]:
    """Each body POSTed ``repeat`` times over ``client`` (an ``httpx.Client``): the best time in
    seconds and its answer, or at the first refusal its status and problem; and every time."""
    out: dict[str, Any] = {}
    for name, raw in bodies.items():
        best = float("inf")
        doc: Any = None
        times: list[float] = []
        for _ in range(repeat):
            t = time.perf_counter()
            r = client.post(path, content=raw, headers={"content-type": "application/json"})
            dt = time.perf_counter() - t
            if r.status_code != 200:
                doc = {"status": r.status_code, "problem": r.json()}
                break
            times.append(dt)
            if dt < best:
                best, doc = dt, r.json()
        out[name] = {"seconds": best, "times": times, "answer": doc}
    return out


def wiggly_route(k: int = 200, waves: float = 40.0) -> np.ndarray:
    """A k-vertex route across the unit square, weaving up and down."""
    x = np.linspace(0.0, 1.0, k)
    return np.c_[x, 0.5 + 0.35 * np.sin(x * waves)]


def obstacles(kind: str, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.random((n, 2))
    if kind == "clustered":
        centres = rng.random((12, 2))
        pts = centres[rng.integers(0, 12, n)] + 0.03 * rng.standard_normal((n, 2))
        return np.clip(pts, 0.0, 1.0)
    raise ValueError(kind)


def timed(fn, *args, **kw) -> tuple[Any, float]:
    t = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t


def table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    cells = [[fmt(r.get(c, "")) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    line = "| " + " | ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)) + " |"
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = ["| " + " | ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)) + " |" for row in cells]
    return "\n".join([line, sep, *body])


def write(name: str, rows: list[dict[str, Any]], **meta: Any) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    doc = {
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "numpy": np.__version__,
        **meta,
        "rows": rows,
    }
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path
