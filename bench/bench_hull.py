"""Hull: STON's elastic band against scipy's Qhull and shapely (GEOS).

Run ``python bench/bench_hull.py [--quick]``.  Prints a Markdown table and
writes ``bench/results/hull.json``.  Times are the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse

import numpy as np
import shapely
from _common import table, timed, write
from scipy.spatial import ConvexHull

from ston_core import hull
from ston_core._predicates import orient


def _best(repeat, fn, *args, **kw):
    out, best = None, float("inf")
    for _ in range(repeat):
        out, t = timed(fn, *args, **kw)
        best = min(best, t)
    return out, best


def _strict(ring: np.ndarray) -> set[tuple[float, float]]:
    keep = orient(np.roll(ring, 1, axis=0), ring, np.roll(ring, -1, axis=0)) != 0
    return {tuple(p) for p in ring[keep].tolist()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sizes = [10_000, 100_000] if args.quick else [10_000, 100_000, 1_000_000]
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        pts = rng.standard_normal((n, 2))
        h, t_ston = _best(args.repeat, hull, pts)
        q, t_qhull = _best(args.repeat, ConvexHull, pts)
        mp = shapely.multipoints(pts)
        g, t_shapely = _best(args.repeat, shapely.convex_hull, mp)
        qset = _strict(pts[q.vertices])
        sset = _strict(np.asarray(g.exterior.coords)[:-1])
        rows.append(
            {
                "points": n,
                "ston_s": t_ston,
                "qhull_s": t_qhull,
                "shapely_s": t_shapely,
                "ston/qhull": t_ston / t_qhull,
                "ston/shapely": t_ston / t_shapely,
                "sweeps": h.sweeps,
                "vertices": len(h.vertices),
                "same_as_qhull": {tuple(p) for p in h.vertices.tolist()} == qset,
                "same_as_shapely": {tuple(p) for p in h.vertices.tolist()} == sset,
            }
        )
        print(f"done {n}", flush=True)
    print(table(rows, list(rows[0])))
    print(f"wrote {write('hull', rows, repeat=args.repeat)}")


if __name__ == "__main__":
    main()
