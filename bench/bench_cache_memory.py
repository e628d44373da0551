"""What a cached layer tile costs in resident memory, against the cache's own byte accounting.

For three kinds of features (5-vertex houses, points, and 1001-vertex
circles), tiles are built from WKB rows as a store answers them, and the
process's RSS growth is set against ``sum(tile.nbytes)``.  Each kind runs in
a fresh process so one kind's heap does not hide another's.

Run ``python bench/bench_cache_memory.py``; writes ``bench/results/cache_memory.json``.
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
KINDS = {"houses": 100_000, "points": 200_000, "circles": 20_000}


def _rss() -> int:
    with open(f"/proc/{os.getpid()}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def measure(kind: str, n: int) -> dict[str, float]:
    """Tiles of ``n`` features of ``kind``: RSS growth, the cache's accounting, and their ratio."""
    import shapely

    sys.path.insert(0, str(HERE))
    sys.path.insert(0, str(HERE.parent))
    import make_city

    from service.layers.cache import _tile
    from service.layers.store import Rows

    rng = np.random.default_rng(0)
    if kind == "houses":
        g = make_city.houses(n)
    elif kind == "points":
        g = shapely.points(rng.random((n, 2)))
    else:
        g = shapely.buffer(shapely.points(rng.random((n, 2))), 0.001, quad_segs=250)
    wkb = list(shapely.to_wkb(g))
    del g
    gc.collect()
    r0 = _rss()
    ids = [f'"h{k}"'.encode() for k in range(n)]
    rows = Rows(np.arange(n, dtype=np.int64), ids, wkb)
    tiles = [_tile(rows, np.arange(k, min(n, k + 256))) for k in range(0, n, 256)]
    gc.collect()
    grown = _rss() - r0
    accounted = sum(t.nbytes for t in tiles)
    return {
        "kind": kind,
        "features": n,
        "rss_mb": grown / 1e6,
        "accounted_mb": accounted / 1e6,
        "ratio": grown / accounted,
    }


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--one":
        kind = sys.argv[2]
        print(json.dumps(measure(kind, KINDS[kind])))
        return
    sys.path.insert(0, str(HERE))
    from _common import table, write

    rows = []
    for kind in KINDS:
        out = subprocess.run(
            [sys.executable, __file__, "--one", kind], capture_output=True, text=True, check=True
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(table(rows, list(rows[0])))
    print(f"wrote {write('cache_memory', rows)}")


if __name__ == "__main__":
    main()
