"""Planning through a layer at 1e4 footprints, query by query, this tree against git revisions.

``python bench/bench_route_queries.py --before REV [--before REV2] [--queries 15] [--repeat 3]``

The 1e4 city and the pairs of ``bench_route.py`` (the same seed, drawn after
the osm-finland case's, as it draws them), each query through a stored
layer whose tiles are cached, run ``--repeat`` times and its best kept, in
one process per revision (a worktree's code for each ``--before``, this
tree's last), with garbage collection frozen after the warm-up as the
server freezes it at startup.  A single run of each query, as
``bench_route.py`` makes, moves by 20% between runs on this machine; the
best of three, query by query, shows what changed.  Prints a table (ms and
prefixes expanded per query, and the medians) and writes
``bench/results/route-queries.json`` (``--out NAME``: ``NAME.json``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from _common import worktree  # noqa: E402

RESULTS = HERE / "results"


def measure(root: Path, queries: int, repeat: int) -> list[dict]:
    """Each query's best time (ms) and prefixes expanded, with ``root``'s code."""
    sys.path[:0] = [str(root), str(root / "bench")]
    import gc
    import tempfile
    import time

    import bench_route as br
    import numpy as np

    from service.pipeline import plan
    from service.pipeline.clock import Clock
    from service.pipeline.stages import Call
    from service.settings import Settings

    rng = np.random.default_rng(5)
    finland, _ = br._finland()
    br._pairs(finland, queries, rng, 400.0)  # drawn first, as bench_route.py draws them
    polys, crs = br._city(10_000)
    pairs = br._pairs(polys, queries, rng, 400.0)
    layers = br._layer(polys, Path(tempfile.mkdtemp(prefix="ston-route-q-")))
    settings = Settings(max_obstacle_vertices=5_000_000, max_deadline_ms=600_000, default_deadline_ms=600_000)

    def query(a: np.ndarray, b: np.ndarray) -> dict:
        doc = {"from": a.tolist(), "to": b.tolist(), "obstacles": {"layer": "city"}, "crs": crs}
        return plan.route(doc, Call(settings, Clock(), layers=layers))

    for a, b in pairs:  # every tile cached, as a service's are
        query(a, b)
    gc.collect()
    gc.freeze()
    rows = []
    for a, b in pairs:
        best = float("inf")
        for _ in range(repeat):
            t = time.perf_counter()
            answer = query(a, b)
            best = min(best, (time.perf_counter() - t) * 1e3)
        rows.append({"ms": best, "expanded": answer["diagnostics"].get("prefixes_expanded")})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", action="append", default=[], help="a git revision to measure too")
    ap.add_argument("--queries", type=int, default=15)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="route-queries")
    ap.add_argument("--measure", help=argparse.SUPPRESS)  # a tree's root: measure it, print JSON
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(measure(Path(args.measure), args.queries, args.repeat)))
        return
    runs: dict[str, list[dict]] = {}
    for rev in [*args.before, None]:
        with worktree(rev) as tree:
            root = tree or ROOT
            cmd = [sys.executable, __file__, "--measure", str(root), "--queries", str(args.queries)]
            out = subprocess.run(
                [*cmd, "--repeat", str(args.repeat)], check=True, capture_output=True, text=True
            )
            runs[rev or "this tree"] = json.loads(out.stdout.strip().splitlines()[-1])
    names = list(runs)
    print("| query | " + " | ".join(f"{n} ms | {n} prefixes" for n in names) + " |")
    print("|---" * (1 + 2 * len(names)) + "|")
    for i in range(args.queries):
        cells = [f"{runs[n][i]['ms']:.0f} | {runs[n][i]['expanded']}" for n in names]
        print(f"| {i + 1} | " + " | ".join(cells) + " |")
    medians = {n: statistics.median(r["ms"] for r in runs[n]) for n in names}
    print("| median | " + " | ".join(f"{medians[n]:.1f} | " for n in names) + " |")
    RESULTS.mkdir(exist_ok=True)
    doc = {"queries": args.queries, "repeat": args.repeat, "runs": runs, "median_ms": medians}
    (RESULTS / f"{args.out}.json").write_text(json.dumps(doc, indent=2))


if __name__ == "__main__":
    main()
